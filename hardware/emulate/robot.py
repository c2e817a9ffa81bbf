"""EmulatedRobot: the simulated snake presented as its real devices on pseudo-terminals.

The simulator (:class:`~hardware.sim.simulator.SimBackend`, real time) is the physics; in
front of it sit the devices the robot config describes: a Dynamixel X servo per yaw and
pitch joint and a sensor board per entry of ``[hardware.sensor_boards]`` on one emulated
Protocol 2.0 bus, and a Hokuyo SCIP 2.0 laser. The host (``snake-console serve``, the tests)
opens ``<dir>/bus`` and ``<dir>/laser`` exactly like USB serial adapters.

The bus devices run in a process of their own (:mod:`.bus_devices`, so that they answer on
time whatever the simulator is doing) and meet the simulator through shared memory. Every
``step`` s the stepping thread here:

* applies the servos' goals if a write came: each yaw servo with torque on in velocity mode
  turns at its goal velocity, each pitch servo with torque on in position mode goes to its
  goal position (at the simulator's lift rate); a servo with torque off is limp (yaw 0 rad/s,
  pitch back to the floor);
* brings the simulator to now and publishes its state: present positions from its encoders
  and present velocities from its rate readings through the same
  :class:`~hardware.bus.units.JointMap` the host uses, the sensor boards' registers from its
  link range sensors, and each new laser scan to the laser emulator.

Ground truth (collisions, clearance, the head path) is kept here, as motion capture would
be, for :meth:`summary`; the host never sees it.
"""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np

from controller.robot import RobotParams
from hardware.backend import BackendState, Command, WallClock
from hardware.bus.config import HardwareConfig
from hardware.bus.units import JointMap, board_raw
from hardware.dynamixel import control_table as ct
from hardware.sim.simulator import SimBackend
from hardware.sim.truth import TruthMonitor

from .bus_devices import GOAL_FIELDS, BusDevices
from .hokuyo import LaserEmulator
from .pty import PtyEndpoint

FACTORY_RETURN_DELAY = 250
"""Return Delay Time register of a new X servo (500 µs): the host's configure lowers it."""


class EmulatedRobot:
    """The emulated robot (see the module docstring).

    Parameters
    ----------
    robot, hardware : the robot config (geometry and ``[hardware]``), as the host uses it
    directory : where the stable device links ``bus`` and ``laser`` are made
    field, seed : the simulated field and noise seed
    laser : emulate the head laser (False: a robot without one)
    timing : model the baud rate and return delays on the bus (False: answer at once)
    step : period (s) of the physics thread: goals take effect and encoders refresh at it
    scip1_at_boot : the laser starts in SCIP 1.1 and must be switched (old URG firmware)
    firmware : the servos' Firmware Version(6); below 45 they know no FAST SYNC READ
    """

    def __init__(self, robot: RobotParams, hardware: HardwareConfig, directory: str | Path,
                 field="A", seed: int = 0, laser: bool = True, timing: bool = True,
                 step: float = 0.002, scip1_at_boot: bool = False, firmware: int = 45):
        self.robot, self.hw, self.step = robot, hardware, float(step)
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        # Raw scans, as a Hokuyo sends them: the bus backend runs the driver filter.
        self.sim = SimBackend(field, robot, seed=seed, clock=WallClock(), driver_filters=False)
        self.sim.configure()
        self.yaw, self.pitch = JointMap(hardware.yaw), JointMap(hardware.pitch)
        self._lock = threading.RLock()
        self.bus = BusDevices(hardware, self.directory / "bus", timing=timing,
                              return_delay_time=FACTORY_RETURN_DELAY, firmware=firmware)
        self.link = self.bus.link
        self._goal_seq = -1
        m = len(hardware.yaw.ids)
        self._yaw_rows = np.arange(m)  # servo order: the yaw IDs, then the pitch IDs
        self._pitch_rows = np.arange(m, 2 * m)
        self.laser_port = self.laser = None
        if laser:
            from hardware.hokuyo.scip import SensorParams
            self.laser_port = PtyEndpoint(self.directory / "laser")
            self.laser = LaserEmulator(self.laser_port, SensorParams.for_laser(robot.laser),
                                       scip1_at_boot=scip1_at_boot)
        self._ranges_t = -np.inf
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.truth: list[tuple[float, float, float, float]] = []
        """Head path (t, x, y, θ), true, at the simulator's truth rate."""
        self._truth_t = -np.inf
        fld = self.sim.field
        self.monitor = TruthMonitor(fld.goal_center, fld.goal_radius)
        """Collisions, clearance and the goal, from the ground truth (time from ``t0``)."""
        self.t0 = self.sim.clock.now()
        self._refresh()

    # ---- running ------------------------------------------------------------------------
    @property
    def paths(self) -> dict[str, str]:
        """The device paths the host opens."""
        out = {"bus": self.bus.path}
        if self.laser_port is not None:
            out["laser"] = self.laser_port.path
        return out

    def start(self) -> EmulatedRobot:
        if self.laser is not None:
            self.laser.start()
        self._thread = threading.Thread(target=self._run, name="emulated-robot", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self.bus.stop()
        if self.laser is not None:
            self.laser.stop()
            self.laser_port.close()

    def _run(self) -> None:
        while not self._stop.wait(self.step):
            self._apply()
            self._refresh()

    # ---- one physics step ------------------------------------------------------------
    def _refresh(self) -> None:
        with self._lock:
            meas = self.sim.read()
            ticks = np.concatenate([self.yaw.ticks(meas.phi), self.pitch.ticks(meas.psi)])
            # Present Velocity: the yaw rates the simulator read; the pitch servos report 0
            # (position mode, at rest between lifts; nothing on the host reads their rate)
            vel = np.concatenate([self.yaw.velocity_raw(meas.phi_dot),
                                  np.zeros(len(self.pitch.ids), dtype=np.int64)])
            raw = None
            if meas.ranges_t > self._ranges_t:
                self._ranges_t = meas.ranges_t
                raw = [v for b in self.hw.sensor_boards
                       for v in board_raw(b, meas.ranges[list(b.sensors)]).tolist()]
            with self.link.lock:
                self.link.present[:] = ticks.tolist()
                self.link.velocity[:] = vel.tolist()
                if raw:
                    self.link.raw[:len(raw)] = raw
            if meas.scan is not None and self.laser is not None:
                self.laser.publish(meas.scan.ranges)
            truth = meas.truth
            if truth is not None and truth.clearance_t > self._truth_t:
                self._truth_t = truth.clearance_t
                self.truth.append((meas.t - self.t0, *map(float, truth.q_true[:3])))
                self.monitor.add(meas.t - self.t0, truth)

    def _apply(self) -> None:
        with self.link.lock:
            seq = self.link.goal_seq.value
            if seq == self._goal_seq:
                return
            goal = np.array(self.link.goal[:], dtype=float).reshape(-1, len(GOAL_FIELDS))
        self._goal_seq = seq
        vel, pos, torque, mode = goal.T
        yaw_on = (torque[self._yaw_rows] == 1) & (mode[self._yaw_rows] == ct.OperatingMode.VELOCITY)
        pitch_on = (torque[self._pitch_rows] == 1) & (mode[self._pitch_rows] == ct.OperatingMode.POSITION)
        # torque off: a limp yaw joint does not turn, a limp pitch joint falls back flat
        u = np.where(yaw_on, self.yaw.velocity(vel[self._yaw_rows]), 0.0)
        psi_ref = np.where(pitch_on, self.pitch.angle(pos[self._pitch_rows]), 0.0)
        with self._lock:
            any_torque = bool(yaw_on.any() or pitch_on.any())
            if any_torque and self.sim.state is BackendState.INACTIVE:
                self.sim.activate()
            elif not any_torque and self.sim.state is BackendState.ACTIVE:
                self.sim.deactivate()
            if self.sim.state is BackendState.ACTIVE:
                self.sim.write(Command(u=u, psi_ref=np.clip(psi_ref, -0.49, 0.49)))

    # ---- faults and results ------------------------------------------------------------
    def inject(self, fault: str, **kw):
        """Inject a fault by name: the bus emulator's ``corrupt_crc``, ``tear``, ``garbage``,
        ``silence``, ``hardware_error``; ``laser_unplug``, ``laser_replug``,
        ``laser_corrupt_checksum``, ``laser_silence``."""
        if fault.startswith("laser_"):
            if self.laser is None:
                raise ValueError("this emulated robot has no laser")
            return getattr(self.laser, fault.removeprefix("laser_"))(**kw)
        if fault not in ("corrupt_crc", "tear", "garbage", "silence", "hardware_error"):
            raise ValueError(f"unknown fault '{fault}'")
        return self.bus.fault(fault, **kw)

    def pose(self) -> dict:
        """The true head pose now (what an operator watching the robot sees), the goal, the
        collisions so far, the links actually off the floor and how many servos have torque on."""
        with self._lock:
            with self.link.lock:
                torque = list(self.link.goal[GOAL_FIELDS.index("torque_enable")::len(GOAL_FIELDS)])
            return {"head": self.sim.q_true[:3].tolist(), "goal_reached": self.monitor.goal_reached,
                    "collisions": len(self.monitor.collisions), "lifted": sorted(self.sim.lifted),
                    "torque_on": int(sum(torque))}

    def summary(self) -> dict:
        """Ground truth so far: head path, collisions, clearance and goal (if monitored)."""
        with self._lock:
            out = {"t": self.sim.clock.now() - self.t0, "head": [list(p) for p in self.truth],
                   "bus": self.bus.stats()}
            out["collision_list"] = list(self.monitor.collisions)
            return out | self.monitor.summary()
