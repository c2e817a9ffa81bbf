"""The serial backend against the emulated robot, through pseudo-terminals (real pyserial I/O).

The emulator runs in its own process (``EmulatorProcess``) with the baud-rate timing on, so
the host sees the same bus a robot would present; faults are injected in the emulator.
"""

import json
import math
import threading
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from console.record.recording import read_messages
from console.session import build_bus_session
from controller.body import contact
from controller.robot import RobotParams
from controller.self_view import self_ranges
from controller.status import Status
from hardware.backend import BackendState, Command
from hardware.bus.backend import BusBackend, BusFault
from hardware.bus.config import default_hardware, hardware_from_dict
from hardware.emulate.process import EmulatorProcess


@pytest.fixture(scope="module")
def emulator():
    with EmulatorProcess(field="A", seed=0) as emu:
        yield emu


def _backend(emulator, laser=True, **hw) -> BusBackend:
    robot = RobotParams()
    return BusBackend(robot, hardware_from_dict(hw, robot) if hw else default_hardware(robot),
                      emulator.paths["bus"], emulator.paths["laser"] if laser else None)


# What a test that is not about the bus's timing waits for an answer (s): the emulator's
# process can be off its core for more than the default 5 ms × 3 tries on a loaded machine
# (test_lifecycle failed 2 of 5 times so at load 8 on main, no answer from one ID mid-configure).
PATIENT = {"timeout": 0.05}


def test_lifecycle_torque_and_motion_over_the_bus(emulator):
    b = _backend(emulator, laser=False, bus=PATIENT)
    try:
        b.configure()
        assert b.bus.read(1, 64, 1) == b"\x00"  # torque off after configure
        assert b.bus.read(2, 11, 1) == b"\x03" and b.bus.read(1, 11, 1) == b"\x01"  # pitch pos, yaw vel
        assert b.bus.read(1, 9, 1) == b"\x00"  # return delay lowered from the factory 500 µs
        m0 = b.read()
        b.activate()
        assert b.bus.read(15, 64, 1) == b"\x01"
        u = np.zeros(8)
        u[0] = 0.5  # joint 1 only: the others hold
        psi_ref = np.zeros(8)
        psi_ref[3] = 0.1  # pitch joint 4 lifts
        # Drive for 0.6 s, and on until joint 1 has turned 0.25 rad: on a loaded machine the
        # emulator's physics thread can run far behind the wall clock (it once showed 0.009 rad
        # after 0.6 s), and what is judged is the motion, not the emulator's pace.
        t0 = time.monotonic()
        while True:
            b.write(Command(u=u, psi_ref=psi_ref))
            m = b.read()
            time.sleep(0.01)
            elapsed = time.monotonic() - t0
            if elapsed > 10.0 or (elapsed >= 0.6 and m.phi[0] - m0.phi[0] > 0.25):
                break
        lifted = emulator.pose()["lifted"]
        b.stop()
        dphi = m.phi - m0.phi
        # the goal, rounded to whole ticks, really lifts the links the body model says it
        # lifts (pitch joint 4 at link 5's axle raises the rear behind it)
        expected = [i + 2 for i, down in enumerate(contact(psi_ref, RobotParams())) if not down]
        assert expected and lifted == expected, (lifted, expected)
        assert 0.25 < dphi[0] <= 0.5 * elapsed + 0.02  # at 0.5 rad/s, never faster
        assert np.all(np.abs(dphi[1:]) < 0.01)
        # Present Velocity, read with the positions (128..135): the rate of joint 1 to within
        # the noise and one 0.229 rpm step, the others still
        assert m.phi_dot[0] == pytest.approx(0.5, abs=0.05)
        assert np.all(np.abs(m.phi_dot[1:]) < 0.05)
        assert np.all(np.isnan(m0.phi_dot)) or np.allclose(m0.phi_dot, 0.0, atol=0.05)
        assert m.psi[3] == pytest.approx(0.1, abs=0.005) and np.all(np.abs(np.delete(m.psi, 3)) < 0.005)
        # Stop holds still. The emulator's physics thread publishes present positions every
        # 2 ms; on a loaded machine it can run late by tens of ms, so the first read after the
        # stop may still be older than the stop: let it catch up before judging.
        time.sleep(0.1)
        held = b.read().phi
        time.sleep(0.2)
        assert np.allclose(b.read().phi, held, atol=0.005)
        b.deactivate()
        assert b.bus.read(1, 64, 1) == b"\x00"
    finally:
        b.close()
    assert b.bus is None


def test_missing_servo_names_its_id_joint_and_port(emulator):
    b = _backend(emulator, laser=False, yaw={"ids": [1, 3, 5, 40, 9, 11, 13, 15]})
    with pytest.raises(BusFault, match=r"ID 40 \(yaw joint 4\) does not answer a ping on .*bus"):
        b.configure()
    assert b.state is BackendState.ERROR
    b.close()


def test_a_servo_that_answers_late_at_power_on_is_waited_for(emulator):
    """configure keeps pinging a silent device for ``startup_wait`` (a servo still booting):
    one that starts answering within it is configured; the missing one above is reported
    only once the wait is over."""
    b = _backend(emulator, laser=False, bus={"startup_wait": 5.0})
    emulator.inject("silence", id=5, on=True)
    threading.Timer(0.5, lambda: emulator.inject("silence", id=5, on=False)).start()
    try:
        t0 = time.monotonic()
        b.configure()
        assert time.monotonic() - t0 >= 0.4  # it did wait for ID 5
        assert b.state is BackendState.INACTIVE and b.bus.ping(5).firmware > 0
    finally:
        emulator.inject("silence", id=5, on=False)
        b.close()
    b = _backend(emulator, laser=False, bus={"startup_wait": 0.3},
                 yaw={"ids": [1, 3, 5, 40, 9, 11, 13, 15]})
    t0 = time.monotonic()
    with pytest.raises(BusFault, match=r"ID 40 \(yaw joint 4\) .*\(asked for 0.3 s\)"):
        b.configure()
    assert time.monotonic() - t0 >= 0.3
    b.close()


def _drive(loop, seconds, every=None):
    end = time.monotonic() + seconds
    recs = []
    while time.monotonic() < end:
        if every is not None:
            every(loop)
        recs.append(loop.tick())
        time.sleep(0.01)
    return recs


def _session(emulator, tmp_path, case=3, config=None):
    cmd = lambda now: (0.03, 0.0, Status.OK)  # noqa: E731 - a steady joystick push
    s = build_bus_session(emulator.paths["bus"], emulator.paths["laser"], config=config, case=case,
                          pose="slam", field="A", command_source=cmd, recordings_dir=tmp_path)
    s.loop.start()
    return s


def test_crc_torn_and_garbage_answers_are_retried_and_the_robot_keeps_driving(emulator, tmp_path):
    s = _session(emulator, tmp_path)
    try:
        _drive(s.loop, 0.3)
        before = dict(vars(s.backend.bus.stats))
        for fault in ("corrupt_crc", "tear", "garbage"):
            emulator.inject(fault, n=2)
            recs = _drive(s.loop, 0.3)
            assert all(r.status is not Status.BACKEND_FAULT for r in recs), fault
        stats = vars(s.backend.bus.stats)
        assert stats["retries"] >= before["retries"] + 4
        assert stats["crc_errors"] > before["crc_errors"]
        assert s.loop.last.status in (Status.OK, Status.DEGRADED)
        assert s.backend.state is BackendState.ACTIVE
    finally:
        s.loop.shutdown()


def test_silent_servo_degrades_then_stops_safely_and_the_recording_keeps_everything(emulator, tmp_path):
    cfg = tmp_path / "robot.toml"
    # PATIENT's timeout: a servo that is silent is silent at any timeout; one that answers
    # late at setup on a loaded machine (ID 6 once, in a full-suite run) is not this test's.
    cfg.write_text(f"[hardware.bus]\nmax_consecutive_failures = 3\ntimeout = {PATIENT['timeout']}\n")
    s = _session(emulator, tmp_path, case=1, config=cfg)
    path = s.loop.start_recording(tmp_path / "fault.mcap")
    try:
        _drive(s.loop, 0.5)
        assert s.loop.last.status is Status.OK
        emulator.inject("silence", id=5, on=True)
        recs = _drive(s.loop, 1.0)
        statuses = [r.status for r in recs]
        assert Status.DEGRADED in statuses
        degraded = next(r for r in recs if r.status is Status.DEGRADED)
        assert "ID 5 (yaw joint 3)" in degraded.message
        k = statuses.index(Status.BACKEND_FAULT)  # at the 3rd failed read in a row
        assert statuses[k - 2:k] == [Status.DEGRADED] * 2
        assert all(st is Status.BACKEND_FAULT for st in statuses[k:])
        assert "ID 5" in recs[k].message and "stopped safely" in recs[k].message
        assert np.all(recs[-1].u == 0)
        ticks = s.loop.tick_count
    finally:
        emulator.inject("silence", id=5, on=False)
        s.loop.shutdown()
    msgs = list(read_messages(path))
    states = [m for topic, m in msgs if topic == "/snake/state"]
    assert len(states) >= ticks - 2  # every tick, including the faulted ones, is on disk
    events = [m for topic, m in msgs if topic == "/snake/events"]
    assert any(e["type"] == "device" and e.get("what") == "read_failed" for e in events)
    assert any(e["type"] == "fault" and "ID 5" in e["message"] for e in events)


def test_hardware_error_alert_stops_at_once_and_names_the_error(tmp_path):
    with EmulatorProcess(field="A", laser=False) as emu:
        cmd = lambda now: (0.03, 0.0, Status.OK)  # noqa: E731
        s = build_bus_session(emu.paths["bus"], None, case=1, pose="odometry", field="A",
                              command_source=cmd, recordings_dir=tmp_path)
        s.loop.start()
        try:
            _drive(s.loop, 0.3)
            emu.inject("hardware_error", id=7, bits=0x20)
            recs = _drive(s.loop, 0.3)
            fault = next(r for r in recs if r.status is Status.BACKEND_FAULT)
            assert "ID 7 (yaw joint 4)" in fault.message and "overload" in fault.message
            assert s.backend.state is BackendState.ERROR
        finally:
            s.loop.shutdown()


def test_laser_unplugged_falls_back_to_link_sensors_and_recovers(emulator, tmp_path):
    s = _session(emulator, tmp_path, case=3)
    try:
        _drive(s.loop, 1.0)
        assert s.loop.last.status is Status.OK and s.backend.laser.connected
        emulator.inject("laser_unplug")
        recs = _drive(s.loop, 1.5)
        lost = [r for r in recs if r.status is Status.DEGRADED]
        assert lost, "the operator must see the laser is gone"
        assert "laser" in lost[-1].message and "case 3 -> 1" in lost[-1].message
        assert "SLAM paused" in lost[-1].pose_status
        assert not s.backend.laser.connected
        emulator.inject("laser_replug")
        recs = _drive(s.loop, 3.0)
        assert s.backend.laser.connected and recs[-1].status is Status.OK
        assert any(r.meas.scan is not None for r in recs[-50:])  # scans flow again
        events = [e for e in s.loop.events if e["type"] == "device"]
        whats = [e.get("what") for e in events]
        assert "unplugged" in whats and "reconnected" in whats
    finally:
        s.loop.shutdown()


def test_silent_sensor_board_blinds_its_link_but_the_robot_drives_on(emulator, tmp_path):
    s = _session(emulator, tmp_path, case=1)
    try:
        _drive(s.loop, 0.3)
        emulator.inject("silence", id=103, on=True)  # link 3's board: sensors 4 and 5
        recs = _drive(s.loop, 0.6)
        degraded = [r for r in recs if r.status is Status.DEGRADED]
        assert degraded and "board ID 103" in degraded[-1].message
        assert all(r.status is not Status.BACKEND_FAULT for r in recs)
        assert np.all(np.isnan(recs[-1].meas.ranges[[4, 5]]))  # nothing seen, never stale points
        assert np.isfinite(recs[-1].meas.ranges).sum() > 0
    finally:
        emulator.inject("silence", id=103, on=False)
        s.loop.shutdown()


def test_servos_without_fast_sync_read_are_read_with_sync_read(tmp_path):
    with EmulatorProcess(field="A", laser=False, firmware=44) as emu:  # FAST reads came with 45
        b = _backend(emu, laser=False)
        try:
            b.configure()
            b.activate()
            u = np.zeros(8)
            u[7] = -0.5
            m0 = b.read()
            for _ in range(30):
                b.write(Command(u=u, psi_ref=np.zeros(8)))
                m = b.read()
                time.sleep(0.01)
            assert m.phi[7] - m0.phi[7] < -0.1 and not m.faults
            assert any(e["what"] == "no_fast_read" for e in b.drain_events())
            assert emu.summary()["bus"]["unsupported"] == 0  # it was never asked
        finally:
            b.close()


def test_the_bus_driver_masks_what_the_link_sensors_read_of_the_robot_itself(tmp_path):
    # A U-shaped body (joints 1-4 at 45°): link 1's and link 5's sensors look at each other
    # across the U. The emulated boards stream what a ranger reads, the robot included; the
    # bus backend masks it from the joint angles it has read (controller/self_view.py).
    robot = RobotParams()
    phi = [math.pi / 4] * 4 + [0.0] * (robot.n - 5)
    path = tmp_path / "u.json"
    path.write_text(json.dumps({
        "name": "u", "bounds": [-1.0, -1.0, 1.0, 1.0], "obstacles": [],
        "robot": {"head": [0.0, 0.0, math.pi], "phi": phi},
        "goal": {"center": [0.5, 0.5], "radius": 0.1}, "path": [[0.0, 0.0], [0.5, 0.5]]}))
    q = np.r_[0.0, 0.0, math.pi, phi]
    seen = self_ranges(q, None, robot)
    body = np.isfinite(seen) & (seen > robot.range_sensor.min_range)
    assert body.sum() >= 2
    m, masked = _sensor_reading(robot, path)
    assert np.all(np.isnan(m.ranges[body])), m.ranges[body]
    assert masked >= body.sum()
    # With the mask off the same readings reach the controller (what the boards send).
    m, masked = _sensor_reading(replace(robot, range_sensor=replace(robot.range_sensor,
                                                                    filter=False)), path)
    assert np.isfinite(m.ranges[body]).all() and masked == 0, m.ranges[body]


def _sensor_reading(robot: RobotParams, field: Path):
    """The first whole link-sensor reading over the bus on ``field``, and the backend's count
    of masked readings."""
    with EmulatorProcess(field=str(field), seed=0, laser=False) as emu:
        b = BusBackend(robot, hardware_from_dict({"bus": PATIENT}, robot), emu.paths["bus"], None)
        try:
            b.configure()
            deadline = time.monotonic() + 5.0
            while not np.isfinite(b.read().ranges_t) and time.monotonic() < deadline:
                time.sleep(0.05)
            time.sleep(0.1)
            return b.read(), b.health().metrics["range_self_masked"]
        finally:
            b.close()
