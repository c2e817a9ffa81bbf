"""The loop's state as typed messages: what one tick decided, what the console shows, what the
3D view draws. One declaration per field; the live loop, the loop process, replay, the web
API, the scene and the recorder all read these types (docs/design.md §8, §10).

* :class:`TickState` — one control tick, the ``/snake/state`` message of a recording;
* :class:`LoopState` — a tick plus the loop around it (case, parameters, health, recording,
  SLAM, events, replay position): the console's status, ``GET /api/state``;
* :class:`ConsoleState` — plus what only the web server knows (control ownership, 3D view);
* :class:`SceneData` — the big arrays the 3D view draws (obstacle points, scan, rays, map);
* :class:`Snapshot` — a :class:`LoopState` and its :class:`SceneData`, what
  ``snapshot()`` returns on every loop (live, in a process, or a replay).

Adding a field is one edit here: give it a default, set it where it is computed, and every
reader (recording, replay, ``/api/state``, the page through ``/api/schema``) has it. A reader
of an older recording gets the default.
"""

from __future__ import annotations

from dataclasses import dataclass
from dataclasses import field as dc_field
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict

from controller.status import Status

from .types import Num, Vec


class _Model(BaseModel):
    # Built with model_construct on the tick (no validation: the loop's own values); validated
    # when read back (replay). Unknown keys in a recording are ignored, not errors.
    model_config = ConfigDict(extra="ignore", arbitrary_types_allowed=True,
                              ser_json_inf_nan="null", frozen=False)


class TickState(_Model):
    """One control tick (``/snake/state``). Map frame, SI units."""

    t: float = 0.0
    """Seconds since the session start."""
    tick: int = 0
    """Ticks since the loop started (on a replay: the index of the state shown). In a
    recording, a gap in ``t`` with consecutive ``tick`` is a late tick (the loop overran); a
    gap in ``tick`` would be a lost message."""
    q: Vec = None
    """(n+2,) the configuration estimate the controller used [x_1, y_1, θ_1, φ_1..φ_{n−1}]."""
    q_true: Vec = None
    """(n+2,) true configuration (simulator only; else None)."""
    psi: Vec = None
    """(n−1,) measured pitch angles (rad)."""
    psi_ref: Vec = None
    """(n−1,) pitch references (rad)."""
    mode: int = -1
    """Index of the mode in the mode set in use (−1 before the first selection)."""
    lifted: list[int] = []
    """Link numbers the controller lifts (its view; the floor contact is ``contact``)."""
    u: Vec = None
    """(n−1,) yaw joint velocities commanded (rad/s)."""
    cmd: list[float] = [0.0, 0.0]
    """The operator command in effect [v_t m/s, v_r rad/s]."""
    V: Num = None
    V_s: Num = None
    V_l: Num = None
    V_o: Num = None
    d: list[Num] = []
    """(n,) distance d_i (m) from each link center to the nearest obstacle point (None: none
    within the display range)."""
    min_d: Num = None
    """min over links 2..n of d_i (m), as in the paper's Fig. 12."""
    status: Status = Status.IDLE
    status_message: str = ""
    """Why the robot moves as it does (the status message, or a fault's reason)."""
    limited_joints: list[int] = []
    """Joints (1-based) that set a joint-limit scale this tick."""
    pose_status: str = ""
    """The pose source's word on its estimate ("ok", or why it is degraded)."""
    odometry_residual: Num = None
    """RMS side-slip residual of the wheel constraints Ã ẇ − B̃ φ̇ of the kinematic odometry
    (m/s): the slip detector; None without odometry (no joint rates, or another pose source)."""
    clearance_true: list[Num] | None = None
    """(n,) true clearance (m) of each link body (simulator only)."""
    min_clearance: Num = None
    """min over links 2..n of the true clearance (m), beside ``min_d`` (simulator only)."""
    min_d_true: Num = None
    """min over links 2..n of the true distance from the link centre to the nearest obstacle
    (m): the truth of ``min_d`` (simulator only; paper Fig. 12)."""
    collisions: list[list[Any]] | None = None
    """True collisions since the previous truth sample, [[link, obstacle label, part], ...]
    with part "body" or "wheel" (simulator only)."""
    z: list[Num] | None = None
    """(n,) true height (m) above the floor of each link centre on its axis: the head
    centre, then the wheel axles of links 2..n (simulator only; docs/body.md)."""
    contact: list[bool] | None = None
    """(n−1,) true floor contact of the wheels of links 2..n, from the body model whatever
    the mode (simulator only). The controller's view is ``lifted``."""


class LoopStats(_Model):
    """Deadline accounting of the loop (:class:`console.runtime.pacing.PeriodStats`)."""

    ticks: int = 0
    rate_hz: Num = None
    tick_p99_ms: Num = None
    tick_max_ms: Num = None
    p50_ms: Num = None
    """Median period error |Δt − T| (ms)."""
    p99_ms: Num = None
    missed: int = 0
    """Ticks that started more than a whole period late."""
    late_switches: int = 0
    """Mode switches adopted after their t_k."""
    selection_misses: int = 0
    """Mode selections abandoned at their deadline (the mode was kept: ``selection_late``)."""


class HealthView(_Model):
    """The backend's health (:class:`hardware.backend.Health`)."""

    ok: bool = True
    message: str = ""
    devices: dict[str, str] = {}


class RecordingView(_Model):
    path: str
    samples: int = 0


class SlamStatus(_Model):
    """The SLAM's state for the operator (None in :class:`LoopState` when no SLAM runs)."""

    model_config = ConfigDict(extra="allow")
    scans: int = 0
    map_updates: int = 0
    beams_used: int = 0
    beams_dropped: int = 0
    scans_dropped: int | None = None
    """Scans the live worker could not take (it was behind); None when the SLAM runs inline."""
    prior: str | None = None
    """The motion prior of the last match: "odometry" (kinematic, eq. 1), "command" (the
    commanded ẇ_d: the setting, or the fallback without joint rates) or "none" (pure Hector)."""
    fit: Num = None
    """Fit test of the last match: fraction of its end points on occupied map cells."""
    degenerate: Num = None
    """Smallest eigenvalue of the last scan's information H/σ² (1/m², rotation at 1 m): small
    means the scan leaves a direction to the prior (a corridor's axis)."""
    degenerate_direction: list[float] | None = None
    """Its unit eigenvector (x, y, θ) in the map frame."""
    searches: int = 0
    """Scans on which the correlative recovery search ran (the match failed its fit test)."""
    recovered: int = 0
    """Scans whose pose the recovery search replaced."""
    inconsistent: int | None = None
    """Scans whose match failed the window test against the motion prior, and took the
    prior's pose (``consistency_window``); None when the test is off."""
    loop_closures: int | None = None
    """Loop-closure constraints accepted so far (to submaps well behind the live one); None
    when loop closure is off."""
    loop_correction: list[float] | None = None
    """The loop closure's correction T (x m, y m, θ rad): corrected pose = T ⊕ the front
    end's pose; None when loop closure is off."""


class FieldInfo(_Model):
    name: str | None = None
    description: str | None = None


class ReplayView(_Model):
    """Where a replay is (None on a live loop)."""

    t: float
    start: float
    end: float
    playing: bool
    speed: float
    file: str


class LocalCheckView(_Model):
    """The head's local check this step (:class:`controller.navigation.local_check.CheckResult`)."""

    verdict: str = "clear"
    """"clear" (the command asked for passed), "steered" (another one) or "blocked"."""
    desired: list[float] = [0.0, 0.0]
    """The follower's command [v_t m/s, v_r rad/s]."""
    chosen: list[float] = [0.0, 0.0]
    """What the check let through [v_t m/s, v_r rad/s]."""
    clearance: Num = None
    """Smallest distance (m) from the head to a point along the chosen arc (None: none near)."""
    admissible: int = 0
    candidates: int = 0


class AutonomyView(_Model):
    """The head's autonomy (docs/autonomy.md): its task, plan, the local check's choice and
    why it stopped. Map frame, SI units."""

    task: str | None = None
    """"goal", "explore", "path" (a given path through the local check) or None."""
    state: str = "idle"
    """idle, planning, driving, blocked (waiting for a safe move), paused, stopped."""
    running: bool = False
    """True while the autonomy drives the robot this tick."""
    reason: str | None = None
    """Why it stopped or is paused: goal_reached, no_path, blocked, explored, stuck, stale,
    overridden, released, e_stop, fault, cancelled, reset."""
    message: str = ""
    goal: list[float] | None = None
    """[x, y] (m): the goal, or exploration's frontier target."""
    plan: list[list[float]] = []
    """The path being followed, [[x, y], ...] (m)."""
    plan_version: int = 0
    plan_length: Num = None
    """Length of the plan (m)."""
    plan_ms: Num = None
    """How long the latest plan took (ms)."""
    replans: int = 0
    check: LocalCheckView | None = None
    frontiers: int | None = None
    """Exploration: frontier clusters in the latest plan."""
    mapped_area: Num = None
    """Area (m²) of the cells the map has seen."""


class LoopState(TickState):
    """A tick and the loop around it: the console's status line, panel and charts."""

    case: int | str | None = None
    """Obstacle source: 1 link sensors, 2 map, 3 both, or "oracle" (tests)."""
    mode_set: str | None = None
    params: dict[str, Any] = {}
    """The controller parameters in effect (:class:`controller.params.ControllerParams`)."""
    loop: LoopStats = LoopStats()
    health: HealthView = HealthView()
    estop: bool = False
    events: list[dict[str, Any]] = []
    """The latest events (mode switches, faults, operator actions), oldest first."""
    recording: RecordingView | None = None
    slam: SlamStatus | None = None
    field: FieldInfo | None = None
    map_version: int | None = None
    """Version of the occupancy map (changes when the map is updated)."""
    n_obstacles: int = 0
    """Obstacle points the controller sees this tick."""
    n_scan: int = 0
    """Points in the latest laser scan."""
    replay: ReplayView | None = None
    autonomy: AutonomyView | None = None
    """The head's autonomy (None on a loop without one, e.g. a replay)."""


class ControlView(_Model):
    """The teleop gate (:meth:`console.operator.teleop.TeleopGate.state`)."""

    owner: str | None = None
    clients: int = 0
    estop: bool = False
    estop_reason: str = ""
    armed: bool = False
    command: list[float] = [0.0, 0.0]
    status: str = "idle"
    age: Num = None
    """Seconds since the owner's last accepted command."""
    limits: dict[str, float] = {}


class ViserView(_Model):
    running: bool = False
    clients: int = 0


class CameraView(_Model):
    """The head camera as the console sees it (its frames go on ``/ws/camera``)."""

    frames: int = 0
    """Frames received since the console started."""
    problem: str | None = "no camera"
    """None while the camera delivers, else why not."""
    seq: int | None = None


class ConsoleState(LoopState):
    """What ``GET /api/state`` and ``/ws/state`` send: the loop's state, the control gate, the
    3D view and the head camera."""

    control: ControlView = ControlView()
    viser: ViserView = ViserView()
    camera: CameraView = CameraView()


@dataclass
class MapImage:
    """The occupancy grid as an 8-bit image (ROS OccupancyGrid order): ``image[r, c]`` is the
    cell whose lower-left corner is ``origin + (c, r) · resolution`` (map frame, m); 0 free,
    255 occupied, 127 unknown."""

    version: int
    origin: tuple[float, float]
    resolution: float
    image: np.ndarray | None
    """(rows, cols) uint8, or None when only the version is sent (the receiver has it)."""


@dataclass
class SceneData:
    """The arrays the 3D view draws (never sent as JSON to the page; map frame, m)."""

    obstacles: np.ndarray = dc_field(default_factory=lambda: np.zeros((0, 2)))
    """(N, 2) obstacle points the controller sees."""
    obstacle_sources: np.ndarray = dc_field(default_factory=lambda: np.zeros(0, np.uint8))
    """(N,) source of each point: 1 link sensor, 2 map, 3 oracle."""
    scan_points: np.ndarray | None = None
    """(K, 2) the latest laser scan at the estimated pose."""
    sensor_rays: np.ndarray | None = None
    """(S, 2, 2) link range sensor rays, origin to hit (or to the maximum range)."""
    sensor_hits: np.ndarray | None = None
    """(S,) bool, True where the sensor saw something."""
    map: MapImage | None = None
    field: dict[str, Any] | None = None
    """The field document (simulator, or a robot placed on a known field)."""


@dataclass
class Snapshot:
    """The latest tick for the console: its state (JSON) and its scene (arrays)."""

    state: LoopState
    scene: SceneData = dc_field(default_factory=SceneData)
