"""SimBackend: the wheeled snake on a virtual floor, behind the same :class:`Backend` seam.

Kinematics (paper eq. 1, docs/design.md §1–2). The commanded yaw velocities drive the joints
(saturated per joint at ``yaw_speed_limit`` and stopped at ``±yaw_limit``, as servos do).
The head velocity ẇ is what the wheels that are *actually* on the floor impose:
:func:`controller.model.head_velocity_from_joints` solves Ã ẇ = B̃ u over the grounded links
in the least-squares sense. With a consistent u (e.g. eq. 3) the residual is zero; otherwise
the wheels slip sideways and the residual n_i·ṗ_i (m/s) is reported in
:attr:`GroundTruth.slip` and :meth:`health` — never hidden. With fewer than three grounded
links (or a straight body) ẇ is the minimum-norm solution. Integration is the explicit
midpoint rule (RK2) on internal substeps (``substep``, default 10 ms) independent of the
control rate. Substeps also end at every read and at a write that comes more than
``WRITE_SLACK`` after the last integration; a sensor instant inside a substep is
sampled at the interpolated state (not split), so a 100 Hz loop costs one step per tick.
Over 20 s of driving, 10 ms RK2 differs from 1 ms RK2 by about 2 µm; each step costs two
evaluations of eq. 1 (~40 µs). The joint velocities are piecewise constant
between writes, as a servo's goal velocity is.

Pitch joints move toward ``psi_ref`` at the servos' speed limit ``pitch_speed`` (rad/s).
**Floor contact comes from the body model**, never from the mode: at every substep in which
a pitch joint moved, :func:`controller.body.rest` rests the rigid body (joints held) on the
flat floor, and the wheels it puts on the floor are the grounded ones, whatever the
controller's mode says. Their heights, the head's attitude (for the sensors) and the
contacts are in :attr:`GroundTruth.z`, ``attitude`` and ``contact`` (docs/body.md).

Time. The backend owns a :class:`~hardware.backend.Clock` (``clock=``, also
``backend.clock``). :meth:`read` and :meth:`write` first bring the simulation to
``clock.now()``. A control loop paces itself with ``backend.clock.wait_until(t_next)`` (or
``sleep_until``) and so runs unchanged on either clock:

* *as fast as the CPU allows*: a :class:`~hardware.backend.SimClock` (the default) jumps to
  ``t_next`` at once; tests may also call :meth:`advance` (dt);
* *real time*: a :class:`~hardware.backend.WallClock` sleeps; each read integrates up to now.

:meth:`step_to` (t) integrates to any later time directly. Sensors fire on their own
schedules from the configure time: link range sensors every 1/``range_sensor.rate`` s and
the laser every 1/``laser.rate`` s, and the clearance/collision ground truth every
1/``truth_rate`` s, each from the state at that instant; :meth:`read`
returns the latest link readings and the newest scan not yet returned (older unread scans
are dropped, like a driver that keeps the last frame).

Lifecycle in the simulator: INACTIVE = torque off (yaw velocities zero; the pitch joints
go limp and the lifted links settle back to the floor at ``pitch_speed``); ACTIVE = torque on
(velocities zeroed on entry, pitch held at its present angle).
"""

from __future__ import annotations

from collections import deque

import numpy as np

from controller.body import BodyPose, head_rotation, rest
from controller.kinematics import link_angles, link_centers
from controller.laser_filter import filter_scan
from controller.model import constraint_rows, head_velocity_from_joints
from controller.robot import RobotParams
from controller.self_view import filter_readings, masked_note
from controller.world.field import Field, load_field

from ..backend import Backend, BackendState, Clock, GroundTruth, Health, Measurements, SimClock
from .sensors import LaserSim, LinkRangeSim
from .truth import link_clearance

ENCODER_RESOLUTION = 2 * np.pi / 4096
"""Dynamixel X position resolution (rad/tick): readings are quantised to it."""

VELOCITY_RESOLUTION = 0.229 * 2 * np.pi / 60
"""Dynamixel X velocity resolution (rad/s per unit, 0.229 rpm): rate readings are quantised
to it."""

WRITE_SLACK = 2e-3
"""Seconds since the last integration below which a write does not integrate first."""

SLIP_WARN = 1e-3
"""Side slip (m/s) above which :meth:`SimBackend.health` reports the wheels slipping."""


class SimBackend(Backend):
    """The simulated robot on a field (see the module docstring for model, time and rules).

    Parameters
    ----------
    field : a :class:`Field` or a shipped field name / file path (default "A")
    robot : robot parameters (default :class:`RobotParams`); ``field.phi`` must have n−1 angles
    seed : seed of the ``numpy.random.Generator`` behind all noise and dropouts
    clock : time base (default a new :class:`SimClock` at 0)
    substep : integration step (s)
    noise : False turns off sensor and encoder noise (tests)
    encoder_sigma : yaw/pitch encoder noise (rad) before quantisation
    velocity_sigma : yaw rate reading noise (rad/s) before quantisation to 0.229 rpm
    truth_rate : rate (Hz) of the clearance/collision ground truth (≈0.4 ms each): at
        0.05 m/s the body moves 2.5 mm between samples at the default 20 Hz
    driver_filters : apply the drivers' filters to what :meth:`read` returns, as on the robot:
        the laser's (:mod:`controller.laser_filter`, if ``laser.filter``) to the scans and the
        link sensors' mask of the robot's own body (:mod:`controller.self_view`, if
        ``range_sensor.filter``) to the readings; False gives the raw data the emulators
        stream (the bus backend filters them)
    """

    def __init__(self, field: Field | str = "A", robot: RobotParams | None = None,
                 seed: int = 0, clock: Clock | None = None, substep: float = 1e-2,
                 noise: bool = True, encoder_sigma: float = 5e-4, truth_rate: float = 20.0,
                 velocity_sigma: float = 5e-3, driver_filters: bool = True):
        super().__init__()
        self.field = field if isinstance(field, Field) else load_field(field)
        self.robot = (robot or RobotParams()).validate()
        self.n = self.robot.n
        if len(self.field.phi) != self.n - 1:
            raise ValueError(f"field '{self.field.name}' robot.phi has {len(self.field.phi)} "
                             f"angles, the robot needs n−1 = {self.n - 1}")
        self.clock = clock or SimClock()
        self.seed, self.substep, self.noise = seed, float(substep), noise
        self.encoder_sigma, self.truth_rate = encoder_sigma, float(truth_rate)
        self.velocity_sigma = float(velocity_sigma)
        self.driver_filters = bool(driver_filters)
        self._reset_state()

    # ---- public sim-only API ----------------------------------------------------------
    @property
    def t(self) -> float:
        """Simulation time (s)."""
        return self._t

    @property
    def q_true(self) -> np.ndarray:
        return self._q.copy()

    @property
    def psi_true(self) -> np.ndarray:
        return self._psi.copy()

    @property
    def lifted(self) -> frozenset[int]:
        """Links whose wheels are off the floor now (body model, docs/body.md)."""
        return frozenset(int(k) + 2 for k in np.flatnonzero(~self._grounded))

    @property
    def body_pose(self) -> BodyPose:
        """The true resting pose of the body in the vertical plane (heights, attitudes,
        contacts) for the true pitch angles."""
        return self._pose

    def head_attitude(self) -> tuple[np.ndarray, np.ndarray]:
        """The head's true pose for the sensors: centre (3,) in ``map`` (m, z above the floor)
        and rotation (3, 3) of the head frame (x forward, y left, z up) in ``map``."""
        q = self._q
        centre = np.array([q[0], q[1], float(self._pose.z[0])])
        return centre, head_rotation(float(q[2]), float(self._pose.head_pitch))

    def advance(self, dt: float) -> None:
        """Advance a :class:`SimClock` by dt (s) and integrate to it."""
        if not isinstance(self.clock, SimClock):
            raise TypeError("advance() needs a SimClock; with a wall clock just read()")
        self.step_to(self.clock.advance(dt))

    def step_to(self, t: float) -> None:
        """Integrate the true state to time t (s); sensors fire on the way. Earlier t: no-op.

        Substeps end at t; a sensor instant inside a substep is sampled at the state
        interpolated linearly over that substep (error O(dt²), like the RK2 step itself).
        """
        while self._t < t - 1e-12:
            t0, q0 = self._t, self._q.copy()
            self._substep(min(self.substep, t - self._t))
            self._fire_sensors(t0, q0)

    def _fire_sensors(self, t0: float, q0: np.ndarray) -> None:
        t1, q1 = self._t, self._q
        span = t1 - t0
        for name in ("truth", "range", "scan"):
            while getattr(self, f"_next_{name}") <= t1 + 1e-12:
                te = getattr(self, f"_next_{name}")
                w = min(max((te - t0) / span, 0.0), 1.0) if span > 0 else 1.0
                getattr(self, f"_sample_{name}")(q0 + w * (q1 - q0), te)

    def obstacle_points(self, spacing: float = 0.02, t: float | None = None,
                        min_height: float = 0.0) -> np.ndarray:
        """Oracle obstacle source: (N, 2) points (m, map frame) along every obstacle boundary
        at time t (default now), at most ``spacing`` apart."""
        snap = self.field.world.at(self._t if t is None else t)
        return snap.boundary_points(spacing, min_height)[0]

    def reset(self, field: Field | str | None = None, seed: int | None = None) -> None:
        """Start over (optionally on another field / seed): back to UNCONFIGURED state values
        at the current clock time; call configure() and activate() again."""
        if field is not None:
            self.field = field if isinstance(field, Field) else load_field(field)
        if seed is not None:
            self.seed = seed
        self._reset_state()
        self._state = BackendState.UNCONFIGURED

    # ---- lifecycle hooks ------------------------------------------------------------
    def _on_configure(self) -> None:
        self._reset_state()

    def _on_activate(self) -> None:
        self._torque = True
        self._u[:] = 0.0
        self._psi_ref = self._psi.copy()

    def _on_deactivate(self) -> None:
        self._torque = False
        self._u[:] = 0.0

    def _on_write(self, u: np.ndarray, psi_ref: np.ndarray) -> None:
        # The previous command holds until now. On a wall clock only a little time has passed
        # since the read of the same tick; integrating that sliver would cost a whole RK2 step,
        # so it is folded into the next step (the command then starts ≤ WRITE_SLACK early).
        if self.clock.now() - self._t > WRITE_SLACK:
            self.step_to(self.clock.now())
        self._u, self._psi_ref = u.copy(), psi_ref.copy()

    def _on_stop(self) -> None:
        self.step_to(self.clock.now())
        self._u[:] = 0.0
        self._psi_ref = self._psi.copy()

    def _on_read(self) -> Measurements:
        self.step_to(self.clock.now())
        phi, psi = self._encoder(self._q[3:]), self._encoder(self._psi)
        phi_dot = self._rate(self._joint_velocity(self._q[3:]))
        self._deliver_ranges(self._t)
        if not self._ranges_masked:  # the driver's, once a reading: the robot's own body
            if self.driver_filters:
                self._ranges, masked = filter_readings(self._ranges, phi, psi, self.robot)
                self._self_masked += masked
            self._ranges_masked = True
        # The driver filter, as on the robot: from the measured joint angles.
        scan, self._scan = self._scan, None
        if self.driver_filters:
            scan = filter_scan(scan, phi, psi, self.robot)
        slip, self._slip_peak = self._slip_peak, np.zeros(self.n - 1)
        pose = self._pose
        truth = GroundTruth(q_true=self._q.copy(), psi_true=self._psi.copy(),
                            lifted=self.lifted, collisions=list(self._collisions),
                            clearance=self._clearance.copy(), clearance_t=self._truth_t,
                            slip=slip, z=pose.z.copy(), contact=pose.contact.copy(),
                            attitude=pose.attitude.copy(), center_distance=self._center_d.copy())
        self._last_slip = float(np.max(np.abs(slip))) if len(slip) else 0.0
        return Measurements(t=self._t, phi=phi, psi=psi, ranges=self._ranges.copy(),
                            ranges_t=self._ranges_t, scan=scan, truth=truth,
                            phi_dot=phi_dot)

    def health(self) -> Health:
        slip = max(self._last_slip, float(np.max(np.abs(self._slip_peak))))
        torque = "torque on" if self._torque else "torque off"
        devices = {"yaw_servos": torque, "pitch_servos": torque,
                   "range_sensors": masked_note("ok", self._self_masked), "laser": "ok"}
        msg = f"simulator on field '{self.field.name}', state {self.state.value}"
        if slip > SLIP_WARN:
            msg += f"; wheels slipping sideways (max {slip:.4f} m/s): command inconsistent"
            devices["wheels"] = f"slipping {slip:.4f} m/s"
        else:
            devices["wheels"] = "ok"
        return Health(ok=self.state is not BackendState.ERROR, message=msg, devices=devices,
                      metrics={"slip_max": slip, "sim_time": self._t,
                               "range_self_masked": float(self._self_masked)})

    # ---- internals -------------------------------------------------------------------
    def _reset_state(self) -> None:
        self.rng = np.random.default_rng(self.seed)
        self._rate_rng = np.random.default_rng([self.seed, 1])  # own stream: others unchanged
        self._links = LinkRangeSim(self.robot, self.rng, self.noise)
        self._laser = LaserSim(self.robot, self.rng, self.noise)
        self._t = self.clock.now()
        self._q = self.field.q0.astype(float)
        self._psi = np.zeros(self.n - 1)
        self._psi_ref = np.zeros(self.n - 1)
        self._u = np.zeros(self.n - 1)
        self._torque = False
        self._set_pose()
        self._slip_peak = np.zeros(self.n - 1)
        self._last_slip = 0.0
        self._ranges = np.full(len(self._links.mounting), np.nan)
        self._ranges_t = float("nan")
        self._ranges_masked = True
        self._self_masked = 0
        self._pending: deque[tuple[float, np.ndarray]] = deque()
        self._scan = None
        self._truth_prev = None
        self._next_range = self._next_scan = self._next_truth = self._t
        self._fire_sensors(self._t, self._q.copy())

    def _sample_range(self, q: np.ndarray, t: float) -> None:
        # A reading comes ``latency`` s after its measurement (docs/hardware.md).
        reading = self._links.measure(q, self.field.world.at(t), psi=self._psi)
        self._pending.append((t + self._links.latency, reading))
        self._next_range += self._links.period
        self._deliver_ranges(self._t)

    def _deliver_ranges(self, now: float) -> None:
        while self._pending and self._pending[0][0] <= now + 1e-12:
            self._ranges_t, self._ranges = self._pending.popleft()
            self._ranges_masked = False

    def _sample_truth(self, q: np.ndarray, t: float) -> None:
        snap = self.field.world.at(t)
        prev = self._truth_prev  # the body swept since the last sample: no contact is missed
        self._clearance, self._collisions = link_clearance(
            q, snap, self.robot, q_prev=None if prev is None else prev[0],
            snap_prev=None if prev is None else prev[1])
        d = snap.point_distances(link_centers(q, self.robot.l))
        self._center_d = d.min(axis=1) if d.shape[1] else np.full(self.n, np.inf)
        self._truth_prev = (q.copy(), snap)
        self._truth_t = t
        self._next_truth += 1.0 / self.truth_rate

    def _sample_scan(self, q: np.ndarray, t: float) -> None:
        self._scan = self._laser.measure(q, self.field.world.at(t), t, psi=self._psi)
        self._next_scan += self._laser.period

    def _encoder(self, angles: np.ndarray) -> np.ndarray:
        a = angles
        if self.noise and self.encoder_sigma > 0:
            a = a + self.rng.normal(0.0, self.encoder_sigma, a.shape)
        return np.round(a / ENCODER_RESOLUTION) * ENCODER_RESOLUTION

    def _rate(self, u: np.ndarray) -> np.ndarray:
        """Present Velocity of the yaw servos: the delivered rate plus noise, quantised."""
        if self.noise and self.velocity_sigma > 0:
            u = u + self._rate_rng.normal(0.0, self.velocity_sigma, u.shape)
        return np.round(u / VELOCITY_RESOLUTION) * VELOCITY_RESOLUTION

    def _substep(self, dt: float) -> None:
        """One substep of dt (s): pitch at its rate limit, then yaw and head by the explicit
        midpoint rule (RK2) on q with the servo velocities held over the step."""
        r = self.robot
        psi_goal = self._psi_ref if self._torque else np.zeros(self.n - 1)
        if np.any(self._psi != psi_goal):
            step = r.pitch_speed * dt
            self._psi = self._psi + np.clip(psi_goal - self._psi, -step, step)
            self._set_pose()
        u = self._joint_velocity(self._q[3:])
        if np.any(u != 0):
            k1 = self._q_dot(self._q, u)
            k2 = self._q_dot(self._q + 0.5 * dt * k1, u)
            self._q = self._q + dt * k2
            self._q[3:] = np.clip(self._q[3:], -r.yaw_limit, r.yaw_limit)
        self._t += dt

    def _set_pose(self) -> None:
        """Rest the body for the true ψ: heights, attitudes and the wheels on the floor."""
        self._pose = rest(self._psi, self.robot)
        self._grounded = self._pose.contact

    def _joint_velocity(self, phi: np.ndarray) -> np.ndarray:
        """Yaw velocities the servos deliver (rad/s): the command saturated at the speed limit,
        zero while torque is off and at an angle limit in the direction of the limit."""
        r = self.robot
        if not self._torque:
            return np.zeros(self.n - 1)
        u = np.clip(self._u, -r.yaw_speed_limit, r.yaw_speed_limit)
        at_limit = ((phi >= r.yaw_limit) & (u > 0)) | ((phi <= -r.yaw_limit) & (u < 0))
        return np.where(at_limit, 0.0, u)

    def _q_dot(self, q: np.ndarray, u: np.ndarray) -> np.ndarray:
        """q̇ (n+2,): ẇ from the grounded wheels (least squares), φ̇ = u; records the slip."""
        A, B = constraint_rows(link_angles(q), self.robot.l)
        w_dot, slip = head_velocity_from_joints(A, B, self._grounded, u)
        np.maximum(self._slip_peak, np.abs(slip), out=self._slip_peak)
        return np.concatenate([w_dot, u])
