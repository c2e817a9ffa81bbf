"""SLAM in the loop: the head laser's pose estimate w_SLAM and the map's obstacle points.

:class:`SlamPose` is the pose source ``slam`` (paper §V: w_SLAM, not the true pose, is what
the controller uses). Between scans (25 ms at 40 Hz) the pose is dead-reckoned with the
head's motion (:mod:`console.estimation.motion`: the kinematic odometry, or the command).
Every new scan is matched against the map (Hector-style, see :mod:`controller.slam`) with the
motion since the previous scan as the **motion prior** (``prior``):

* ``odometry`` (default): the kinematic odometry's increment and covariance. The match
  minimises scan and prior together in information form, so directions the scan does not
  constrain (a corridor's axis) follow the odometry; the command stands in while there are no
  joint rates;
* ``command``: the commanded head velocity's increment, with a loose covariance;
* ``none``: the paper's pure Hector — the dead-reckoned pose is only the initial guess.

:class:`MapObstacles` is the obstacle source of cases 2 and 3: the occupied cells of the map
within reach of the body, as points (cell centers). With ``mapping=True`` it builds the map
itself at the poses it is given (mapping with known poses, e.g. from ``truth``); otherwise it
reads the map of a :class:`SlamPose`.

Frames: the laser sits at the center of link 1 with x forward, so laser pose (map frame)
= (x_1, y_1, θ_1 − π) and w = (x, y, yaw + π). The laser frame is the head frame turned by
π: a head-frame increment (dx, dy, dθ) is (−dx, −dy, dθ) in the laser frame. The SLAM map
frame is the field's map frame: the processor starts at the known start pose (the paper's map
starts where the robot does).
"""

from __future__ import annotations

from dataclasses import fields

import numpy as np

from console.estimation.motion import Motion, MotionSource
from console.estimation.perception import SOURCE_MAP, ObstacleSet
from console.estimation.pose import all_grounded
from console.schema.state import MapImage, SlamStatus
from controller.kinematics import wrap_angle
from controller.odometry import compound_cov, integrate
from controller.robot import RobotParams
from controller.slam import LaserScan, SlamConfig, SlamProcessor, compose

SNAKE_SLAM = dict(
    resolution=0.025, size=512, levels=3,
    # hector's 0.4 m / 0.9 rad map-update thresholds would map a 3 m field only a few times;
    # the snake moves slowly in a small area, so the map is refreshed every 5 cm or 0.1 rad.
    update_distance=0.05, update_angle=0.1,
    # laser_min_dist = SlamConfig's 0.1 m (docs/design.md §5.4: the head's own shell is
    # within 0.05 m of the laser; walls are 0.1–0.3 m away). A range threshold cannot drop
    # hits on the robot's own trailing links: they are 0.05–0.2 m behind the laser, as far
    # as the walls beside it, so only masking by bearing from the joint angles can.
    # A match that fails the fit test (a jolt, a dropped scan, a wrong prior) is searched
    # for over ±1 m, ±45° on the 10 cm level, then refined.
    recovery=True,
    # directions where the scan's information is below a tenth of its largest are taken from
    # the prior alone (a corridor's axis): docs/slam.md, "Fusion".
    degenerate_ratio=0.1,
    # the scans' motion over the last 4 s tested against the prior's (docs/slam.md, "The window
    # test against the prior"): a scene that moves (boxes seen through a wall's gaps) biases
    # each match too little to see, and a window fails; on the 51 generated fields it changed
    # only the moving ones (moving-102 no longer loses its pose)
    consistency_window=4.0,
)
SLAM_PRIORS = ("odometry", "command", "none")
"""Motion priors of the SLAM in the loop (see the module docstring)."""
OCCUPIED = 0.75
"""Occupancy probability above which a cell is an obstacle point."""


def _laser_pose(w: np.ndarray) -> np.ndarray:
    """Laser pose (x, y, yaw) in the map frame for head pose w: yaw = θ_1 − π, wrapped."""
    return np.array([w[0], w[1], wrap_angle(w[2] - np.pi)])


def _head_from_laser(pose: np.ndarray, theta1_near: float) -> np.ndarray:
    """Head pose w from the laser pose: θ_1 = yaw + π, unwrapped to the branch near θ_1."""
    theta = pose[2] + np.pi
    theta += 2 * np.pi * np.round((theta1_near - theta) / (2 * np.pi))
    return np.array([pose[0], pose[1], theta])


def snake_slam_config(center: np.ndarray | None = None, **overrides) -> SlamConfig:
    """The snake's :class:`SlamConfig`: :data:`SNAKE_SLAM` with ``overrides`` (any field; an
    unknown one is a ``ValueError`` that names it), the map centred on ``center`` (m)."""
    known = {f.name for f in fields(SlamConfig)}
    unknown = sorted(set(overrides) - known)
    if unknown:
        raise ValueError(f"unknown SLAM setting(s) {', '.join(unknown)}; known: "
                         f"{', '.join(sorted(known))}")
    cfg = {**SNAKE_SLAM, **overrides}
    if center is not None:
        cfg["center_world"] = (float(center[0]), float(center[1]))
    return SlamConfig(**cfg)


def make_slam(w0: np.ndarray, center: np.ndarray | None = None, **overrides) -> SlamProcessor:
    """A processor for the snake whose map frame is the field's (start pose ``w0``)."""
    return SlamProcessor(snake_slam_config(center, **overrides),
                         initial_pose_world=tuple(_laser_pose(w0)))


def _to_scan(s) -> LaserScan:
    return LaserScan(ranges=np.asarray(s.ranges, dtype=float), angles=s.angles,
                     range_max=s.range_max, timestamp=s.t)


def occupied_near(slam: SlamProcessor, center: np.ndarray, radius: float) -> np.ndarray:
    """Centers (K, 2) (m, map frame) of the finest-level cells with occupancy above
    :data:`OCCUPIED` within ``radius`` (m) of ``center``."""
    level = slam.map.levels[0]
    res = level.resolution
    lo = np.floor((center - radius - level.origin_world) / res).astype(int)
    hi = np.ceil((center + radius - level.origin_world) / res).astype(int) + 1
    lo, hi = np.clip(lo, 0, level.size), np.clip(hi, 0, level.size)
    window = level.prob[lo[1]:hi[1], lo[0]:hi[0]]  # the grid is indexed [y, x]
    rows, cols = np.nonzero(window > OCCUPIED)
    if len(rows) == 0:
        return np.zeros((0, 2))
    pts = level.cell_to_world(np.stack([cols + lo[0], rows + lo[1]], axis=1).astype(float))
    return pts[np.linalg.norm(pts - center, axis=1) <= radius]


def map_image(slam: SlamProcessor) -> MapImage:
    """The finest level as an 8-bit occupancy image (probability × 255), ROS OccupancyGrid
    convention: image[r, c] is the cell whose lower-left corner is origin + (c, r)·resolution
    (the grid's own origin_world is the center of cell (0, 0))."""
    level = slam.map.levels[0]
    corner = level.origin_world - level.resolution / 2
    return MapImage(version=slam.n_map_updates, origin=(float(corner[0]), float(corner[1])),
                    resolution=level.resolution, image=(level.prob * 255).astype(np.uint8))


def slam_status(slam: SlamProcessor, prior: str | None = None, **extra) -> SlamStatus:
    """The SLAM's counters and its last match's diagnostics for the operator."""
    last = slam.last
    deg = None if last is None else last.degenerate
    return SlamStatus(scans=slam.n_scans, map_updates=slam.n_map_updates,
                      beams_used=slam.stats.used, beams_dropped=slam.stats.dropped, prior=prior,
                      fit=None if last is None else last.fit,
                      degenerate=None if deg is None else deg.eigenvalue,
                      degenerate_direction=None if deg is None else
                      [float(v) for v in deg.direction],
                      searches=slam.n_searches, recovered=slam.n_recovered,
                      inconsistent=None if slam.window is None else slam.window.n_failed,
                      **extra)


class MotionSinceScan:
    """The head's motion accumulated since the last scan handed to the SLAM (head frame), and
    its covariance; :meth:`take` gives it in the laser frame and starts over."""

    FLIP = np.diag([-1.0, -1.0, 1.0])
    """Head frame → laser frame (turned by π)."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self.delta, self.cov, self.source = np.zeros(3), np.zeros((3, 3)), None

    def add(self, m: Motion) -> None:
        self.cov = compound_cov(self.delta, self.cov, m.delta_head, m.cov)
        self.delta = compose(self.delta, m.delta_head)
        self.source = m.source if self.source in (None, m.source) else "command"

    def take(self) -> tuple[np.ndarray, np.ndarray, str | None]:
        """(δ laser frame (m, rad), its covariance, "odometry" / "command"), then reset."""
        out = (self.FLIP @ self.delta, self.FLIP @ self.cov @ self.FLIP, self.source)
        self.reset()
        return out


def check_prior(prior: str) -> str:
    if prior not in SLAM_PRIORS:
        raise ValueError(f"SLAM prior must be one of {', '.join(SLAM_PRIORS)}, got {prior!r}")
    return prior


class SlamPose:
    """Pose source ``slam``: w_SLAM from the head laser (see the module docstring).

    ``prior`` is "odometry", "command" or "none"; ``overrides`` go to :data:`SNAKE_SLAM`.
    """

    name = "slam"

    def __init__(self, robot: RobotParams, w0: np.ndarray, center: np.ndarray | None = None,
                 prior: str = "odometry", **overrides):
        self.robot, self.center, self.prior = robot, center, check_prior(prior)
        self.overrides = overrides
        self.motion = MotionSource(robot.l, use_odometry=prior == "odometry")
        self.since_scan = MotionSinceScan()
        self.reset(w0)

    def reset(self, w0: np.ndarray) -> None:
        self.w = np.asarray(w0, dtype=float).copy()
        self.slam = make_slam(self.w, self.center, **self.overrides)
        self.motion.reset()
        self.since_scan.reset()
        self.map_obstacles = getattr(self, "map_obstacles", None) or MapObstacles(self.robot)
        self.map_obstacles.attach(self.slam)

    def update(self, meas, w_dot_cmd: np.ndarray, dt: float,
               grounded: np.ndarray | None = None) -> tuple[np.ndarray, str]:
        m = self.motion.update(meas, all_grounded(meas, grounded), w_dot_cmd, self.w[2], dt)
        self.w = integrate(self.w, m.delta_head)  # prediction
        self.since_scan.add(m)
        scan = meas.scan
        if scan is None:
            return self.w.copy(), "ok"
        delta, cov, source = self.since_scan.take()
        if self.prior == "none":
            result = self.slam.update(_to_scan(scan), pose_hint=_laser_pose(self.w))
        else:
            result = self.slam.update(_to_scan(scan), delta_base=delta, delta_cov=cov)
        self.map_obstacles.prior = "none" if self.prior == "none" else source
        if result.stats.used < 10:
            return self.w.copy(), f"scan with {result.stats.used} usable beams: dead reckoning"
        self.w = _head_from_laser(result.pose_world, self.w[2])
        return self.w.copy(), "ok"


class MapObstacles:
    """Case 2/3 obstacle source: occupied map cells within ``radius`` (m) of the head.

    ``radius`` defaults to the body length plus d_0 = 0.3 m and a margin, so every link's
    nearest map obstacle within d_0 is among the points.
    """

    def __init__(self, robot: RobotParams, radius: float | None = None, mapping: bool = False,
                 refresh: float = 0.2):
        self.robot = robot
        self.radius = radius if radius is not None else 2 * robot.l * robot.n + 0.5
        self.mapping, self.refresh = mapping, refresh
        self.slam: SlamProcessor | None = None
        self.prior: str | None = None
        """The motion prior of the last match (for the status)."""
        self._out = ObstacleSet.empty()
        self._key = None
        self._t = -np.inf

    def attach(self, slam: SlamProcessor) -> None:
        self.slam = slam
        self._key, self._t = None, -np.inf

    def reset(self) -> None:
        if self.mapping:
            self.slam = None  # a new map from the next pose on
        self._out, self._key, self._t = ObstacleSet.empty(), None, -np.inf

    def update(self, meas, q: np.ndarray) -> ObstacleSet:
        if self.mapping:
            if self.slam is None:
                self.slam = make_slam(q[:3])
            if meas.scan is not None and np.all(np.isfinite(q[:3])):
                pose = _laser_pose(q[:3])
                pts, _ = self.slam.scan_points_base(_to_scan(meas.scan))
                if self.slam._last_update_pose is None or self.slam._moved_enough(pose):
                    self.slam.integrate(pose, pts)
        if self.slam is None:
            return self._out
        key = self.slam.n_map_updates
        if key == self._key and meas.t < self._t + self.refresh:
            return self._out
        self._key, self._t = key, meas.t
        self._out = self._cells_near(q[:2])
        return self._out

    def _cells_near(self, center: np.ndarray) -> ObstacleSet:
        pts = occupied_near(self.slam, center, self.radius)
        return ObstacleSet(pts, np.full(len(pts), SOURCE_MAP, dtype=np.uint8))

    def map_snapshot(self) -> MapImage | None:
        return None if self.slam is None else map_image(self.slam)

    def slam_status(self) -> SlamStatus | None:
        return None if self.slam is None else slam_status(self.slam, self.prior)

