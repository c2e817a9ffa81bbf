"""SLAM in a worker process, for the live loop: a 40 Hz scan match never stretches a tick.

:class:`SlamWorkerPose` is the pose source ``slam`` of the live console. The loop sends each
new scan with the predicted laser pose as the initial guess and goes on; the worker process
(its own interpreter and GIL, on the other core) matches it and updates the map, and sends
back the pose of that scan, the occupied cells near the robot (for cases 2 and 3) and, at
most once a second when the map changed, the map image. The estimate in between is the
latest SLAM pose plus the dead-reckoned motion since that scan (a few milliseconds' worth).
With ``loop_closure`` the worker also runs
loop closure and sends the corrected pose, points and map (:mod:`console.estimation.slam_loop`
says how). If the worker falls behind by more than :data:`MAX_PENDING` scans, new scans are dropped
and counted rather than queued. Headless runs keep the SLAM inline (:mod:`console.estimation.slam_pose`),
deterministic on the simulated clock.
"""

from __future__ import annotations

import multiprocessing as mp

import numpy as np

from console.estimation.motion import MotionSource
from console.estimation.perception import SOURCE_MAP, ObstacleSet
from console.estimation.pose import all_grounded
from console.estimation.slam_pose import (
    MotionSinceScan,
    _head_from_laser,
    _laser_pose,
    check_prior,
    make_slam,
    map_image,
    occupied_near,
    slam_status,
    snake_slam_config,
)
from console.runtime.signals import leave_stop_to_parent
from console.schema.ipc import ScanJob, SlamReset, SlamResult, Stop
from console.schema.state import MapImage, SlamStatus
from controller.odometry import integrate
from controller.robot import RobotParams
from controller.slam import LaserScan

MAX_PENDING = 2
"""Scans in flight before new ones are dropped."""
MAP_PERIOD = 1.0
"""Seconds (scan time) between map images sent back."""


def _worker(conn, w0, center, radius: float, loop_closure: bool = False,
            overrides: dict | None = None) -> None:
    leave_stop_to_parent()  # Ctrl-C and SIGTERM are the parent's: it stops us in order
    overrides = overrides or {}
    slam = make_slam(np.asarray(w0), center, **overrides)
    if loop_closure:  # imported here: scipy.sparse would slow every worker's start
        from console.estimation.slam_loop import LiveLoopClosure
    loop = LiveLoopClosure(slam) if loop_closure else None  # docs: console.estimation.slam_loop
    map_t, map_version = -np.inf, -1
    while True:
        msg = conn.recv()
        if isinstance(msg, Stop):
            return
        if isinstance(msg, SlamReset):
            slam, map_t, map_version = make_slam(np.asarray(msg.w0), center, **overrides), -np.inf, -1
            loop = LiveLoopClosure(slam) if loop_closure else None
            continue
        scan = LaserScan(ranges=msg.ranges,
                         angles=msg.angle_min + msg.angle_increment * np.arange(len(msg.ranges)),
                         range_max=msg.range_max, timestamp=msg.t)
        if msg.delta is None:
            hint = msg.hint if loop is None else loop.hint_to_local(msg.hint)
            res = slam.update(scan, pose_hint=hint)
        else:
            res = slam.update(scan, delta_base=msg.delta, delta_cov=msg.delta_cov)
        pose, points = res.pose_world, occupied_near(slam, res.pose_world[:2], radius)
        extra = {}
        if loop is not None:
            loop.add(slam, scan, res)
            pose, points, extra = loop.pose(pose), loop.points(points), loop.status()
        image = None
        if slam.n_map_updates != map_version and msg.t >= map_t + MAP_PERIOD:
            image = map_image(slam) if loop is None else loop.image(map_image(slam))
            map_t, map_version = msg.t, slam.n_map_updates
        conn.send(SlamResult(t=msg.t, pose=pose, used=res.stats.used,
                             status=slam_status(slam, msg.prior, **extra), points=points,
                             map=image))


class RemoteMapObstacles:
    """Case 2/3 obstacle source fed by the worker: the occupied cells near the robot."""

    def __init__(self):
        self._out = ObstacleSet.empty()
        self._map: dict | None = None
        self._status: dict | None = None
        self.scans_dropped = 0
        """Scans the pose source did not send because the worker was behind."""

    def receive(self, result: SlamResult) -> None:
        pts = result.points
        self._out = ObstacleSet(pts, np.full(len(pts), SOURCE_MAP, dtype=np.uint8))
        self._status = result.status
        if result.map is not None:
            self._map = result.map

    def reset(self) -> None:
        self._out, self._map, self._status = ObstacleSet.empty(), None, None

    def update(self, meas, q: np.ndarray) -> ObstacleSet:
        return self._out

    def map_snapshot(self) -> MapImage | None:
        return self._map

    def slam_status(self) -> SlamStatus | None:
        if self._status is None:
            return None
        return self._status.model_copy(update={"scans_dropped": self.scans_dropped})


class SlamWorkerPose:
    """Pose source ``slam`` with the SLAM in a worker process (see the module docstring)."""

    name = "slam"

    def __init__(self, robot: RobotParams, w0: np.ndarray, center: np.ndarray | None = None,
                 prior: str = "odometry", loop_closure: bool = False, **overrides):
        self.robot, self.center, self.prior = robot, center, check_prior(prior)
        snake_slam_config(**overrides)  # a bad setting fails here, not in the worker
        self.motion = MotionSource(robot.l, use_odometry=prior == "odometry")
        self.since_scan = MotionSinceScan()
        self.radius = 2 * robot.l * robot.n + 0.5
        self.map_obstacles = RemoteMapObstacles()
        ctx = mp.get_context("spawn")  # a clean interpreter: no threads or sockets inherited
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_worker, args=(child, np.asarray(w0, float), center,
                                                       self.radius, loop_closure, overrides),
                                 daemon=True, name="slam")
        self._proc.start()
        self.reset(w0, restart=False)

    def reset(self, w0: np.ndarray, restart: bool = True) -> None:
        self.w = np.asarray(w0, dtype=float).copy()
        self._dr_at: dict[float, np.ndarray] = {}  # dead-reckoned w at each pending scan time
        self._pending = 0
        self.motion.reset()
        self.since_scan.reset()
        self.map_obstacles.reset()
        if restart:
            self._conn.send(SlamReset(self.w.copy()))

    def update(self, meas, w_dot_cmd: np.ndarray, dt: float,
               grounded: np.ndarray | None = None) -> tuple[np.ndarray, str]:
        m = self.motion.update(meas, all_grounded(meas, grounded), w_dot_cmd, self.w[2], dt)
        self.w = integrate(self.w, m.delta_head)  # prediction
        self.since_scan.add(m)  # a dropped scan's motion stays in the next one's prior
        status = "ok"
        while self._conn.poll():
            r = self._conn.recv()
            self._pending -= 1
            w_then = self._dr_at.pop(r.t, None)
            self.map_obstacles.receive(r)
            if r.used < 10 or w_then is None:
                status = f"scan with {r.used} usable beams: dead reckoning"
                continue
            w_slam = _head_from_laser(r.pose, w_then[2])
            self.w = w_slam + (self.w - w_then)  # plus the motion since that scan
        scan = meas.scan
        if scan is not None:
            if self._pending >= MAX_PENDING:
                self.map_obstacles.scans_dropped += 1
            else:
                delta, cov, source = self.since_scan.take()
                none = self.prior == "none"
                self._conn.send(ScanJob(t=scan.t, ranges=np.asarray(scan.ranges, float),
                                        angle_min=scan.angle_min,
                                        angle_increment=scan.angle_increment,
                                        range_max=scan.range_max, hint=_laser_pose(self.w),
                                        delta=None if none else delta,
                                        delta_cov=None if none else cov,
                                        prior="none" if none else source))
                self._dr_at[scan.t] = self.w.copy()
                self._pending += 1
        if not self._proc.is_alive():
            status = "SLAM worker stopped: dead reckoning"
        return self.w.copy(), status

    def close(self) -> None:
        try:
            self._conn.send(Stop())
        except (BrokenPipeError, OSError):
            pass
        self._proc.join(2.0)
        if self._proc.is_alive():
            self._proc.kill()
            self._proc.join(2.0)  # reap it: a killed process is alive until the OS says so
