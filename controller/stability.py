"""Static stability: the center of gravity inside the support polygon (paper eqs. 7, 8).

The support polygon P(q; c) is the convex hull of the wheel contacts p_i ± b n_i of the
grounded links c and of the ball caster of link 1 (at p_1, always on the floor).

The batched test avoids building hulls: a point C lies strictly inside the convex hull of
points P_j if and only if the directions from C to the P_j leave no angular gap of π or more
(otherwise a line through C separates them). Sorting the directions and taking the largest
gap costs O(k log k) per configuration and vectorises over candidates and time samples.
"""

from __future__ import annotations

import numpy as np

from .kinematics import center_of_gravity, link_angles, link_centers, side_normals
from .robot import RobotParams


def support_points(centers: np.ndarray, normals: np.ndarray, b: float) -> np.ndarray:
    """Support points (..., 1 + 2(n−1), 2): the caster p_1, then left/right wheels of 2..n.

    ``centers`` and ``normals`` (the side normals n_i) are (..., n, 2); ``b`` half tread (m).
    """
    nrm = normals[..., 1:, :]
    left = centers[..., 1:, :] + b * nrm
    right = centers[..., 1:, :] - b * nrm
    wheels = np.stack([left, right], axis=-2).reshape(centers.shape[:-2] + (-1, 2))
    return np.concatenate([centers[..., :1, :], wheels], axis=-2)


def support_mask(grounded: np.ndarray) -> np.ndarray:
    """Mask (..., 1 + 2(n−1)) of the support points that touch the floor for link mask (..., n−1)."""
    caster = np.ones(grounded.shape[:-1] + (1,), dtype=bool)
    return np.concatenate([caster, np.repeat(grounded, 2, axis=-1)], axis=-1)


def inside_support(point: np.ndarray, support: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """True where ``point`` (..., 2) lies strictly inside the hull of the masked ``support``
    points (..., k, 2). ``mask`` (..., k) marks the points on the floor; the first point (the
    caster) must always be on it."""
    rel = support - point[..., None, :]
    ang = np.arctan2(rel[..., 1], rel[..., 0])
    # Points off the floor take the angle of the caster: a duplicate direction adds no gap.
    ang = np.where(mask, ang, ang[..., :1])
    s = np.sort(ang, axis=-1)
    gaps = np.diff(s, axis=-1, append=s[..., :1] + 2 * np.pi)
    return np.max(gaps, axis=-1) < np.pi - 1e-9


def is_statically_stable(q: np.ndarray, grounded: np.ndarray, robot: RobotParams) -> np.ndarray:
    """C_G(q) ∈ P(q; c) for configurations q (..., n+2) and grounded masks (..., n−1)."""
    theta = link_angles(q)
    p = link_centers(q, robot.l, theta)
    cog = center_of_gravity(p, np.asarray(robot.mass_vector()))
    return inside_support(cog, support_points(p, side_normals(theta), robot.b), support_mask(grounded))
