"""What the link range sensors see of the robot itself, and the driver's mask for it (pure math).

A time-of-flight ranger reports the nearest return in its cone, whatever returned it. On a
snake robot that includes the robot: a side sensor whose cone takes in another link (the body
curled round, a joint bent toward the sensor's side, a neighbour's wheel) reads that link.
:func:`range_points_map` would place such a reading on the beam's axis as an obstacle, so the
cost V_o (paper eq. 25) would push the body away from itself. Nothing in the paper models it;
the paper's real robot had no rangers on its links.

So the link sensors are treated as the head laser is (:mod:`controller.laser_filter`):

* the simulator's rangers return the robot's own parts (``range_sensor.self_hits``), cast
  from the *true* joint angles;
* the driver mask (``range_sensor.filter``), on the simulator and on the real bus alike,
  computes from the *measured* joint angles φ, ψ and the body model where each sensor's cone
  meets another part of the body, and masks (NaN) a reading at or beyond that range less
  ``filter_margin`` + 3σ: what the sensor read there may be the robot, and nothing beyond the
  robot can be read through it.

The parts are the links' bodies 1..n (2l × body_width × body_height) and the wheels of links
2..n (2r × wheel_width × 2r), as vertical prisms at the heights of the body model's rest
(docs/body.md). A sensor never sees the parts of its own link (it is mounted on them). The
cones are cast in the horizontal plane at ``range_sensor.height``, as the simulator casts them
against obstacles.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .kinematics import link_angles, link_centers, rectangles, side_normals
from .laser_filter import rest_heights
from .robot import RobotParams
from .sensors import SensorMounting, sensor_mounting, sensor_rays_map, sigma_of_range


@dataclass(frozen=True)
class BodyParts:
    """The robot's parts as vertical prisms in the map frame."""

    corners: np.ndarray
    """(P, 4, 2) rectangle corners (m, map frame), in order around each."""
    z_lo: np.ndarray
    """(P,) bottom of each part above the floor (m)."""
    z_hi: np.ndarray
    """(P,) top of each part above the floor (m)."""
    link: np.ndarray
    """(P,) int, the link 1..n each part belongs to."""


def body_parts_map(q: np.ndarray, psi: np.ndarray | None, robot: RobotParams) -> BodyParts:
    """Links 1..n and the wheels of links 2..n for the configuration q (n+2,) and pitch angles
    ψ (n−1,) (rad; None: level), map frame."""
    n = robot.n
    theta = link_angles(q)
    p = link_centers(q, robot.l, theta)
    z = rest_heights(np.zeros(n - 1) if psi is None else psi, robot)[0]
    bodies = rectangles(p, theta, robot.l, robot.body_width / 2.0)
    nrm = side_normals(theta[1:]) * robot.b
    wheels = rectangles(np.concatenate([p[1:] + nrm, p[1:] - nrm]), np.tile(theta[1:], 2),
                        robot.wheel_radius, robot.wheel_width / 2.0)
    zc = np.concatenate([z, z[1:], z[1:]])
    half = np.concatenate([np.full(n, robot.body_height / 2.0),
                           np.full(2 * (n - 1), robot.wheel_radius)])
    link = np.concatenate([np.arange(1, n + 1), np.arange(2, n + 1), np.arange(2, n + 1)])
    return BodyParts(corners=np.concatenate([bodies, wheels]), z_lo=zc - half, z_hi=zc + half,
                     link=link)


def slab_ranges(origins: np.ndarray, dirs: np.ndarray, corners: np.ndarray, z_lo: np.ndarray,
                z_hi: np.ndarray) -> np.ndarray:
    """3D range (...,) (m, inf = none) from ``origins`` (..., 3) along unit ``dirs`` (..., 3)
    into vertical prisms: rectangles ``corners`` (..., 4, 2) (in order around each) from
    height ``z_lo`` to ``z_hi`` (...,), one prism per ray, the leading shapes broadcast (slab
    test in each prism's own frame)."""
    c0 = corners[..., 0, :]
    ex, ey = corners[..., 1, :] - c0, corners[..., 3, :] - c0
    lx, ly = np.hypot(ex[..., 0], ex[..., 1]), np.hypot(ey[..., 0], ey[..., 1])
    ex, ey = ex / lx[..., None], ey / ly[..., None]
    rel = origins[..., :2] - c0
    o = np.stack(np.broadcast_arrays(rel[..., 0] * ex[..., 0] + rel[..., 1] * ex[..., 1],
                                     rel[..., 0] * ey[..., 0] + rel[..., 1] * ey[..., 1],
                                     origins[..., 2]), axis=-1)
    d = np.stack(np.broadcast_arrays(dirs[..., 0] * ex[..., 0] + dirs[..., 1] * ex[..., 1],
                                     dirs[..., 0] * ey[..., 0] + dirs[..., 1] * ey[..., 1],
                                     dirs[..., 2]), axis=-1)
    zeros = np.zeros(np.shape(lx))
    lo = np.stack(np.broadcast_arrays(zeros, zeros, z_lo), axis=-1)
    hi = np.stack(np.broadcast_arrays(lx, ly, z_hi), axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (lo - o) / d
        t2 = (hi - o) / d
    inside = (o >= lo) & (o <= hi)  # a ray parallel to a slab, inside it
    tmin = np.where(d == 0, np.where(inside, -np.inf, np.inf), np.minimum(t1, t2))
    tmax = np.where(d == 0, np.where(inside, np.inf, -np.inf), np.maximum(t1, t2))
    t_in, t_out = tmin.max(axis=-1), tmax.min(axis=-1)
    return np.where((t_in <= t_out) & (t_out >= 0), np.maximum(t_in, 0.0), np.inf)


def cast_prisms(origins: np.ndarray, dirs: np.ndarray, corners: np.ndarray, z_lo: np.ndarray,
                z_hi: np.ndarray) -> np.ndarray:
    """3D range (K,) (m, inf = none) from ``origins`` (K, 3) or (3,) along unit ``dirs`` (K, 3)
    to the nearest of P vertical prisms ``corners`` (P, 4, 2), ``z_lo``, ``z_hi`` (P,)
    (:func:`slab_ranges` for every ray and prism)."""
    if len(corners) == 0:
        return np.full(len(dirs), np.inf)
    o = np.broadcast_to(np.asarray(origins, dtype=float), dirs.shape)[:, None]
    return slab_ranges(o, dirs[:, None], corners[None], z_lo[None], z_hi[None]).min(axis=1)


def cone_offsets(robot: RobotParams) -> np.ndarray:
    """(C,) ray angles (rad) across a link sensor's cone, from its axis: ``cone_rays`` evenly
    over ±``cone_half_angle`` (the axis alone for one ray)."""
    rs = robot.range_sensor
    if rs.cone_rays > 1:
        return np.linspace(-rs.cone_half_angle, rs.cone_half_angle, rs.cone_rays)
    return np.zeros(1)


def cone_rays_map(q: np.ndarray, robot: RobotParams,
                  mounting: SensorMounting | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Ray origins (S, C, 2) and unit directions (S, C, 2) (map frame) of every link sensor's
    cone for the configuration q (n+2,): :func:`cone_offsets` about each sensor's axis."""
    origins, dirs = sensor_rays_map(q, robot, mounting)
    a = np.arctan2(dirs[:, 1], dirs[:, 0])[:, None] + cone_offsets(robot)[None]
    return (np.broadcast_to(origins[:, None], a.shape + (2,)),
            np.stack([np.cos(a), np.sin(a)], axis=-1))


def self_ranges(q: np.ndarray, psi: np.ndarray | None, robot: RobotParams,
                mounting: SensorMounting | None = None) -> np.ndarray:
    """(S,) range (m, inf = none) from each link sensor to the nearest part of the robot in its
    cone, its own link's parts left out, for the configuration q (n+2,) and ψ (n−1,).

    Only the (sensor, part) pairs whose bounding circle can meet the cone within ``max_range``
    are cast (a curled body puts a few parts in a few cones; a straight one none)."""
    m = sensor_mounting(robot) if mounting is None else mounting
    rs = robot.range_sensor
    parts = body_parts_map(q, psi, robot)
    origins, axes = sensor_rays_map(q, robot, m)  # (S, 2) each
    centres = parts.corners.mean(axis=1)  # (P, 2)
    rho = np.hypot(*(parts.corners[:, 0] - centres).T)  # (P,) each rectangle's half-diagonal
    v = centres[None] - origins[:, None]  # (S, P, 2)
    dist = np.hypot(v[..., 0], v[..., 1])
    along = v[..., 0] * axes[:, None, 0] + v[..., 1] * axes[:, None, 1]
    with np.errstate(invalid="ignore", divide="ignore"):
        off = np.arccos(np.clip(along / dist, -1.0, 1.0))  # the centre's angle from the axis
        spread = np.arcsin(np.clip(rho[None] / dist, 0.0, 1.0))
    cand = ((dist - rho[None] <= rs.max_range) & ((off <= rs.cone_half_angle + spread)
                                                   | (dist <= rho[None]))
            & (m.link[:, None] != parts.link[None]))
    out = np.full(len(m), np.inf)
    si, pi = np.nonzero(cand)
    if len(si) == 0:
        return out
    a = np.arctan2(axes[si, 1], axes[si, 0])[:, None] + cone_offsets(robot)[None]  # (K, C)
    d3 = np.stack([np.cos(a), np.sin(a), np.zeros(a.shape)], axis=-1)
    o3 = np.concatenate([origins[si], np.full((len(si), 1), rs.height)], axis=1)[:, None]
    r = slab_ranges(o3, d3, parts.corners[pi][:, None], parts.z_lo[pi][:, None],
                    parts.z_hi[pi][:, None]).min(axis=1)  # (K,)
    np.minimum.at(out, si, r)
    return out


def mask_self_readings(ranges: np.ndarray, q: np.ndarray, psi: np.ndarray | None,
                       robot: RobotParams) -> tuple[np.ndarray, np.ndarray]:
    """The driver mask on one link-sensor reading: ``ranges`` (S,) (m) with the configuration
    q (n+2,) and ψ (n−1,) the robot measured. Returns the ranges with the masked ones NaN,
    and the (S,) bool mask: a reading at or beyond where its cone meets the robot, less
    ``filter_margin`` + 3σ(r), may be the robot itself (module docstring)."""
    r = np.asarray(ranges, dtype=float)
    rs = robot.range_sensor
    body = self_ranges(q, psi, robot)
    slack = rs.filter_margin + 3.0 * sigma_of_range(body, rs.sigma, rs.sigma_rel)
    with np.errstate(invalid="ignore"):
        masked = np.isfinite(r) & np.isfinite(body) & (r >= body - slack)
    return np.where(masked, np.nan, r), masked


def filter_readings(ranges: np.ndarray, phi: np.ndarray, psi: np.ndarray | None,
                    robot: RobotParams) -> tuple[np.ndarray, int]:
    """The driver mask as the backends apply it (``range_sensor.filter``; the ranges as they
    are when it is off): one reading ``ranges`` (S,) (m) with the measured yaw angles φ and
    pitch angles ψ (n−1,) (rad). Only the body's shape matters, so the head frame is used.
    Returns the ranges and how many readings it masked."""
    if not robot.range_sensor.filter:
        return ranges, 0
    q = np.concatenate([[0.0, 0.0, np.pi], np.asarray(phi, dtype=float)])
    out, masked = mask_self_readings(ranges, q, psi, robot)
    return out, int(masked.sum())


def masked_note(status: str, count: int) -> str:
    """A range-sensor device status with the count of readings the mask has removed, for the
    operator: ``"ok"`` stays ``"ok"`` until the first."""
    return status if count == 0 else f"{status}; {count} readings of the robot itself masked"
