"""BusBackend: the physical snake behind the same :class:`~hardware.backend.Backend` seam as
the simulator: Dynamixel X servos and link sensor boards on one Protocol 2.0 bus, and a
Hokuyo SCIP 2.0 laser on its own port (docs/design.md §6, ``docs/hardware.md``).

What each lifecycle state means on the bus:

* ``configure``: open both ports; ping every servo and board (a missing one is an error that
  names its ID, joint and the port); torque off; write the EEPROM settings (operating mode:
  yaw = velocity, pitch = position; Return Delay Time; velocity and position limits), then
  the gains and the pitch profile velocity (``pitch_speed``: the controller streams the lift
  along its path no faster, docs/body.md); open the laser (SCIP 2.0 handshake) and start its scan stream. Servos with
  firmware older than 45 know no FAST SYNC READ: their positions are then read by SYNC READ.
* ``activate``: yaw goal velocities 0, pitch goal = present position, then torque on.
* every tick: :meth:`write` sends one SYNC WRITE of the yaw goal velocities and one of the pitch
  goal positions; :meth:`read` does one FAST SYNC READ of every servo's present velocity and
  position (registers 128..135, one transaction), a
  SYNC READ of the sensor boards at the range sensors' rate, and takes the newest laser scan.
* ``stop``: yaw velocities 0, pitch goals = present positions (hold).
* ``deactivate``: yaw velocities 0, then torque off (each step tried even if one fails).
* :meth:`close`: deactivate if needed, stop the laser stream, close the ports.

Faults. A read that fails after the bus's bounded retries keeps the last good values,
reports the device in :attr:`Measurements.faults` and logs an event; after
``max_consecutive_failures`` failed reads in a row the backend raises :class:`BusFault`
(state ERROR: the loop stops the robot and shows why). A hardware-error alert (overload,
overheating, voltage: the servo has switched its torque off) is a fault at once. While the
laser is gone, :attr:`Measurements.laser_ok` is False (the loop pauses the SLAM and falls back
to the link sensors) and the driver reconnects by itself.
"""

from __future__ import annotations

import time
from types import SimpleNamespace

import numpy as np

from controller.laser_filter import filter_scan
from controller.robot import RobotParams
from controller.self_view import filter_readings, masked_note
from controller.sensors import sensor_mounting
from hardware.dynamixel import control_table as ct
from hardware.dynamixel.bus import DynamixelBus
from hardware.dynamixel.protocol import CommError, DynamixelError, HardwareAlert

from ..backend import Backend, BackendState, Clock, Health, Measurements, WallClock
from .config import HardwareConfig
from .units import JointMap, board_ranges

FAST_READ_FIRMWARE = 45
"""X-series firmware from which FAST SYNC READ exists (e-Manual §Fast Sync Read)."""

_R = SimpleNamespace(**ct.X_SERIES)
"""X-series registers by name (``_R.goal_velocity.address``)."""

POSITION_OFFSET = _R.present_position.address - _R.present_velocity.address
"""Byte offset of Present Position(132) in the joint read that starts at Present Velocity(128)."""
JOINT_READ_LENGTH = POSITION_OFFSET + _R.present_position.size
"""Bytes per servo of the joint read: Present Velocity and Present Position, 128..135."""


class BusFault(RuntimeError):
    """The bus cannot be trusted any more (a device stopped answering, a servo shut down)."""


class BusBackend(Backend):
    """The real robot (see the module docstring).

    Parameters
    ----------
    robot : geometry, limits and sensor layout
    hardware : the ``[hardware]`` table (:func:`hardware.bus.config.load_hardware`)
    bus_port : serial device of the servo bus (e.g. /dev/ttyUSB0)
    laser_port : serial device of the Hokuyo laser, or None for a robot without one
    clock : time base of the readings (default a :class:`WallClock`)
    """

    def __init__(self, robot: RobotParams, hardware: HardwareConfig, bus_port: str,
                 laser_port: str | None = None, clock: Clock | None = None):
        super().__init__()
        self.robot, self.hw = robot.validate(), hardware
        self.n = robot.n
        self.bus_port, self.laser_port = bus_port, laser_port
        self.clock = clock or WallClock()
        self.yaw, self.pitch = JointMap(hardware.yaw), JointMap(hardware.pitch)
        self.servo_ids = hardware.servo_ids
        self._joint_of = {i: f"yaw joint {k + 1}" for k, i in enumerate(hardware.yaw.ids)}
        self._joint_of |= {i: f"pitch joint {k + 1}" for k, i in enumerate(hardware.pitch.ids)}
        self._joint_of |= {b.id: f"sensor board {k + 1}" for k, b in enumerate(hardware.sensor_boards)}
        self.bus: DynamixelBus | None = None
        self.laser = None
        m = robot.n - 1
        self._phi, self._psi = np.zeros(m), np.zeros(m)
        self._phi_dot = np.full(m, np.nan)
        self._t = float("nan")
        self._ranges = np.full(len(sensor_mounting(robot)), np.nan)
        self._ranges_t = float("nan")
        self._self_masked = 0  # link-sensor readings the driver masked as the robot itself
        self._range_period = 1.0 / robot.range_sensor.rate
        self._next_range = -np.inf
        self._failures = 0
        self._devices: dict[str, str] = {}
        self._events: list[dict] = []
        self._torque = False
        self._fast_read = True

    # ---- lifecycle hooks ------------------------------------------------------------
    def _ping_until(self, i: int, deadline: float) -> int:
        """The firmware version of device ``i``, pinged (with the bus's retries) until it
        answers or until ``deadline`` (monotonic s; ``startup_wait`` for the whole bus):
        a servo still booting after power-on answers late, a missing one is a BusFault."""
        b = self.hw.bus
        while True:
            try:
                return self.bus.ping(i).firmware
            except DynamixelError as exc:
                if time.monotonic() >= deadline:
                    raise BusFault(
                        f"ID {i} ({self._joint_of[i]}) does not answer a ping on "
                        f"{self.bus_port} at {b.baud_rate} bit/s (asked for "
                        f"{b.startup_wait:g} s): check its ID, the baud rate and its power "
                        f"({exc})") from exc
            time.sleep(0.02)

    def _on_configure(self) -> None:
        self._close_ports()
        b = self.hw.bus
        self.bus = DynamixelBus(self.bus_port, baud=b.baud_rate, timeout=b.timeout,
                                retries=b.retries)
        self.bus.open()
        deadline = time.monotonic() + b.startup_wait
        firmware = {i: self._ping_until(i, deadline)
                    for i in (*self.servo_ids, *(bd.id for bd in self.hw.sensor_boards))}
        old = sorted(i for i in self.servo_ids if firmware[i] < FAST_READ_FIRMWARE)
        self._fast_read = not old
        if old:  # FAST SYNC READ came with firmware 45: read the joints with SYNC READ instead
            self._event("bus", "no_fast_read", f"servo ID {', '.join(map(str, old))} has firmware "
                        f"< {FAST_READ_FIRMWARE}: present positions by SYNC READ (slower)")
        self._sync(_R.torque_enable, [0] * len(self.servo_ids), self.servo_ids)
        self._torque = False
        delay = int(round(b.return_delay / 2e-6))
        for i in (*self.servo_ids, *(bd.id for bd in self.hw.sensor_boards)):
            self._write(i, _R.return_delay_time, delay)
        r = self.robot
        speed = int(np.ceil(r.yaw_speed_limit / ct.VELOCITY_UNIT))
        for i in self.yaw.ids:
            self._write(i, _R.operating_mode, ct.OperatingMode.VELOCITY)
            self._write(i, _R.velocity_limit, speed)
        lo, hi = self.pitch.ticks(np.full(self.n - 1, -self.hw.pitch.limit)), \
            self.pitch.ticks(np.full(self.n - 1, self.hw.pitch.limit))  # swapped where reversed
        lift_rate = int(np.ceil(r.pitch_speed / ct.VELOCITY_UNIT))
        for k, i in enumerate(self.pitch.ids):
            self._write(i, _R.operating_mode, ct.OperatingMode.POSITION)
            self._write(i, _R.min_position_limit, int(min(lo[k], hi[k])))
            self._write(i, _R.max_position_limit, int(max(lo[k], hi[k])))
            self._write(i, _R.profile_acceleration, 0)
            self._write(i, _R.profile_velocity, lift_rate)
        for servos, ids in ((self.hw.yaw, self.yaw.ids), (self.hw.pitch, self.pitch.ids)):
            for name, value in servos.gains.items():
                for i in ids:
                    self._write(i, ct.register(name), value)
        if self.laser_port is not None:
            from hardware.hokuyo.driver import HokuyoLaser
            la = self.hw.laser
            self.laser = HokuyoLaser(self.laser_port, baud=la.baud_rate, timeout=la.timeout,
                                     reconnect_interval=la.reconnect_interval, clock=self.clock.now)
            self.laser.open()
            self.laser.start()
        self._failures = 0
        self._read_joints()
        self._devices = {"servos": "ok, torque off", "range_sensors": "ok",
                         "laser": "ok" if self.laser else "none"}

    def _on_activate(self) -> None:
        self._read_joints()
        self._send(np.zeros(self.n - 1), self._psi)
        self._sync(_R.torque_enable, [1] * len(self.servo_ids), self.servo_ids)
        self._torque = True
        self._devices["servos"] = "ok, torque on"

    def _on_write(self, u: np.ndarray, psi_ref: np.ndarray) -> None:
        # Never drive a yaw joint further past its limit (servo-side safety; the joint law
        # already keeps inside it), never command a pitch beyond its configured range.
        lim = self.hw.yaw.limit
        u = np.where(((self._phi >= lim) & (u > 0)) | ((self._phi <= -lim) & (u < 0)), 0.0, u)
        u = np.clip(u, -self.robot.yaw_speed_limit, self.robot.yaw_speed_limit)
        self._send(u, np.clip(psi_ref, -self.hw.pitch.limit, self.hw.pitch.limit))

    def _on_stop(self) -> None:
        self._send(np.zeros(self.n - 1), self._psi)

    def _on_deactivate(self) -> None:
        errors = []
        for step in (lambda: self._send(np.zeros(self.n - 1), self._psi),
                     lambda: self._sync(_R.torque_enable, [0] * len(self.servo_ids), self.servo_ids)):
            try:
                step()
            except Exception as exc:  # torque off must still be tried
                errors.append(str(exc))
        self._torque = False
        self._devices["servos"] = "torque off"
        if errors:
            raise BusFault("deactivate: " + "; ".join(errors))

    def _on_read(self) -> Measurements:
        faults = []
        try:
            self._read_joints()
            self._failures = 0
            self._devices["servos"] = "ok, torque on" if self._torque else "ok, torque off"
        except HardwareAlert as exc:
            raise BusFault(self._alert_message(exc)) from exc
        except CommError as exc:
            self._failures += 1
            missing = getattr(exc, "ids", None) or ()
            who = ", ".join(f"ID {i} ({self._joint_of.get(i, '?')})" for i in missing) or "servos"
            msg = f"no valid answer from {who} ({self._failures}/{self.hw.bus.max_consecutive_failures})"
            self._devices["servos"] = msg
            self._event("bus", "read_failed", msg)
            if self._failures >= self.hw.bus.max_consecutive_failures:
                raise BusFault(f"{who}: {self._failures} reads in a row failed ({exc}): "
                               "stopped safely") from exc
            faults.append(msg)
        now = self.clock.now()
        if now >= self._next_range and self.hw.sensor_boards:
            self._next_range = max(self._next_range + self._range_period, now - self._range_period)
            fault = self._read_sensors(now)
            if fault:
                faults.append(fault)
        scan, laser_ok = None, True
        if self.laser is not None:
            # The driver filter (self-hits, floor) from the measured joint angles.
            scan = filter_scan(self.laser.latest(), self._phi, self._psi, self.robot)
            laser_ok = self.laser.connected
            self._devices["laser"] = self.laser.status
            for ev in self.laser.drain_events():
                self._events.append({**ev, "t": now})
            if not laser_ok:
                faults.append(f"laser: {self.laser.status}")
        return Measurements(t=self._t, phi=self._phi.copy(), psi=self._psi.copy(),
                            ranges=self._ranges.copy(), ranges_t=self._ranges_t, scan=scan,
                            truth=None, laser_ok=laser_ok, faults=tuple(faults),
                            phi_dot=self._phi_dot.copy())

    def health(self) -> Health:
        stats = dict(getattr(self.bus, "stats", {}) or {}) if self.bus is not None else {}
        ok = self.state is not BackendState.ERROR and self._failures == 0
        devices = dict(self._devices)
        if devices.get("range_sensors", "").startswith("ok"):
            devices["range_sensors"] = masked_note(devices["range_sensors"], self._self_masked)
        bad = [f"{k}: {v}" for k, v in devices.items() if not v.startswith(("ok", "none"))]
        msg = (f"Dynamixel bus {self.bus_port} at {self.hw.bus.baud_rate} bit/s, state "
               f"{self.state.value}") + (f"; {'; '.join(bad)}" if bad else "")
        metrics = {k: float(v) for k, v in stats.items() if isinstance(v, (int, float))}
        metrics["range_self_masked"] = float(self._self_masked)
        return Health(ok=ok, message=msg, devices=devices, metrics=metrics)

    def drain_events(self) -> list[dict]:
        events, self._events = self._events, []
        return events

    def close(self) -> None:
        """Torque off (if still on) and close the ports; safe to call in any state."""
        if self.state is BackendState.ACTIVE or self.state is BackendState.ERROR:
            try:
                self.deactivate()
            except Exception:
                pass
        self._close_ports()

    # ---- bus transactions --------------------------------------------------------------
    def _read_joints(self) -> None:
        """Present Velocity (128) and Present Position (132) of every servo in one read."""
        read = self.bus.fast_sync_read if self._fast_read else self.bus.sync_read
        data = read(_R.present_velocity.address, JOINT_READ_LENGTH, self.servo_ids)
        self._unpack_joints(data)

    def _unpack_joints(self, data: dict[int, bytes]) -> None:
        for jm, out in ((self.yaw, self._phi), (self.pitch, self._psi)):
            ticks = [ct.unpack_i32(data[i][POSITION_OFFSET:]) for i in jm.ids]
            out[:] = jm.angle(ticks)
        self._phi_dot[:] = self.yaw.velocity([ct.unpack_i32(data[i][:4]) for i in self.yaw.ids])
        self._t = self.clock.now()

    def _read_sensors(self, now: float) -> str | None:
        boards = self.hw.sensor_boards
        try:
            if len({(b.address, b.length) for b in boards}) == 1:
                data = self.bus.sync_read(boards[0].address, boards[0].length, [b.id for b in boards])
            else:
                data = self.bus.bulk_read([(b.id, b.address, b.length) for b in boards])
        except CommError as exc:
            missing = getattr(exc, "ids", None) or ()
            data = getattr(exc, "partial", None) or {}
            msg = f"range sensors: no answer from board ID {', '.join(map(str, missing)) or '?'}"
            self._devices["range_sensors"] = msg
            self._event("bus", "sensor_read_failed", msg)
            if not data:
                return msg
        else:
            msg = None
            self._devices["range_sensors"] = "ok"
        ranges = self._ranges.copy()
        for b in boards:
            if b.id in data:
                raw = np.frombuffer(data[b.id], dtype=f"<u{b.width}")
                ranges[list(b.sensors)] = board_ranges(b, raw)
            else:
                ranges[list(b.sensors)] = np.nan  # no reading: nothing seen, never stale points
        # The driver mask (the robot's own body in a cone) from the measured joint angles.
        self._ranges, masked = filter_readings(ranges, self._phi, self._psi, self.robot)
        self._self_masked += masked
        self._ranges_t = now
        return msg

    def _send(self, u: np.ndarray, psi_ref: np.ndarray) -> None:
        """One SYNC WRITE of the yaw goal velocities, one of the pitch goal positions."""
        vel, pos = self.yaw.velocity_raw(u), self.pitch.ticks(psi_ref)
        self.bus.sync_write(_R.goal_velocity.address, 4,
                            {i: ct.pack_i32(v) for i, v in zip(self.yaw.ids, vel, strict=True)})
        self.bus.sync_write(_R.goal_position.address, 4,
                            {i: ct.pack_i32(v) for i, v in zip(self.pitch.ids, pos, strict=True)})

    def _sync(self, reg: ct.Register, values, ids) -> None:
        self.bus.sync_write(reg.address, reg.size, {i: reg.to_bytes(v) for i, v in zip(ids, values, strict=True)})

    def _write(self, i: int, reg: ct.Register, value: int) -> None:
        try:
            self.bus.write(i, reg.address, reg.to_bytes(int(value)))
        except DynamixelError as exc:
            raise BusFault(f"ID {i} ({self._joint_of[i]}): writing {reg.name}({reg.address}) = "
                           f"{value} failed: {exc}") from exc

    def _alert_message(self, exc: HardwareAlert) -> str:
        parts = []
        for i in sorted(exc.ids):
            try:
                try:
                    bits = self.bus.read(i, _R.hardware_error_status.address, 1)[0]
                except HardwareAlert as again:  # its answer carries the alert bit too
                    bits = again.data[i][0]
                what = ", ".join(b.name.lower().replace("_", " ") for b in ct.HardwareErrorBit
                                 if bits & b) or f"0x{bits:02x}"
            except DynamixelError:
                what = "status unreadable"
            parts.append(f"ID {i} ({self._joint_of.get(i, '?')}): hardware error: {what}")
        msg = "; ".join(parts) + ": the servo switched its torque off; stopped safely (reboot it)"
        self._event("bus", "hardware_error", msg)
        return msg

    def _event(self, kind: str, what: str, detail: str) -> None:
        self._events.append({"type": kind, "what": what, "detail": detail, "t": self.clock.now()})
        del self._events[:-100]

    def _close_ports(self) -> None:
        if self.laser is not None:
            try:
                self.laser.close()
            finally:
                self.laser = None
        if self.bus is not None:
            try:
                self.bus.close()
            finally:
                self.bus = None

