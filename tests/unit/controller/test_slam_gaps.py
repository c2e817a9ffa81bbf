"""Gaps between scans, scan only (controller/slam): the pose extrapolator on a synthetic
constant-velocity track, the branch-and-bound search against the exhaustive one, and a jump
beyond the recovery window that the gap search recovers (docs/slam.md, "Gaps")."""

from __future__ import annotations

import numpy as np
import pytest
from test_slam_unit import room_scan

from controller.slam import LaserScan, SlamConfig, SlamProcessor, compose, relative
from controller.slam.branch_bound import branch_and_bound_search, max_grids
from controller.slam.correlative import (
    PooledLevel,
    SearchPrior,
    correlative_search,
    window_lookups,
)
from controller.slam.extrapolator import PoseExtrapolator
from controller.slam.grid import GridLevel, MultiResolutionMap
from controller.slam.matcher import MatchResult
from controller.slam.recovery import SearchSettings, gap_search
from controller.slam.se2 import motion_twist, twist_motion, velocity_delta

PERIOD = 0.1  # s


def test_twist_exponential_and_logarithm_are_inverse():
    for d in ([0.3, -0.1, 0.0], [0.8, 0.2, 1.2], [-0.2, 0.5, -2.9], [0.0, 0.0, 0.7]):
        d = np.array(d)
        assert twist_motion(motion_twist(d)) == pytest.approx(d, abs=1e-12)
    # a forward speed and yaw rate: the same arc as velocity_delta
    assert twist_motion([0.5 * 0.8, 0.0, 0.4 * 0.8]) == pytest.approx(velocity_delta(0.5, 0.4, 0.8))


def _arc(n: int, v=0.6, omega=0.5, start=(1.0, -2.0, 0.3)):
    """Poses of a constant twist at the scan times k·PERIOD, k = 0 … n − 1."""
    step = velocity_delta(v, omega, PERIOD)
    poses = [np.array(start)]
    for _ in range(n - 1):
        poses.append(compose(poses[-1], step))
    return poses


def test_extrapolator_predicts_a_constant_velocity_track_and_counts_missing_scans():
    poses = _arc(12)
    ex = PoseExtrapolator(accel=2.0, angular_accel=6.0)
    assert not ex.ready
    for k in range(8):
        ex.add(k * PERIOD, poses[k])
    assert ex.ready
    nxt = ex.predict(8 * PERIOD)
    assert nxt.pose_world == pytest.approx(poses[8], abs=1e-9)
    # three scans missing: four periods along the same arc, not a straight line
    gap = ex.predict(11 * PERIOD)
    assert gap.pose_world == pytest.approx(poses[11], abs=1e-9)
    assert np.hypot(*(compose(poses[7], 4 * relative(poses[7], poses[8]))[:2]
                      - poses[11][:2])) > 0.01
    # the window grows as ½·a·dt²: a few cm after one period, wide after four
    assert nxt.window_xy == pytest.approx(0.5 * 2.0 * PERIOD ** 2)
    assert nxt.window_theta == pytest.approx(0.5 * 6.0 * PERIOD ** 2)
    assert gap.window_xy == pytest.approx(0.5 * 2.0 * (4 * PERIOD) ** 2)
    assert ex.window(10.0) == (2.0, np.pi)                    # capped


def test_extrapolator_with_jittered_times_and_without_times():
    poses = _arc(10)
    rng = np.random.default_rng(3)
    ex = PoseExtrapolator()
    t = np.arange(10) * PERIOD + rng.uniform(-0.007, 0.007, 10)   # the logger's jitter
    for k in range(9):
        ex.add(t[k], poses[k])
    # the jitter is not motion: the last motion is repeated as it was
    assert ex.predict(t[9]).pose_world == pytest.approx(compose(poses[8], relative(poses[7],
                                                                                    poses[8])))
    ex0 = PoseExtrapolator()
    for k in range(3):
        ex0.add(0.0, poses[k])                                 # scans without times
    p = ex0.predict(0.0)
    assert p.pose_world == pytest.approx(poses[3]) and p.window_xy == 0.0


def test_max_grids_bound_every_block():
    rng = np.random.default_rng(0)
    g = rng.random((37, 45)).astype(np.float32)
    grids = max_grids(g, 3)
    for d, P in enumerate(grids):
        w = 1 << d
        for y, x in ((0, 0), (5, 7), (36, 44), (30, 40)):
            assert P[y, x] == g[y:y + w, x:x + w].max()


def _room(cfg: SlamConfig, start) -> SlamProcessor:
    p = SlamProcessor(cfg, initial_pose_world=tuple(start))
    p.update(room_scan(start))
    return p


def _window_leaves(level, pooled, start, pts, window_xy, window_theta):
    """Brute force: the score of every pose of the window (as ``correlative_search``)."""
    headings, _, n_xy, sub, base = window_lookups(level, pooled, start, pts, window_xy,
                                                  window_theta, 200, 1)
    offs = np.arange(-n_xy, n_xy + 1)
    return np.array([[sub.ravel()[base[h] + y * sub.shape[1] + x].sum() for y in offs
                      for x in offs] for h in range(len(headings))])


def test_branch_and_bound_finds_the_best_poses_scoring_fewer_poses():
    start = np.array([-1.0, -0.5, 0.1])
    target = compose(start, np.array([1.0, 0.6, 1.4]))
    p = _room(SlamConfig(resolution=0.05, size=256), start)
    pts, _ = p.scan_points_base(room_scan(target))
    for k in (0, 1):
        level = p.map.levels[k]
        pooled = PooledLevel().get(level)
        ex = correlative_search(level, pooled, start, pts, 1.5, np.pi, candidates=4)
        bb = branch_and_bound_search(level, pooled, start, pts, 1.5, np.pi, candidates=4)
        assert bb.complete
        assert bb.scores[0] == pytest.approx(ex.scores[0], rel=1e-5)
        assert bb.evaluated < ex.evaluated / 20
        if k == 1:  # every candidate is among the window's best poses (brute force)
            scores = np.sort(_window_leaves(level, pooled, start, pts, 1.5, np.pi).ravel())
            assert bb.scores[0] == pytest.approx(scores[-1], rel=1e-6)
            assert np.all(bb.scores >= scores[-len(scores) // 1000])
        # the breadth-first search it replaced: the same poses (equal scores ordered alike)
        old = branch_and_bound_search(level, pooled, start, pts, 1.5, np.pi, candidates=4,
                                      best_first=False)
        assert np.array_equal(bb.poses_world, old.poses_world)
        assert bb.evaluated <= old.evaluated
        # a low threshold (the 64th dive leaf): breadth first splits every node above it,
        # best first only those above the k-th pick found so far
        bb, old = (branch_and_bound_search(level, pooled, start, pts, 1.5, np.pi, candidates=4,
                                           keep=64, best_first=b) for b in (True, False))
        assert np.array_equal(bb.poses_world, old.poses_world)
        assert bb.evaluated < old.evaluated / 2
        # the same without the precomputed pooled level (pooled over the window's crop)
        lazy = branch_and_bound_search(level, None, start, pts, 1.5, np.pi, candidates=4)
        assert np.array_equal(lazy.poses_world, bb.poses_world)
        d = np.hypot(*(bb.poses_world[0, :2] - target[:2]))
        assert d < 2 * level.resolution and abs(relative(target, bb.poses_world[0])[2]) < 0.05


def test_a_search_cut_by_its_node_budget_says_so():
    start = np.array([-1.0, -0.5, 0.1])
    target = compose(start, np.array([1.0, 0.6, 1.4]))
    p = _room(SlamConfig(resolution=0.05, size=256), start)
    pts, _ = p.scan_points_base(room_scan(target))
    level = p.map.levels[1]
    full = branch_and_bound_search(level, None, start, pts, 1.5, np.pi, candidates=4)
    cut = branch_and_bound_search(level, None, start, pts, 1.5, np.pi, candidates=4,
                                  max_nodes=full.evaluated // 2)
    assert full.complete and not cut.complete
    assert full.evaluated // 2 <= cut.evaluated < full.evaluated
    assert 1 <= len(cut.scores) <= 4 and cut.scores[0] <= full.scores[0] + 1e-9
    assert branch_and_bound_search(level, None, start, pts, 1.5, np.pi, candidates=4,
                                   max_nodes=full.evaluated).complete


def _drive_then_jump(gap_search: bool, **settings):
    """Scan only, 10 Hz: 0.03 m a scan straight ahead, then 15 scans missing (1.6 s) during
    which the robot drove 1.5 m and turned 100°: over 1 m and 90° from the constant-velocity
    guess, beyond the recovery window (±1 m, ±45°)."""
    cfg = SlamConfig(resolution=0.05, size=256, constant_velocity=True, recovery=True,
                     gap_search=gap_search, **settings)
    pose = np.array([-1.5, -0.8, 0.2])
    p = _room(cfg, pose)
    t = 0.0
    for _ in range(5):
        pose, t = compose(pose, np.array([0.03, 0.0, 0.0])), t + PERIOD
        scan = room_scan(pose)
        p.update(LaserScan(scan.ranges, scan.angles, scan.range_max, t))
    truth = compose(pose, np.array([1.5 * np.cos(0.6), 1.5 * np.sin(0.6), np.deg2rad(100.0)]))
    scan = room_scan(truth)
    guess = p.extrapolator.predict(t + 16 * PERIOD).pose_world
    res = p.update(LaserScan(scan.ranges, scan.angles, scan.range_max, t + 16 * PERIOD))
    return p, res, truth, guess


def test_gap_search_recovers_a_jump_beyond_the_recovery_window():
    p, res, truth, guess = _drive_then_jump(gap_search=True)
    off = relative(truth, guess)
    assert np.hypot(*off[:2]) > 1.0 and abs(off[2]) > np.deg2rad(90)
    assert p.n_gap_searches == 1 and p.n_gap_replaced == 1 and p.n_gap_cut == 0
    err = relative(truth, res.pose_world)
    assert np.hypot(*err[:2]) < 0.03 and abs(err[2]) < np.deg2rad(1.0)
    assert res.fit >= p.config.fit_min and not res.searched


def test_a_gap_search_cut_by_its_budget_is_counted():
    p, res, truth, _ = _drive_then_jump(gap_search=True, gap_max_nodes=1)
    assert p.n_gap_searches == 1 and p.n_gap_cut == 1


def test_without_the_gap_search_the_same_jump_is_lost():
    p, res, truth, _ = _drive_then_jump(gap_search=False)
    assert p.n_gap_searches == 0
    err = relative(truth, res.pose_world)
    assert np.hypot(*err[:2]) > 0.1 or abs(err[2]) > np.deg2rad(5.0)


def test_no_gap_search_at_the_dense_rate_or_with_a_motion_prior():
    cfg = SlamConfig(resolution=0.05, size=256, constant_velocity=True, gap_search=True)
    pose = np.array([-1.5, -0.8, 0.2])
    p = _room(cfg, pose)
    for k in range(1, 6):
        pose = compose(pose, np.array([0.03, 0.0, 0.01]))
        scan = room_scan(pose)
        p.update(LaserScan(scan.ranges, scan.angles, scan.range_max, k * PERIOD))
    assert p.n_gap_searches == 0                  # window 1 cm, 0.03 rad: within reach
    # with a motion prior the extrapolator is not used, whatever the gap
    pose = compose(pose, np.array([0.05, 0.0, 0.0]))
    scan = room_scan(pose)
    p.update(LaserScan(scan.ranges, scan.angles, scan.range_max, 20.0),
             delta_base=np.array([0.05, 0.0, 0.0]))
    assert p.n_gap_searches == 0


def _paint(level, pattern, pose, m: float) -> None:
    """Cells under the base-frame points ``pattern`` seen from ``pose`` set to (at least) M."""
    c, s = np.cos(pose[2]), np.sin(pose[2])
    w = np.column_stack((c * pattern[:, 0] - s * pattern[:, 1] + pose[0],
                         s * pattern[:, 0] + c * pattern[:, 1] + pose[1]))
    ij = np.floor(level.world_to_cell(w) + 0.5).astype(int)
    level.prob[ij[:, 1], ij[:, 0]] = np.maximum(level.prob[ij[:, 1], ij[:, 0]], m)


GUESS = np.array([0.0, 0.0, 0.2])
TRUTH = compose(GUESS, np.array([0.1, -0.05, 0.05]))    # 0.11 m, 3° from the guess
TWIN = compose(GUESS, np.array([-1.4, 0.6, 2.6]))       # 1.5 m away, turned 149°


def _look_alike_map():
    """A level holding one point pattern twice: weakly (M = 0.75) at the true pose and
    strongly (M = 0.95) at the look-alike."""
    rng = np.random.default_rng(7)
    r, a = rng.uniform(0.3, 1.0, 100), rng.uniform(-np.pi, np.pi, 100)
    pts = np.column_stack((r * np.cos(a), r * np.sin(a)))
    level = GridLevel(0.05, 128, origin_world=(-3.2, -3.2))
    for pose, m in ((TRUTH, 0.75), (TWIN, 0.95)):
        _paint(level, pts, pose, m)
    return level, pts, GUESS, TRUTH, TWIN


def test_the_prior_in_the_search_score_lifts_the_true_pose_over_a_far_look_alike():
    level, pts, guess, truth, twin = _look_alike_map()
    # σ 0.15 m, 0.3 rad: the look-alike costs (1.52/0.15)² + (2.6/0.3)² ≈ 178 (× w = 0.18:
    # 32 score units) against its 20 units' advantage on the scan (100 points × 0.2)
    prior = SearchPrior.from_covariance(np.diag([0.15 ** 2, 0.15 ** 2, 0.3 ** 2]), 0.3,
                                        len(pts), 200)
    assert prior.weight == pytest.approx(2 * 100 * 0.3 ** 2 / 100)
    alone = branch_and_bound_search(level, None, guess, pts, 2.0, np.pi, candidates=8)
    both = branch_and_bound_search(level, None, guess, pts, 2.0, np.pi, candidates=8,
                                   prior=prior)

    def dist(poses, to):
        return np.hypot(poses[:, 0] - to[0], poses[:, 1] - to[1])

    # the scan alone: all 8 candidates crowd round the look-alike, the truth is not among them
    assert np.all(dist(alone.poses_world, twin) < 0.25)
    assert np.all(dist(alone.poses_world, truth) > 1.0)
    # with the prior the truth comes first (within a cell and two heading steps)
    best = both.poses_world[0]
    assert dist(both.poses_world[:1], truth)[0] < 0.05
    assert abs(relative(truth, best)[2]) < 0.1
    # the search stays exact: the same picks as scoring every pose of the window
    ex = correlative_search(level, None, guess, pts, 2.0, np.pi, candidates=8, prior=prior)
    assert both.complete and both.evaluated < ex.evaluated / 10
    assert np.array_equal(both.poses_world, ex.poses_world)
    assert both.scores == pytest.approx(ex.scores, abs=1e-4)


def test_the_prior_bound_over_a_block_is_its_least_value():
    prior = SearchPrior((2.0, 3.0, 5.0), 0.5)
    rng = np.random.default_rng(1)
    for _ in range(50):
        dx, dy, span = int(rng.integers(-12, 12)), int(rng.integers(-12, 12)), 1 << int(
            rng.integers(0, 4))
        xs, ys = np.meshgrid(np.arange(dx, dx + span), np.arange(dy, dy + span))
        brute = prior.block_penalty(xs.ravel(), ys.ravel(), 1, 0.1).min()
        assert prior.block_penalty(np.array([dx]), np.array([dy]), span, 0.1)[0] == \
            pytest.approx(brute)
    assert prior.block_penalty(np.array([3]), np.array([-1]), 1, 0.1)[0] == pytest.approx(
        0.5 * (2.0 * 0.3 ** 2 + 3.0 * 0.1 ** 2))
    assert prior.heading_penalty(np.array([0.2]))[0] == pytest.approx(0.5 * 5.0 * 0.04)


def test_candidates_from_the_priors_box_find_the_truth_a_far_look_alike_hides():
    """``gap_gate_candidates``: part of the candidates come from the prior's 2σ box. A wall
    pattern (a hexagon within 0.6 m) mapped weakly at the truth and strongly at a look-alike
    outside the box: the window's 8 best poses all crowd round the look-alike, which the prior
    then rejects, and the plain match (left at the guess) stays 0.11 m off; 4 candidates from
    the box refine onto the truth."""
    rng = np.random.default_rng(7)
    ang, rad = np.sort(rng.uniform(-np.pi, np.pi, 6)), rng.uniform(0.35, 0.6, 6)
    v = np.column_stack((rad * np.cos(ang), rad * np.sin(ang)))

    def edges(n):
        f = np.linspace(0, 1, n, endpoint=False)[:, None]
        return np.vstack([v[j] + f * (v[(j + 1) % 6] - v[j]) for j in range(6)])

    grid_map = MultiResolutionMap(0.05, 128, 3)
    for level in grid_map.levels:
        for pose, m in ((TRUTH, 0.75), (TWIN, 0.95)):
            _paint(level, edges(200), pose, m)
    pts = edges(20)
    cov = np.diag([0.15 ** 2, 0.15 ** 2, 0.3 ** 2])      # the box: ±0.3 m, ±0.6 rad
    plain = MatchResult(GUESS.copy(), np.eye(3), 0.5, 0)
    out = {}
    for gate in (0, 4):
        s = SearchSettings(level=1, candidates=8, points=200, branch_and_bound=True,
                           gate_candidates=gate)
        out[gate] = gap_search(grid_map, GUESS, pts, 2.0, np.pi, plain, s, prior_cov=cov)
    assert not out[0].replaced          # the 8 candidates crowd the look-alike: none kept
    assert out[4].replaced
    err = relative(TRUTH, out[4].match.pose_world)
    assert np.hypot(*err[:2]) < 0.02 and abs(err[2]) < 0.03
