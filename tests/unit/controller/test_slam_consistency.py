"""The window test of the scans against the motion prior (controller/slam/consistency.py)."""

from __future__ import annotations

import numpy as np
import pytest
from test_slam_unit import room_scan

from controller.slam import SlamConfig, SlamProcessor, compose
from controller.slam.consistency import OdometryWindow

RATE, SIGMA = 40.0, 6.3e-4  # scans per s; the prior's σ per scan (m, rad), as in the loop
STEP = np.array([0.05 / RATE, 0.0, 0.0])  # 0.05 m/s straight on
COV = np.eye(3) * SIGMA ** 2


def _drive(window: OdometryWindow, bias: float, seconds: float, seed: int = 0):
    """Scans whose matched poses follow the prior's increments with the prior's own noise,
    turned by ``bias`` rad/s more; returns each scan's (committed pose, test result, d²)."""
    rng = np.random.default_rng(seed)
    pose = np.zeros(3)
    out = []
    for k in range(int(seconds * RATE)):
        t = k / RATE
        true_step = STEP + rng.normal(0.0, SIGMA, 3)
        pose = compose(pose, true_step + np.array([0.0, 0.0, bias / RATE]))
        got = window.test(t, pose, STEP, COV)
        if got is not None:
            pose = got
        out.append((pose.copy(), got, window.last_d2))
    return out


def test_scans_that_agree_with_the_prior_pass_the_window():
    """A χ² test at 0.999: over 1 200 scans of the prior's own noise (five seeds), at most a
    few false alarms, and d² is χ²₃-like (median near its 2.37)."""
    for seed in range(5):
        window = OdometryWindow(4.0)
        d2 = [d for _, _, d in _drive(window, 0.0, 30.0, seed) if d is not None]
        assert window.n_failed <= 0.005 * 30.0 * RATE
        assert 1.0 < np.median(d2) < 4.0


def test_scans_turning_away_from_the_prior_fail_it_and_take_the_priors_pose():
    """0.01 rad/s more than the prior (moving-102's drift): under 0.0003 rad a scan, inside
    the prior's noise at every scan, many σ over 4 s."""
    window = OdometryWindow(4.0)
    run = _drive(window, 0.01, 30.0)
    assert window.n_failed > 0
    heading = np.array([p[2] for p, _, _ in run])
    # held near the prior's straight line: without the test the heading is 0.30 rad off
    assert abs(heading[-1]) < 0.1
    free = OdometryWindow(4.0, chi2=np.inf)
    assert _drive(free, 0.01, 30.0)[-1][0][2] == pytest.approx(0.30, abs=0.05)
    first_fail = next(i for i, (_, got, _) in enumerate(run) if got is not None)
    assert first_fail >= 0.9 * 4.0 * RATE  # not before the window is full


def test_a_scan_without_a_prior_empties_the_window():
    window = OdometryWindow(1.0)
    _drive(window, 0.0, 2.0)
    assert window.test(2.0, np.zeros(3), None, None) is None
    assert window.test(2.025, np.zeros(3), STEP, COV) is None and window.last_d2 is None


def test_in_the_processor_a_failing_window_takes_the_priors_pose_and_keeps_the_scan_out_of_the_map():
    """A robot standing in a room whose prior claims it turns 0.05 rad/s: the scans, which
    see it stand, match against the prior's increments, and after the window (1 s) the test
    fails: the pose is the prior's and the scan does not enter the map."""
    cfg = SlamConfig(resolution=0.05, size=256, update_distance=0.0, update_angle=0.0,
                     consistency_window=1.0)
    start = np.array([-1.0, -0.5, 0.1])
    proc = SlamProcessor(cfg, initial_pose_world=tuple(start))
    turn = np.array([0.0, 0.0, 0.05 / RATE])
    results = []
    for k in range(80):
        scan = room_scan(start)
        scan = type(scan)(scan.ranges, scan.angles, scan.range_max, k / RATE)
        results.append(proc.update(scan, delta_base=turn, delta_cov=COV))
    bad = [r for r in results if r.inconsistent]
    assert bad and proc.window.n_failed == len(bad)
    assert all(not r.map_updated for r in bad)
    assert proc.n_map_updates <= len(results) - len(bad)
    assert not any(r.inconsistent for r in results[: int(0.9 * RATE)])  # the window fills first
    off = SlamProcessor(SlamConfig(resolution=0.05, size=256), initial_pose_world=tuple(start))
    assert off.window is None


def test_a_non_finite_prior_empties_the_window_and_does_not_poison_it():
    window = OdometryWindow(1.0)
    _drive(window, 0.0, 2.0)
    assert window.test(2.0, np.zeros(3), np.array([np.nan, 0.0, 0.0]), COV) is None
    assert len(window._scans) == 0
    _drive(window, 0.0, 2.0, seed=1)
    assert window.last_d2 is not None and np.isfinite(window.last_d2)
