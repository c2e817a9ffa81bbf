"""The head's autonomy as the loop's command source, with the operator in charge
(docs/autonomy.md §4).

:class:`AutonomySource` wraps the operator's command source (the teleop gate, its shared
memory in the loop process, or a headless stand-in) and a
:class:`~controller.navigation.navigator.Navigator`. Every tick it applies, in order:

1. no task: the operator's command as it is (the autonomy is invisible);
2. E-stop: the task ends ("e_stop");
3. a stale heartbeat, a halted robot: zero, the task paused ("stale", "fault");
4. stick input (``Status.OK``): the operator's command at once, the task paused
   ("overridden") until the autonomy enable is released and held again;
5. the autonomy enable held (``Status.AUTONOMY``): the navigator's (v_t, v_r);
6. nothing held: zero, the task paused ("released").

The navigator steps at ``rate`` (20 Hz) on the backend clock and its command is held in
between, as the autopilot's is. It sees the loop's own pose estimate, the fused obstacle
points (:meth:`~console.estimation.perception.Perception.fused`) and the SLAM map image.
Plans run inline on a simulated clock (deterministic) and in a worker process on a wall
clock, so a 20–50 ms plan never stretches a 10 ms tick.

Recorded: ``/snake/plan`` when the plan, the state or the reason changes (and twice a second
while a task runs), and an ``autonomy`` event on every change of state or reason.
"""

from __future__ import annotations

import multiprocessing as mp
import signal
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np

from console.schema.actions import ActionRefused, AutonomyStopAction, ExploreAction, GoalAction
from console.schema.state import AutonomyView, LocalCheckView
from controller.navigation.low_layer import Reading
from controller.navigation.navigator import Navigator, NavReport
from controller.navigation.params import NavParams
from controller.navigation.planning import MapInput, body_points, link_poses
from controller.robot import RobotParams
from controller.sensors import sensor_rays_map, sigma_of_range
from controller.status import Status
from hardware.backend import Clock

Source = Callable[[float], tuple[float, float, Status]]
OVERRIDDEN = "joystick input: release the autonomy enable and hold it again to resume"


def held_autonomy(now: float) -> tuple[float, float, Status]:
    """The operator stand-in of headless autonomous runs: the autonomy enable always held."""
    return 0.0, 0.0, Status.AUTONOMY


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class WorkerPlanner:
    """``submit(fn, *args)`` into one spawned worker process, created at the first plan."""

    def __init__(self) -> None:
        self._pool: ProcessPoolExecutor | None = None

    def __call__(self, fn: Callable, *args: Any):
        if self._pool is None:
            self._pool = ProcessPoolExecutor(max_workers=1, mp_context=mp.get_context("spawn"),
                                             initializer=_ignore_sigint)
        return self._pool.submit(fn, *args)

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = None


class AutonomySource:
    """See the module docstring.

    Parameters
    ----------
    inner : the operator's command source ``f(now) -> (v_t, v_r, Status)``
    robot : the head's size (l, body_width) for the local check and the inflation
    params : navigation parameters
    clock : the backend clock (the navigator's rate and the map's refresh run on it)
    live : plan in a worker process (wall clock) instead of inline
    follow_pose : the pose a ``path`` task steers from (default: the loop's estimate)
    """

    def __init__(self, inner: Source, robot: RobotParams, params: NavParams | None, clock: Clock,
                 live: bool = False, follow_pose: Callable[[], np.ndarray] | None = None):
        self.inner, self.clock = inner, clock
        self.params = (params or NavParams()).validate()
        self._worker = WorkerPlanner() if live else None
        self.navigator = Navigator(robot.l, robot.body_width / 2, self.params, submit=self._worker)
        self.follow_pose = follow_pose
        self.loop = None
        self.period = 1.0 / self.params.rate
        self._next = -np.inf
        self._cmd = (0.0, 0.0)
        self._running = False
        self._engaged = False
        self._override = False
        self._map: MapInput | None = None
        self._map_next = -np.inf
        self._logged: tuple | None = None
        self._log_next = -np.inf
        self.verdicts = {"clear": 0, "steered": 0, "blocked": 0}
        """Engaged navigator steps by the local check's verdict."""
        self.plan_ms: list[float] = []
        """Duration of every plan (ms)."""
        self._plans_seen = 0
        self._reading_t = None

    def attach(self, loop) -> AutonomySource:
        """Connect to the loop it commands (its pose, perception, clock and recording)."""
        self.loop = loop
        loop.autonomy = self
        loop.observers.append(self._observe)
        return self

    # -- tasks (the loop's actions) -------------------------------------------------------
    def _needs_map(self) -> None:
        if self.loop is None or self.loop.perception.map_source is None:
            raise ActionRefused("autonomy needs the SLAM map: use pose 'slam' or obstacle case 2 "
                                "or 3")

    def check_goal(self, a: GoalAction) -> None:
        self._needs_map()
        m = self._map_input(force=True)
        if m is not None:
            h, w = m.image.shape
            lo, hi = m.origin, m.origin + m.resolution * np.array([w, h])
            if not (lo[0] <= a.x < hi[0] and lo[1] <= a.y < hi[1]):
                raise ActionRefused(f"goal ({a.x:g}, {a.y:g}) m is outside the map "
                                    f"[{lo[0]:.2f}, {hi[0]:.2f}] × [{lo[1]:.2f}, {hi[1]:.2f}] m")

    def check_explore(self, a: ExploreAction) -> None:
        self._needs_map()

    def start_goal(self, a: GoalAction) -> None:
        self._override = False
        self.navigator.start_goal((a.x, a.y), a.tolerance)
        self._next = -np.inf

    def start_explore(self, a: ExploreAction) -> None:
        self._override = False
        self.navigator.start_explore()
        self._next = -np.inf

    def start_path(self, path: np.ndarray, goal_center: np.ndarray, goal_radius: float) -> None:
        """Follow a given path (a field's) through the local check."""
        self.navigator.start_path(path, goal_center, goal_radius)
        self._next = -np.inf

    def stop(self, a: AutonomyStopAction | None = None, reason: str = "cancelled") -> None:
        self.navigator.stop(reason, "stopped by the operator" if reason == "cancelled" else "")
        self._cmd = (0.0, 0.0)

    def close(self) -> None:
        if self._worker is not None:
            self._worker.close()

    # -- the command source ---------------------------------------------------------------
    def __call__(self, now: float) -> tuple[float, float, Status]:
        v_t, v_r, st = self.inner(now)
        nav = self.navigator
        self._running = False
        if not nav.active:
            return (0.0, 0.0, Status.IDLE) if st is Status.AUTONOMY else (v_t, v_r, st)
        if st is Status.E_STOP:
            nav.stop("e_stop", "E-stop: the task ended")
            return 0.0, 0.0, st
        if st is Status.STALE_COMMAND:
            self._pause("stale", "the operator's heartbeat is stale or the control link closed")
            return 0.0, 0.0, st
        if st is Status.BAD_INPUT:
            self._pause("fault", "invalid operator input")
            return 0.0, 0.0, st
        if st is Status.OK:  # any stick input wins at once
            self._override = True
            self._pause("overridden", OVERRIDDEN)
            return v_t, v_r, st
        if st is Status.AUTONOMY:
            if self._override:  # still held since the override: it does not resume by itself
                self._pause("overridden", OVERRIDDEN)
                return 0.0, 0.0, Status.IDLE
            cmd = self._step(True)
            self._running = nav.active
            return (*cmd, Status.OK if cmd != (0.0, 0.0) else Status.IDLE)
        self._override = False  # nothing held: the override latch opens
        self._pause("released", "the autonomy enable is not held")
        return 0.0, 0.0, st

    def _pause(self, reason: str, message: str) -> None:
        self.navigator.pause(reason, message)
        self._step(False)

    def _step(self, engaged: bool) -> tuple[float, float]:
        """The navigator's command, recomputed at ``rate`` and held in between; on the first
        engaged tick after a pause it is recomputed at once (never an old command)."""
        t = self.clock.now()
        fresh = engaged and not self._engaged
        self._engaged = engaged
        if not engaged:
            self._cmd = (0.0, 0.0)
        if t < self._next - 1e-9 and not fresh:
            return self._cmd
        self._next = t + self.period
        last = None if self.loop is None else self.loop.last
        if last is None or not np.all(np.isfinite(last.q[:3])):
            self._cmd = (0.0, 0.0)
            return self._cmd
        w = last.q[:3]
        points = self.loop.perception.fused().points_map
        follow = None if self.follow_pose is None else self.follow_pose()
        nav = self.navigator
        self._cmd = nav.update(self.loop.sim_time(), w, points, self._map_input(),
                               engaged=engaged, w_follow=follow,
                               body=body_points(last.q, self.loop.robot.l),
                               reading=self._reading(),
                               links=link_poses(last.q, self.loop.robot.l))
        rep = nav.report
        if engaged and rep.check is not None and rep.state in ("driving", "blocked"):
            self.verdicts[rep.check.verdict] += 1
        if rep.plan_version != self._plans_seen and rep.plan_ms is not None:
            self._plans_seen = rep.plan_version
            self.plan_ms.append(rep.plan_ms)
        return self._cmd

    def _reading(self) -> Reading | None:
        """The link sensors' latest reading as the low layer reads it, once per reading."""
        sensor = self.loop.perception.sensor
        got = None if sensor is None else sensor.reading
        if got is None or got[0] == self._reading_t:
            return None
        self._reading_t = got[0]
        t, q, ranges = got
        robot = self.loop.robot
        rs = robot.range_sensor
        origins, dirs = sensor_rays_map(q, robot)
        sigma = sigma_of_range(ranges, rs.sigma, rs.sigma_rel)
        return Reading(origins, dirs, ranges, rs.cone_half_angle, 3.0 * sigma + 0.0125)

    def _map_input(self, force: bool = False) -> MapInput | None:
        """The SLAM map image, read at most twice a second (backend clock)."""
        t = self.clock.now()
        if (force or t >= self._map_next) and self.loop is not None:
            self._map_next = t + 0.5
            snap = self.loop.perception.map_snapshot()
            if snap is not None and snap.image is not None:
                if self._map is None or snap.version != self._map.version:
                    self._map = MapInput(np.asarray(snap.image), np.asarray(snap.origin, float),
                                         float(snap.resolution), int(snap.version))
        return self._map

    def reset(self) -> None:
        """A field reset: the task ends, the old map is gone."""
        self.navigator.stop("reset", "the field was reset")
        self.navigator.low.clear()
        self._map, self._map_next, self._cmd = None, -np.inf, (0.0, 0.0)

    # -- what the console shows and the recording keeps -----------------------------------
    def _observe(self, rec) -> None:
        nav = self.navigator
        if rec.status in (Status.BACKEND_FAULT, Status.BAD_INPUT) and nav.active:
            nav.pause("fault", rec.message)
        loop = self.loop
        rep = nav.report
        key = (rep.plan_version, rep.state, rep.reason, rep.task)
        t = rec.t
        if key != self._logged:
            if self._logged is not None or rep.task is not None:
                loop.event("autonomy", t=t, task=rep.task, state=rep.state, reason=rep.reason,
                            message=rep.message)
            self._logged = key
            self._log_next = -np.inf
        if rep.task is not None and (t >= self._log_next or key != self._logged):
            self._log_next = t + 0.5
            loop.recording.log("/snake/plan", t, self.view())  # encoded in the writer thread

    def summary(self) -> dict:
        """The run's autonomy figures (for ``run``'s JSON summary)."""
        rep = self.navigator.report
        ms = self.plan_ms
        return {"task": rep.task, "state": rep.state, "reason": rep.reason,
                "message": rep.message, "plans": len(ms), "replans": rep.replans,
                "plan_ms": {"median": round(float(np.median(ms)), 2),
                            "max": round(float(np.max(ms)), 2)} if ms else None,
                "check_steps": dict(self.verdicts),
                "mapped_area_m2": None if rep.mapped_area is None else round(rep.mapped_area, 3),
                "frontiers": rep.frontiers, "low_cells": len(self.navigator.low)}

    def view(self) -> AutonomyView:
        """The autonomy's state for :class:`~console.schema.state.LoopState` (any thread)."""
        return autonomy_view(self.navigator.report, self._running)


def autonomy_view(rep: NavReport, running: bool) -> AutonomyView:
    plan = np.asarray(rep.plan, float)
    chk = rep.check
    check = None if chk is None else LocalCheckView.model_construct(
        verdict=chk.verdict, desired=[float(chk.desired[0]), float(chk.desired[1])],
        chosen=[chk.v_t, chk.v_r],
        clearance=chk.clearance if np.isfinite(chk.clearance) else None,
        admissible=chk.admissible, candidates=chk.candidates)
    length = float(np.sum(np.linalg.norm(np.diff(plan, axis=0), axis=1))) if len(plan) > 1 else None
    return AutonomyView.model_construct(
        task=rep.task, state=rep.state, running=running, reason=rep.reason, message=rep.message,
        goal=None if rep.goal is None else [float(rep.goal[0]), float(rep.goal[1])],
        plan=np.round(plan, 4).tolist(), plan_version=rep.plan_version, plan_length=length,
        plan_ms=rep.plan_ms, replans=rep.replans, check=check, frontiers=rep.frontiers,
        mapped_area=rep.mapped_area)
