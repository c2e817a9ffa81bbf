"""Sensor mounting and the conversion of readings into map-frame obstacle points (pure math).

Frames (REP-103): the ``map`` frame is the world; a *link frame* has its origin at the link
center p_i, x forward (−e_i: the head travels along −e_1), y left, z up, so its yaw in the
map frame is θ_i − π. The *laser frame* is the link-1 frame (the laser sits at the center
of link 1, paper §IV).

Link range sensors (docs/design.md §4), ``m = range_sensor.per_side``, sensor index s:

* s = 2m(i−1) + 2k:     link i, left side,  k-th of m along the link, pointing left
* s = 2m(i−1) + 2k + 1: link i, right side, k-th of m, pointing right
* s = 2mn (if ``forward_on_head``): link 1, front end, origin (l, 0), pointing +x

The k-th side sensor sits at x = −l + (2k+1) l/m, y = ±w/2 (w the body width), its beam
turned ``range_sensor.direction`` from the side's outward normal toward the front. With
m = 1 this is one sensor at the centre of each side (±90°), S = 2n (+1). A reading is the
distance (m) from the sensor origin (on the body surface); :func:`range_points_map` places it
on the beam's axis, whatever part of the cone (``cone_half_angle``) returned it.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .kinematics import link_angles, link_centers
from .robot import RobotParams


@dataclass(frozen=True)
class SensorMounting:
    """Link range sensor mounting in the link frames; every array has length S."""

    link: np.ndarray
    """(S,) int, link number 1..n carrying the sensor."""
    origin: np.ndarray
    """(S, 2) sensor origin in its link frame (m)."""
    yaw: np.ndarray
    """(S,) beam direction in its link frame (rad, 0 = forward, +π/2 = left)."""
    min_range: float
    max_range: float

    def __len__(self) -> int:
        return len(self.link)


def sensor_mounting(robot: RobotParams) -> SensorMounting:
    """The docs/design.md §4 mounting for ``robot`` (index order in the module docstring).

    Cached per (hashable) robot; the arrays are read-only."""
    try:
        return _mounting_cached(robot)
    except TypeError:  # an unhashable robot (e.g. a list in a field): build it each time
        return _mounting(robot)


@lru_cache(maxsize=16)
def _mounting_cached(robot: RobotParams) -> SensorMounting:
    return _mounting(robot)


def _mounting(robot: RobotParams) -> SensorMounting:
    rs = robot.range_sensor
    n, m, half_w = robot.n, rs.per_side, robot.body_width / 2.0
    x = -robot.l + (2 * np.arange(m) + 1) * robot.l / m  # (m,) along each link
    per_link = np.stack([np.repeat(x, 2), np.tile([half_w, -half_w], m)], axis=1)  # (2m, 2)
    link = np.repeat(np.arange(1, n + 1), 2 * m)
    origin = np.tile(per_link, (n, 1))
    yaw = np.tile(np.tile([np.pi / 2 - rs.direction, -np.pi / 2 + rs.direction], m), n)
    if rs.forward_on_head:
        link = np.append(link, 1)
        origin = np.vstack([origin, [[robot.l, 0.0]]])
        yaw = np.append(yaw, 0.0)
    for a in (link, origin, yaw):
        a.flags.writeable = False
    return SensorMounting(link=link, origin=origin, yaw=yaw, min_range=rs.min_range,
                          max_range=rs.max_range)


def link_frames(q: np.ndarray, robot: RobotParams) -> tuple[np.ndarray, np.ndarray]:
    """Link frame poses in the map frame: origins (..., n, 2) (m) and yaws (..., n) (rad)."""
    theta = link_angles(q)
    return link_centers(q, robot.l, theta), theta - np.pi


def sensor_rays_map(q: np.ndarray, robot: RobotParams,
                    mounting: SensorMounting | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Sensor origins (..., S, 2) (m) and unit directions (..., S, 2) in the map frame for
    configurations q (..., n+2)."""
    m = sensor_mounting(robot) if mounting is None else mounting
    centers, yaw = link_frames(q, robot)
    k = m.link - 1
    c, s = np.cos(yaw[..., k]), np.sin(yaw[..., k])  # (..., S)
    ox, oy = m.origin[:, 0], m.origin[:, 1]
    origins = centers[..., k, :] + np.stack([c * ox - s * oy, s * ox + c * oy], axis=-1)
    a = yaw[..., k] + m.yaw
    return origins, np.stack([np.cos(a), np.sin(a)], axis=-1)


def sigma_of_range(r: np.ndarray, sigma: float, sigma_rel: float) -> np.ndarray:
    """A ranger's noise σ(r) = max(sigma, sigma_rel · r) (m) for ranges r (m); NaN and inf
    (no return) give ``sigma``. The simulator draws its noise with it; the navigation's low
    layer uses it to tell a point seen free from one inside the noise."""
    return np.maximum(sigma, sigma_rel * np.nan_to_num(r, nan=0.0, posinf=0.0))


def range_points_map(q: np.ndarray, ranges: np.ndarray, robot: RobotParams,
                     mounting: SensorMounting | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Obstacle points from link range readings.

    Parameters
    ----------
    q : (n+2,) configuration used to place the sensors (map frame)
    ranges : (S,) readings (m); NaN, inf and values outside [min_range, max_range] are dropped

    Returns
    -------
    points : (K, 2) obstacle points in the map frame (m)
    sensor_index : (K,) int, the sensor s each point came from
    """
    m = sensor_mounting(robot) if mounting is None else mounting
    r = np.asarray(ranges, dtype=float)
    if r.shape != (len(m),):
        raise ValueError(f"ranges must have shape ({len(m)},), got {r.shape}")
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(r) & (r >= m.min_range) & (r <= m.max_range)
    origins, dirs = sensor_rays_map(q, robot, m)
    idx = np.flatnonzero(ok)
    return origins[idx] + r[idx, None] * dirs[idx], idx


def laser_pose_map(q: np.ndarray) -> np.ndarray:
    """Laser pose [x, y, yaw] in the map frame, shape (..., 3): at the center of link 1,
    x forward, so yaw = θ_1 − π (rad)."""
    q = np.asarray(q, dtype=float)
    return np.concatenate([q[..., 0:2], q[..., 2:3] - np.pi], axis=-1)


def scan_points_laser(scan) -> np.ndarray:
    """Valid returns of a :class:`hardware.backend.Scan` as (K, 2) points in the laser frame
    (m): NaN/inf and readings outside [range_min, range_max] are dropped."""
    r = np.asarray(scan.ranges, dtype=float)
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(r) & (r >= scan.range_min) & (r <= scan.range_max)
    a = scan.angles[ok]
    return np.stack([r[ok] * np.cos(a), r[ok] * np.sin(a)], axis=-1)


def scan_points_map(scan, pose: np.ndarray) -> np.ndarray:
    """Valid returns of ``scan`` as (K, 2) points in the map frame for laser pose
    [x, y, yaw] (map frame, m, rad), e.g. :func:`laser_pose_map` of the estimated q."""
    pts = scan_points_laser(scan)
    x, y, yaw = pose
    c, s = np.cos(yaw), np.sin(yaw)
    return np.stack([x + c * pts[:, 0] - s * pts[:, 1], y + s * pts[:, 0] + c * pts[:, 1]],
                    axis=-1)


def occluded_by_body(q: np.ndarray, ranges: np.ndarray, robot: RobotParams,
                     slack: np.ndarray | float = 0.0,
                     mounting: SensorMounting | None = None) -> np.ndarray:
    """(S,) bool: the sensor's axis, from its origin out to its range plus ``slack`` (m, e.g.
    3σ(r)), enters the rectangle (2l × body_width) of a link other than its own, for the
    configuration q (n+2,) the readings ``ranges`` (S,) (m) were placed with.

    Such a reading cannot lie where :func:`range_points_map` puts it, on the axis at its
    range: the robot's own body is there, or in front of it. A ranger whose cone sees the
    robot returns the robot, and the driver mask (:mod:`controller.self_view`) removes such
    readings before the controller sees them; this test is the head check's own, on the
    axis alone (before the mask the simulator's cones passed through the body: field B's
    tail sensor read 0.66–0.69 m across the curled body and put 31 points on the head,
    docs/autonomy.md §8.8). NaN ranges (no return) are never occluded.
    """
    m = sensor_mounting(robot) if mounting is None else mounting
    r = np.asarray(ranges, dtype=float)
    origins, dirs = sensor_rays_map(q, robot, m)
    reach = np.where(np.isfinite(r), r + slack, 0.0)
    centers, yaw = link_frames(q, robot)  # (n, 2), (n,)
    c, s = np.cos(yaw), np.sin(yaw)
    # the axis segments a + t (b - a), t in [0, 1], in every link's frame: (S, n)
    rel = origins[:, None, :] - centers[None]
    ax = c * rel[..., 0] + s * rel[..., 1]
    ay = -s * rel[..., 0] + c * rel[..., 1]
    dx = (c * dirs[:, None, 0] + s * dirs[:, None, 1]) * reach[:, None]
    dy = (-s * dirs[:, None, 0] + c * dirs[:, None, 1]) * reach[:, None]
    lo, hi = np.zeros(ax.shape), np.ones(ax.shape)
    for a, d, half in ((ax, dx, robot.l), (ay, dy, robot.body_width / 2.0)):  # Liang–Barsky
        with np.errstate(divide="ignore", invalid="ignore"):
            t0, t1 = (-half - a) / d, (half - a) / d
        inside = np.abs(a) <= half
        t_in = np.where(d == 0, np.where(inside, -np.inf, np.inf), np.minimum(t0, t1))
        t_out = np.where(d == 0, np.where(inside, np.inf, -np.inf), np.maximum(t0, t1))
        lo, hi = np.maximum(lo, t_in), np.minimum(hi, t_out)
    crosses = lo < hi
    own = np.arange(robot.n)[None, :] == (m.link - 1)[:, None]
    return np.any(crosses & ~own, axis=1) & np.isfinite(r)
