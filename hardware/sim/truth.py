"""Ground truth for analysis only (the paper's motion capture): link bodies against the true
obstacle geometry, moving obstacles where they are now. Never used by the controller.

Each link i is the rectangle of length 2l (along e_i) and width ``body_width`` centred on
p_i, map frame (m).
"""

from __future__ import annotations

import numpy as np

from controller.kinematics import link_angles, link_centers
from controller.robot import RobotParams

from ..backend import Collision
from .geometry import Snapshot


def link_rectangles(q: np.ndarray, robot: RobotParams) -> np.ndarray:
    """(n, 4, 2) corners (m, map frame) of every link body, in order around each rectangle."""
    theta = link_angles(q)
    p = link_centers(q, robot.l, theta)
    e = np.stack([np.cos(theta), np.sin(theta)], axis=-1) * robot.l
    nrm = np.stack([-np.sin(theta), np.cos(theta)], axis=-1) * (robot.body_width / 2.0)
    return np.stack([p - e - nrm, p + e - nrm, p + e + nrm, p - e + nrm], axis=-2)


def link_clearance(q: np.ndarray, snap: Snapshot, robot: RobotParams,
                   tol: float = 1e-9) -> tuple[np.ndarray, list[Collision]]:
    """True clearance (n,) (m) of every link body to the nearest obstacle (0 when touching
    or overlapping, inf with no obstacles) and the list of (link, obstacle) collisions."""
    d = snap.rectangle_distances(link_rectangles(q, robot))  # (n, O)
    if d.shape[1] == 0:
        return np.full(robot.n, np.inf), []
    hits = np.argwhere(d <= tol)
    collisions = [Collision(link=int(i) + 1, obstacle=snap.labels[j]) for i, j in hits]
    return d.min(axis=1), collisions
