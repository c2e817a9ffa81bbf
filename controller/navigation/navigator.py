"""The head's autonomy as one state machine (docs/autonomy.md): plan on the SLAM map, follow
the plan with pure pursuit, pass every command through the local check, replan when the map
changes along the path or the head leaves it, and say why it stops.

Tasks: ``goal`` (a point in the map frame), ``explore`` (frontiers until none is reachable)
and ``path`` (a given path, e.g. a field's, followed as it is: the local check alone guards
it). :meth:`Navigator.update` is called at the follower's rate with the head pose estimate,
the obstacle points the robot sees and, when it changed, the map; it returns (v_t, v_r) and
nothing else: the body is the controller's. Whether the operator lets it drive is the
caller's business (``engaged``); while not engaged it keeps its plan up to date and returns
zero.

Planning may run elsewhere: ``submit(fn, *args)`` returns a future (``done()``,
``result()``), e.g. ``ProcessPoolExecutor.submit``; the default runs it at once. While a
replan is in flight the head keeps following the previous plan.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .body_guard import BodyGuard, GuardResult
from .grid import UNKNOWN_VALUE
from .local_check import BLOCKED, CheckResult, local_check
from .low_layer import LowObstacles, Reading
from .params import NavParams
from .paths import distance_to_path, mapped_area, path_blocked
from .planner import Plan
from .planning import MapInput, plan_job
from .pure_pursuit import PurePursuit

IDLE, PLANNING, DRIVING, WAITING, PAUSED, STOPPED = (
    "idle", "planning", "driving", "blocked", "paused", "stopped")
"""Navigator states (``WAITING``: the local check finds no move; it waits, up to
``blocked_timeout``)."""
GOAL_REACHED, NO_PATH, BLOCKED_REASON, EXPLORED, STUCK = (
    "goal_reached", "no_path", "blocked", "explored", "stuck")
"""Reasons the navigator itself stops for (the console adds stale, overridden, released,
e_stop, fault)."""


class _Done:
    """A future that is already done (planning inline)."""

    def __init__(self, value: Any):
        self._value = value

    def done(self) -> bool:
        return True

    def result(self) -> Any:
        return self._value


def _inline(fn: Callable, *args: Any) -> _Done:
    return _Done(fn(*args))


@dataclass
class _Progress:
    """The stuck watch: since when (s) the head has stayed within ``stuck_distance`` of
    ``xy`` (m, map), and how far it was asked to go since (m)."""

    since: float
    xy: np.ndarray
    last: float
    """When (s) the last forward command ``v_t`` (m/s) was sent."""
    v_t: float
    asked: float


@dataclass
class NavReport:
    """What the navigator is doing, for the console and the recording (map frame, SI)."""

    task: str | None = None
    """"goal", "explore", "path" or None."""
    state: str = IDLE
    reason: str | None = None
    """Why it stopped (or waits): goal_reached, no_path, blocked, explored, stuck, or the console's
    stale, overridden, released, e_stop, fault."""
    message: str = ""
    goal: np.ndarray | None = None
    """(2,) the goal, or exploration's current frontier target."""
    plan: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    """(M, 2) the path being followed."""
    plan_version: int = 0
    plan_ms: float | None = None
    """How long the latest plan took (ms)."""
    replans: int = 0
    check: CheckResult | None = None
    """The local check's latest choice."""
    guard: GuardResult | None = None
    """The body guard's latest verdict (the scale the check's choice was driven at)."""
    frontiers: int | None = None
    """Exploration: frontier clusters in the latest plan (reachable or not)."""
    mapped_area: float | None = None
    """Area (m²) of the map's seen cells."""


class Navigator:
    """See the module docstring.

    Parameters
    ----------
    half_length, half_width : the head's rectangle (l, body_width / 2) (m)
    params : :class:`NavParams`
    submit : ``submit(fn, *args) -> future``; default: plan inline
    """

    def __init__(self, half_length: float, half_width: float, params: NavParams | None = None,
                 submit: Callable[..., Any] | None = None):
        self.half_length, self.half_width = float(half_length), float(half_width)
        self.params = (params or NavParams()).validate()
        self.submit = submit or _inline
        self.report = NavReport()
        self._pilot: PurePursuit | None = None
        self._future = None
        self._map: MapInput | None = None
        self._plan_map_version: int | None = None
        self._tolerance = self.params.goal_tolerance
        self._target: np.ndarray | None = None
        self._visited: list[np.ndarray] = []
        self._blocked_since: float | None = None
        self._stalled_since: float | None = None
        self._progress: _Progress | None = None
        self._paused_from = DRIVING
        self._body: np.ndarray | None = None
        self.low = LowObstacles()
        """The link sensors' obstacles the map does not hold (below the laser plane)."""
        p = self.params
        self.guard = BodyGuard(half_length, half_width, p.guard_margin, p.speed * p.horizon,
                               hold=p.blocked_timeout)
        """Slows the head while a trailing link closes on an obstacle (``body_guard.py``)."""

    @property
    def radius(self) -> float:
        """Inflation radius r = half-width + margin (m)."""
        return self.half_width + self.params.margin

    @property
    def body_radius(self) -> float:
        """How far (m) from the trailing links' centre line the plan counts as their obstacle."""
        return self.half_width + self.params.body_clearance

    @property
    def snap(self) -> float:
        """How far (m) from the head a plan may start: just past the obstacle its own body
        makes (r + body radius + the head's length)."""
        return self.radius + self.body_radius + 2 * self.half_length

    @property
    def active(self) -> bool:
        """A task is set and not finished."""
        return self.report.task is not None and self.report.state != STOPPED

    # -- tasks -----------------------------------------------------------------------------
    def start_goal(self, goal_xy, tolerance: float | None = None) -> None:
        """Drive the head to ``goal_xy`` (2,) (map, m), within ``tolerance`` (m)."""
        goal = np.asarray(goal_xy, float).reshape(2)
        if not np.all(np.isfinite(goal)):
            raise ValueError("the goal must be two finite numbers (m)")
        self._new_task("goal", goal)
        self._tolerance = self.params.goal_tolerance if tolerance is None else float(tolerance)

    def start_explore(self) -> None:
        """Explore: drive to the nearest reachable frontier until none is left."""
        self._new_task("explore", None)
        self._visited = []

    def start_path(self, path: np.ndarray, goal_center: np.ndarray, goal_radius: float) -> None:
        """Follow a given path (P, 2) to the goal disc, through the local check only."""
        path = np.asarray(path, float)
        self._new_task("path", np.asarray(goal_center, float))
        self._pilot = PurePursuit(path, goal_center, goal_radius, speed=self.params.speed,
                                  lookahead=self.params.lookahead, v_r_max=self.params.v_r_max)
        self.report.plan, self.report.plan_version, self.report.state = path, 1, DRIVING

    def stop(self, reason: str, message: str = "") -> None:
        """End the task (E-stop, cancel, or a reason of the caller's)."""
        if self.report.task is None:
            return
        self._future = None
        self.report.state, self.report.reason, self.report.message = STOPPED, reason, message

    def pause(self, reason: str, message: str = "") -> None:
        """The operator does not let it drive: hold still, keep the task (the caller resumes
        it by calling :meth:`update` with ``engaged`` again)."""
        if self.active:
            if self.report.state != PAUSED:
                self._paused_from = self.report.state
            self.report.state, self.report.reason, self.report.message = PAUSED, reason, message
        self._blocked_since, self._progress = None, None

    def _new_task(self, task: str, goal: np.ndarray | None) -> None:
        self.report = NavReport(task=task, state=PLANNING, goal=goal,
                                plan_version=self.report.plan_version,
                                replans=0, mapped_area=self.report.mapped_area)
        self._pilot, self._future, self._target = None, None, goal
        self._plan_map_version, self._blocked_since = None, None
        self._stalled_since, self._progress = None, None
        self.guard.reset()

    # -- the step --------------------------------------------------------------------------
    def update(self, t: float, w: np.ndarray, points: np.ndarray, map_input: MapInput | None,
               engaged: bool = True, w_follow: np.ndarray | None = None,
               tree=None, body: np.ndarray | None = None,
               sensed: np.ndarray | None = None,
               reading: Reading | None = None,
               links: np.ndarray | None = None) -> tuple[float, float]:
        """One step at time ``t`` (s): head pose estimate ``w`` (3,), obstacle points (P, 2)
        (map frame), the map when it changed (else None or the same), whether the operator
        lets it drive, the pose the follower steers from (default ``w``), and points along
        the trailing links (:func:`body_points`), which the plans treat as an obstacle, and
        the link sensors' points (K, 2), whose points the map does not explain join
        :attr:`low` (a replan when one comes near the path), and their latest ``reading``,
        whose cones clear the points of :attr:`low` they see through, and the trailing
        links' poses (L, 3) [x_i, y_i, θ_i], which the body guard keeps off the points
        (:mod:`.body_guard`; None: no guard). Returns (v_t m/s, v_r rad/s)."""
        rep, p = self.report, self.params
        w = np.asarray(w, float)
        self._body = body
        if map_input is not None:
            changed = self._map is None or map_input.version != self._map.version
            self._map = map_input
            if changed:
                rep.mapped_area = mapped_area(map_input)
                self._on_map_change(w)
        if rep.task is None or rep.state == STOPPED:
            return 0.0, 0.0
        if self._map is not None:
            if sensed is not None and len(sensed):
                self._on_sensed(w, sensed)
            if reading is not None:
                self._on_sensed(w, *reading.points())
        if reading is not None:
            self.low.clear_seen_free(reading)
        self._collect()
        if rep.state == STOPPED:
            return 0.0, 0.0
        if rep.task in ("goal", "explore") and self._pilot is None and self._future is None:
            self._request(w)
            self._collect()
            if rep.state == STOPPED or self._pilot is None:
                return 0.0, 0.0
        if not engaged:
            return 0.0, 0.0
        if rep.state == PAUSED:
            rep.state, rep.reason, rep.message = self._paused_from, None, ""
        if self._pilot is None:
            rep.state = PLANNING
            return 0.0, 0.0
        if rep.task == "goal" and np.linalg.norm(w[:2] - rep.goal) <= self._tolerance:
            self.stop(GOAL_REACHED, f"goal reached ({np.linalg.norm(w[:2] - rep.goal):.3f} m "
                      "from it)")
            return 0.0, 0.0
        if rep.task != "path" and self._future is None and \
                distance_to_path(w[:2], rep.plan)[0] > p.leave_distance:
            self._request(w, replan=True)  # the head left the plan: plan from where it is
            self._collect()
            if rep.state == STOPPED:
                return 0.0, 0.0
        follow = w if w_follow is None else np.asarray(w_follow, float)
        desired = self._pilot.command(follow)
        if self._pilot.done:
            if rep.task == "explore":
                self._visited.append(self._target.copy())
                self._pilot = None
                self._request(w)
                return 0.0, 0.0
            self.stop(GOAL_REACHED, "goal reached")
            return 0.0, 0.0
        near = self.low.hard(p.margin)
        if len(near):  # seen from near, they lie where the obstacle is: the check keeps them
            points = np.vstack([np.asarray(points, float).reshape(-1, 2), near])
            tree = None
        res = local_check(w, desired, points, self.half_length, self.half_width, p.speed,
                          p.v_r_max, p.horizon, p.samples, p.check_margin, p.n_v, p.n_w,
                          tree=tree)
        rep.check = res
        if res.verdict == BLOCKED:
            self._progress = None
            if self._blocked_since is None:
                self._blocked_since = t
                if rep.task != "path" and self._future is None:
                    self._request(w, replan=True)
            rep.state = WAITING
            rep.reason = BLOCKED_REASON
            rep.message = "the local check finds no safe move: waiting"
            if t - self._blocked_since >= p.blocked_timeout:
                self.stop(BLOCKED_REASON, f"blocked for {p.blocked_timeout:g} s: no safe move "
                          "for the head")
            return 0.0, 0.0
        self._blocked_since = None
        if res.v_t <= 0.0 < desired[0]:  # it may only turn on the spot: no forward move left
            # plan again when that starts and every blocked_timeout while it lasts; it does
            # not stop the task: a moving box that stands in the way passes
            if self._stalled_since is None or t - self._stalled_since >= p.blocked_timeout:
                self._stalled_since = t
                if rep.task != "path" and self._future is None:
                    self._request(w, replan=True)
        else:
            self._stalled_since = None
        if self._stuck(t, w, res.v_t):
            return 0.0, 0.0
        rep.state, rep.reason, rep.message = DRIVING, None, ""
        scale = 1.0
        if links is not None and self.params.body_guard == "on":
            rep.guard = g = self.guard.update(w, links, points, tree, t)
            scale = g.scale
            if g.yielding:
                rep.message = (f"the body guard held the head {p.blocked_timeout:g} s and stands "
                               f"aside: link {g.link} is {g.clearance:.3f} m from an obstacle")
            elif g.link is not None and scale < 1.0:
                rep.message = (f"slowed to {scale:.0%}: link {g.link} is {g.clearance:.3f} m "
                               "from an obstacle and closing")
        return res.v_t * scale, res.v_r * scale

    def _stuck(self, t: float, w: np.ndarray, v_t: float) -> bool:
        """Watch that the head follows the forward commands it is given (``stuck_timeout``):
        stop with STUCK when it has not, and say so. Any step without a forward command
        (waiting, turning on the spot, paused) starts the watch again."""
        p = self.params
        if p.stuck_timeout <= 0.0 or v_t <= 0.0:
            self._progress = None
            return False
        g = self._progress
        if g is None or np.linalg.norm(w[:2] - g.xy) >= p.stuck_distance:
            self._progress = _Progress(t, w[:2].copy(), t, v_t, 0.0)
            return False
        g.asked += g.v_t * (t - g.last)  # the last command was held until now
        g.last, g.v_t = t, v_t
        if t - g.since >= p.stuck_timeout and g.asked >= 2.0 * p.stuck_distance:
            moved = float(np.linalg.norm(w[:2] - g.xy))
            guard = self.report.guard
            why = ("the body does not follow (see the controller's status)"
                   if guard is None or guard.link is None or guard.scale >= 1.0 else
                   f"the body guard holds it: link {guard.link} is {guard.clearance:.3f} m from "
                   "an obstacle, and the redundancy does not move it off")
            self.stop(STUCK, f"the head moved {moved:.3f} m in {t - g.since:.0f} s while asked "
                      f"for {g.asked:.2f} m: {why}")
            return True
        return False

    # -- planning --------------------------------------------------------------------------
    def _request(self, w: np.ndarray, replan: bool = False) -> None:
        rep = self.report
        if self._map is None:  # the first scan is yet to come: keep planning
            return
        kind = "explore" if rep.task == "explore" else "goal"
        exclude = np.asarray(self._visited) if self._visited else None
        self._future = self.submit(plan_job, kind, self._map, w[:2].copy(),
                                   None if kind == "explore" else rep.goal, self._tolerance,
                                   self.radius, self.params, exclude, self._body,
                                   self.body_radius, self.snap, self.low.points.copy(),
                                   self.low.hard(self.params.margin))
        self._plan_map_version = self._map.version
        if replan:
            rep.replans += 1

    def _collect(self) -> None:
        fut = self._future
        if fut is None or not fut.done():
            return
        self._future = None
        plan: Plan = fut.result()
        rep = self.report
        rep.plan_ms = 1e3 * plan.duration
        if rep.task == "explore":
            rep.frontiers = plan.frontiers
        if not plan.ok:
            if rep.task == "explore":
                self.stop(EXPLORED, f"{plan.message}: exploration done, "
                          f"{rep.mapped_area or 0.0:.2f} m² mapped")
            else:
                self.stop(NO_PATH, plan.message)
            return
        rep.plan, rep.plan_version = plan.path, rep.plan_version + 1
        self._target = plan.target
        if rep.task == "explore":
            rep.goal = plan.target
        p = self.params
        self._pilot = PurePursuit(plan.path, plan.target, self._tolerance, speed=p.speed,
                                  lookahead=p.lookahead, v_r_max=p.v_r_max)
        if rep.state == PLANNING:
            rep.state = DRIVING

    def _on_sensed(self, w: np.ndarray, sensed: np.ndarray,
                   spread: np.ndarray | None = None) -> None:
        """New link-sensor points the map does not explain: replan if one lies nearer than r
        to the rest of the path (docs/autonomy.md §1.8)."""
        m = self._map
        new = self.low.add(sensed, m.image, m.origin, m.resolution, spread)
        if not len(new) or self._pilot is None or self._future is not None \
                or self.report.task not in ("goal", "explore"):
            return
        rest = self._pilot.remaining()
        if len(rest) and distance_to_path(new, rest).min() < self.radius:
            self._request(w, replan=True)

    def _on_map_change(self, w: np.ndarray) -> None:
        """The map changed: replan if it now blocks the rest of the path, or if exploration's
        target is no longer at the border of the unknown."""
        rep = self.report
        if rep.task not in ("goal", "explore") or rep.state == STOPPED or self._future is not None:
            return
        m = self._map
        self.low.forget_explained(m.image, m.origin, m.resolution)
        if self._pilot is None:
            return
        if path_blocked(m, self._pilot.remaining(), self.radius, self.params.occupied):
            self._request(w, replan=True)
            return
        if rep.task == "explore" and self._target is not None:
            c = np.floor((self._target - m.origin) / m.resolution).astype(int)
            n = max(1, int(round(self.params.plan_resolution / m.resolution)))
            win = m.image[max(c[1] - n, 0):c[1] + n + 1, max(c[0] - n, 0):c[0] + n + 1]
            if not np.any(win == UNKNOWN_VALUE):  # the target is seen now: the next one
                self._pilot = None
                self._request(w, replan=True)
