"""The link sensors' view of the robot itself (controller/self_view.py): what a ranger whose
cone takes in another link reads, in the simulator, and the driver mask that removes it."""

import math
from dataclasses import replace

import numpy as np
import pytest

from controller.kinematics import link_angles, link_centers
from controller.robot import RobotParams
from controller.self_view import filter_readings, mask_self_readings, self_ranges
from controller.sensors import sensor_mounting
from controller.world import geometry as geo
from controller.world.field import field_from_dict
from hardware.sim.sensors import LinkRangeSim
from hardware.sim.simulator import SimBackend

ROBOT = RobotParams()
N = ROBOT.n
STRAIGHT = np.r_[0.0, 0.0, math.pi, np.zeros(N - 1)]
# Joints 1-4 at 45°: a U, link 5 running back beside link 1, directly across from it.
HOOK = np.r_[0.0, 0.0, math.pi, [math.pi / 4] * 4, np.zeros(N - 5)]
EMPTY = geo.World([]).at(0)


def _facing(q):
    """The side sensors of link 1, and the gap (m) from its side to the wheel of link 5 across
    the U (the wheels stand out of the body's sides by half their width; link 1 has none)."""
    m = sensor_mounting(ROBOT)
    p = link_centers(q, ROBOT.l, link_angles(q))
    gap = (np.linalg.norm(p[4] - p[0]) - ROBOT.body_width / 2 - ROBOT.b
           - ROBOT.wheel_width / 2)
    sides = np.flatnonzero((m.link == 1) & (np.abs(m.yaw) == math.pi / 2))
    return sides, gap


def test_a_straight_body_sees_nothing_of_itself():
    assert np.all(np.isinf(self_ranges(STRAIGHT, None, ROBOT)))


def test_a_curled_body_sees_its_own_link_across_the_gap():
    sides, gap = _facing(HOOK)
    r = self_ranges(HOOK, None, ROBOT)
    # One side of link 1 faces link 5 (parallel: the axis ray is the nearest return); the
    # other faces open floor. Its own link (the sensor sits on it) is never read.
    near = sides[np.argmin(r[sides])]
    assert r[near] == pytest.approx(gap, abs=1e-9)
    assert np.isinf(r[sides[sides != near]]).all()
    assert 0.1 < gap < 0.2


def test_the_simulated_ranger_returns_the_robot_and_the_ideal_one_does_not():
    sides, gap = _facing(HOOK)
    sim = LinkRangeSim(ROBOT, np.random.default_rng(0), noise=False)
    r = sim.measure(HOOK, EMPTY)
    assert np.nanmin(r[sides]) == pytest.approx(gap, abs=1e-9)
    blind = replace(ROBOT, range_sensor=replace(ROBOT.range_sensor, self_hits=False))
    assert np.isnan(LinkRangeSim(blind, np.random.default_rng(0), noise=False)
                    .measure(HOOK, EMPTY)).all()


def test_the_driver_masks_readings_of_the_robot_and_keeps_nearer_obstacles():
    body = self_ranges(HOOK, None, ROBOT)
    seen = np.isfinite(body)
    assert seen.sum() >= 2
    # Readings of the body itself (noise within the margin) are masked ...
    out, masked = mask_self_readings(np.where(seen, body + 0.01, np.nan), HOOK, None, ROBOT)
    assert np.array_equal(masked, seen) and np.isnan(out).all()
    # ... and so would be what a sensor that cannot see the body reads beyond it; an obstacle
    # nearer than the body by more than the margin is kept, and so is every reading of a
    # sensor whose cone misses the body.
    near = np.where(seen, body - 0.05, 0.3)
    out, masked = mask_self_readings(near, HOOK, None, ROBOT)
    assert not masked.any()
    np.testing.assert_array_equal(out, near)


def test_the_mask_is_off_with_the_filter_off():
    body = self_ranges(HOOK, None, ROBOT)
    off = replace(ROBOT, range_sensor=replace(ROBOT.range_sensor, filter=False))
    out, count = filter_readings(body, HOOK[3:], None, off)
    assert count == 0 and out is body
    out, count = filter_readings(body, HOOK[3:], None, ROBOT)
    assert count == int(np.isfinite(body).sum()) and not np.isfinite(out).any()


def test_the_simulator_backend_masks_its_own_body_in_what_it_reads():
    raw = {"name": "hook", "bounds": [-1.0, -1.0, 1.0, 1.0],
           "robot": {"head": [0.0, 0.0, math.pi], "phi": list(HOOK[3:])}, "obstacles": [],
           "goal": {"center": [0.5, 0.5], "radius": 0.1}, "path": [[0.0, 0.0], [0.5, 0.5]]}
    counts = {}
    for filters in (True, False):
        sim = SimBackend(field_from_dict(raw), noise=False, driver_filters=filters)
        sim.configure()
        sim.advance(0.2)
        m = sim.read()
        h = sim.health()
        counts[filters] = (int(np.isfinite(m.ranges).sum()), h.metrics["range_self_masked"],
                           h.devices["range_sensors"])
    # Raw (what the emulated sensor boards stream): the robot's own body is read; filtered
    # (what the controller gets, as from the bus backend): none of it, and counted.
    assert counts[False][0] >= 2 and counts[False][1] == 0
    assert counts[True][0] == 0 and counts[True][1] >= 2
    # In the device status (health.devices, as /api/state serves it and the page's devices
    # row shows it: tests/browser/test_web_browser.py).
    assert counts[False][2] == "ok"
    assert counts[True][2] == f"ok; {int(counts[True][1])} readings of the robot itself masked"
