"""Assemble a simulated session: simulator backend, pose source, obstacle sources, loop.

Used by ``run``, ``demo``, ``experiments``, the benchmarks and the tests, so that every one
of them drives exactly the same pipeline.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from controller.params import ControllerParams
from controller.robot import RobotParams
from controller.status import Status
from hardware.backend import Clock, SimClock, WallClock
from hardware.sim.autopilot import PurePursuit
from hardware.sim.field import Field, load_field
from hardware.sim.simulator import SimBackend

from .loop import ControlLoop
from .perception import LinkSensorObstacles, OracleObstacles, Perception
from .pose import OdometryPose, TruthPose

POSE_SOURCES = ("truth", "odometry", "slam")


class AutopilotSource:
    """The operator stand-in: pure pursuit of the field's path from the true head pose (the
    operator sees the robot), as a loop command source ``f(now) -> (v_t, v_r, Status)``.

    Like the console's joystick it updates at ``rate`` (20 Hz, the teleop heartbeat) and the
    loop holds the last command in between. Time is the backend's clock, so headless runs on a
    simulated clock behave the same at any speed.
    """

    def __init__(self, backend: SimBackend, pilot: PurePursuit, rate: float = 20.0):
        self.backend, self.pilot, self.period = backend, pilot, 1.0 / rate
        self._next, self._cmd = -np.inf, (0.0, 0.0, Status.IDLE)

    def __call__(self, now: float) -> tuple[float, float, Status]:
        t = self.backend.clock.now()
        if t >= self._next - 1e-9:
            self._next = t + self.period
            v_t, v_r = self.pilot.command(self.backend.q_true[:3])
            self._cmd = (v_t, v_r, Status.OK if (v_t or v_r) else Status.IDLE)
        return self._cmd


@dataclass
class SimSession:
    loop: ControlLoop
    backend: SimBackend
    field: Field
    autopilot: AutopilotSource | None


def make_pose(name: str, robot: RobotParams, field: Field, live: bool = False):
    """The pose source by name; ``live`` puts the SLAM in a worker process (wall clock)."""
    if name == "truth":
        return TruthPose()
    if name == "odometry":
        return OdometryPose(field.head)
    if name == "slam":
        b = field.bounds
        center = np.array([(b[0] + b[2]) / 2, (b[1] + b[3]) / 2])
        if live:
            from .slam_worker import SlamWorkerPose
            return SlamWorkerPose(robot, field.head, center=center)
        from .slam_pose import SlamPose
        return SlamPose(robot, field.head, center=center)
    raise ValueError(f"pose source must be one of {', '.join(POSE_SOURCES)}, got '{name}'")


def build_sim_session(field: str | Field = "A", case: int | str = 1, pose: str = "truth",
                      seed: int = 0, robot: RobotParams | None = None,
                      params: ControllerParams | None = None, autopilot: bool = True,
                      command_source=None, rate: float = 100.0, clock: Clock | None = None,
                      recordings_dir: str | Path = "recordings", sensor_memory: float = 1.0,
                      speed: float = 0.05) -> SimSession:
    """A ready-to-run simulated session (nothing started yet).

    Parameters
    ----------
    case : 1, 2, 3 (paper) or "oracle" (true geometry as points, tests only)
    pose : "truth", "odometry" or "slam"
    autopilot : drive the field's path with pure pursuit (else ``command_source``)
    clock : SimClock (default: headless, as fast as the CPU allows) or WallClock (live)
    sensor_memory : how long (s) link-sensor points are remembered
    speed : autopilot cruise speed (m/s)
    """
    robot = (robot or RobotParams()).validate()
    params = (params or ControllerParams()).validate()
    fld = field if isinstance(field, Field) else load_field(field)
    backend = SimBackend(fld, robot, seed=seed, clock=clock or SimClock())
    pose_source = make_pose(pose, robot, fld, live=isinstance(clock, WallClock))
    map_source = getattr(pose_source, "map_obstacles", None)
    if map_source is None and case in (2, 3):  # a map built at the poses of another source
        from .slam_pose import MapObstacles
        map_source = MapObstacles(robot, mapping=True)
    perception = Perception(case, sensor=LinkSensorObstacles(robot, sensor_memory),
                            map_source=map_source,
                            oracle=OracleObstacles(lambda t: backend.obstacle_points(0.005, t)))
    pilot = AutopilotSource(backend, PurePursuit.for_field(fld, speed=speed)) if autopilot else None
    source = pilot if pilot is not None else command_source
    if source is None:
        raise ValueError("a session needs a command source (autopilot or teleop)")

    def reset_hook() -> np.ndarray:
        backend.reset()
        if pilot is not None:
            pilot.pilot = PurePursuit.for_field(backend.field, speed=speed)
            pilot._next = -np.inf
        return backend.field.head.copy()

    drain = getattr(getattr(command_source, "__self__", None), "drain_events", None)
    loop = ControlLoop(backend, robot, params, source, pose_source, perception, rate=rate,
                       recordings_dir=recordings_dir, meta={"field": fld.raw}, reset_hook=reset_hook,
                       w0=fld.head, events_source=None if pilot is not None else drain)
    return SimSession(loop=loop, backend=backend, field=fld, autopilot=pilot)


def no_avoid(params: ControllerParams) -> ControllerParams:
    """The comparison run of the paper's method with obstacle avoidance off (a_o = 0)."""
    return replace(params, a_o=0.0)
