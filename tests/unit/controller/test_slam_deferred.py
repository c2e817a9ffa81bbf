"""The deferred gap decision (controller/slam/deferred.py, docs/slam.md "A way back from a wrong
match"): in the half-turn-symmetric box of ``test_slam_flip`` the map is built so that, after a
gap, the scan and the prior together prefer the half-turned twin of the true pose (the first
decision is wrong); kept as a second hypothesis, the truth wins over the next scans, because
the twin's story needs a half turn in one gap that the constant-velocity prior then charges."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from test_slam_flip import PERIOD, _drive_into_gap, box_scan

from controller.slam import MatchResult, compose, relative
from controller.slam.deferred import DeferredGapSlam, distinct_runners_up

STEP = np.array([0.05, 0.0, 0.0])  # m a scan along the box, as before the gap


def _err(truth, pose) -> tuple[float, float]:
    e = relative(truth, pose)
    return float(np.hypot(e[0], e[1])), abs(float(e[2]))


def _twin_first():
    """The processor before the gap's scan (the twin's view mapped twice), the true pose of
    that scan and its time."""
    p, truth, _, t = _drive_into_gap(prior=True, n_twin=2)
    return p, truth, t


def _defer(p, truth, t, n_after: int = 2) -> DeferredGapSlam:
    """The gap's scan at ``truth`` and ``n_after`` scans after it at the old speed, through
    ``DeferredGapSlam`` from ``p``'s state."""
    slam = DeferredGapSlam.from_processor(p)
    pose = truth
    slam.update(box_scan(pose, t))
    for _ in range(n_after):
        pose, t = compose(pose, STEP), t + PERIOD
        slam.update(box_scan(pose, t))
    return slam


def test_without_deferring_the_twin_is_taken_and_kept():
    p, truth, t = _twin_first()
    assert not p.config.gap_defer                   # off by default: no fork
    slam = _defer(p, truth, t)
    assert p.n_gap_searches == 1 and slam.forks == 0 and len(slam.branches) == 1
    xy, th = _err(truth, slam.poses[-3])
    assert xy > 0.5 and th > np.deg2rad(170)


def test_the_deferred_decision_takes_the_truth_back():
    p, truth, t = _twin_first()
    p.config = replace(p.config, gap_defer=True, gap_defer_scans=2)
    slam = _defer(p, truth, t, n_after=0)
    assert slam.forks == 1 and len(slam.branches) == 2
    # the twin is the first decision: the lower cost right after the fork
    assert _err(truth, slam.best.poses[-1])[1] > np.deg2rad(170)
    p, _, _ = _twin_first()
    p.config = replace(p.config, gap_defer=True, gap_defer_scans=2)
    slam = _defer(p, truth, t, n_after=2)
    assert len(slam.branches) == 1 and slam.resolved == 1 and slam.switched == 1
    xy, th = _err(truth, slam.poses[-3])           # the gap's scan, rewritten
    assert xy < 0.05 and th < np.deg2rad(2.0)
    end = compose(compose(truth, STEP), STEP)
    xy, th = _err(end, slam.poses[-1])
    assert xy < 0.05 and th < np.deg2rad(2.0)


def test_runners_up_are_other_hypotheses_within_the_margin():
    def m(x, y, th):
        return MatchResult(np.array([x, y, th]), np.eye(3), 0.5, 1)

    ranked = ((10.0, m(0, 0, 0)), (11.0, m(0.1, 0, 0.1)),  # within reach: the same
              (12.0, m(1.0, 0, 0)), (13.0, m(1.05, 0, 0)),   # another, then its duplicate
              (14.0, m(0, 0, 3.0)), (80.0, m(5, 5, 0)))      # another; beyond the margin
    kept = distinct_runners_up(ranked, 50.0, 0.2, 0.45, 5)
    assert [c for c, _ in kept] == [12.0, 14.0]
    assert [c for c, _ in distinct_runners_up(ranked, 50.0, 0.2, 0.45, 1)] == [12.0]
    assert distinct_runners_up(ranked, 1.5, 0.2, 0.45, 5) == []
