"""Unit tests of controller.slam: cell rules, interpolation, matcher, beam filtering, metrics."""

from __future__ import annotations

import numpy as np
import pytest

from controller.slam import (
    GridLevel,
    LaserScan,
    LogOddsRules,
    MultiResolutionMap,
    SlamConfig,
    SlamProcessor,
    compose,
    interpolate,
    match,
    relation_error,
    relative,
    valid_beams,
    velocity_delta,
)
from controller.slam.grid import logit, probability
from controller.slam.matcher import gauss_newton_step


def room_scan(pose_world, n_beams=541, fov=3 * np.pi / 2, half=(3.025, 2.025), noise=0.0,
              rng=None):
    """Ranges of a laser at ``pose_world`` inside an axis-aligned box with a pillar.

    The walls lie on cell nodes of a 0.05 m, 256-cell grid, so the map holds them without the
    half-cell rounding of hector's end-point update and the matcher's own accuracy is tested.
    """
    angles = -0.5 * fov + fov * np.arange(n_beams) / (n_beams - 1)
    x, y, th = pose_world
    d = np.column_stack((np.cos(angles + th), np.sin(angles + th)))
    with np.errstate(divide="ignore", invalid="ignore"):
        tx = np.where(d[:, 0] > 0, (half[0] - x) / d[:, 0], (-half[0] - x) / d[:, 0])
        ty = np.where(d[:, 1] > 0, (half[1] - y) / d[:, 1], (-half[1] - y) / d[:, 1])
    r = np.minimum(np.abs(tx), np.abs(ty))
    # a square pillar 0.4 m wide centred at (1.525, 0.825): breaks the box's symmetry
    c, h = np.array([1.525, 0.825]), 0.2
    o = np.array([x, y])
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (c - h - o) / d
        t2 = (c + h - o) / d
    tmin = np.minimum(t1, t2).max(axis=1)
    tmax = np.maximum(t1, t2).min(axis=1)
    hit = (tmax >= tmin) & (tmin > 0)
    r = np.where(hit, np.minimum(r, tmin), r)
    if noise:
        r = r + rng.normal(0.0, noise, r.shape)
    return LaserScan(r, angles, 30.0, 0.0)


# -- log-odds cell rules ------------------------------------------------------------------------
def test_logodds_rules_values():
    rules = LogOddsRules()
    assert rules.l_free == pytest.approx(np.log(0.4 / 0.6))
    assert rules.l_occ == pytest.approx(np.log(9.0))
    assert probability(np.float64(0.0)) == pytest.approx(0.5)
    assert probability(np.float64(logit(0.9))) == pytest.approx(0.9)


def test_ray_cast_free_then_hit_once_per_scan():
    g = GridLevel(1.0, 20, origin_world=(0.0, 0.0))
    # two beams to the same end cell and one crossing it: each cell changes once per scan
    ends = np.array([[10.0, 5.0], [10.2, 5.1], [14.0, 5.0]])
    g.update_by_scan(np.array([2.0, 5.0]), ends)
    lf, lo = g.rules.l_free, g.rules.l_occ
    assert g.logodds[5, 2] == pytest.approx(lf)          # start cell is free
    assert g.logodds[5, 6] == pytest.approx(lf)          # crossed by all three beams: once
    assert g.logodds[5, 10] == pytest.approx(lo)         # hit wins over being crossed
    assert g.logodds[5, 14] == pytest.approx(lo)
    assert g.logodds[5, 12] == pytest.approx(lf)
    assert g.logodds[5, 15] == 0.0                       # beyond the end: untouched
    assert g.prob[5, 10] == pytest.approx(0.9)
    g.update_by_scan(np.array([2.0, 5.0]), ends)
    assert g.logodds[5, 10] == pytest.approx(2 * lo)
    assert g.logodds[5, 6] == pytest.approx(2 * lf)


def test_hit_saturates_at_l_max():
    g = GridLevel(1.0, 10, origin_world=(0.0, 0.0), rules=LogOddsRules(l_max=5.0))
    for _ in range(10):
        g.update_by_scan(np.array([1.0, 1.0]), np.array([[6.0, 1.0]]))
    assert 5.0 <= g.logodds[1, 6] < 5.0 + g.rules.l_occ


def test_log_odds_bounds_from_the_config_set_how_fast_a_cell_a_box_left_clears():
    """A cell hit 30 times, then passed through: with hector's bounds (50) it stays occupied
    after 60 passes; with OctoMap's clamping (3.5 / -2) it is free after 10."""
    def passes_to_free(config):
        proc = SlamProcessor(config)
        level = proc.map.levels[0]
        for _ in range(30):   # the box's face, 1 m ahead of the laser
            level.update_by_scan(level.world_to_cell(np.zeros((1, 2)))[0],
                                 level.world_to_cell(np.array([[1.0, 0.0]])))
        cell = np.floor(level.world_to_cell(np.array([[1.0, 0.0]]))[0] + 0.5).astype(int)
        for n in range(1, 61):   # the box gone: the beams pass through to a wall at 1.5 m
            level.update_by_scan(level.world_to_cell(np.zeros((1, 2)))[0],
                                 level.world_to_cell(np.array([[1.5, 0.0]])))
            if level.prob[cell[1], cell[0]] < 0.5:
                return n
        return None

    assert passes_to_free(SlamConfig(size=128)) is None
    n = passes_to_free(SlamConfig(size=128, logodds_max=3.5, logodds_min=-2.0))
    rules = LogOddsRules()
    top = np.ceil(3.5 / rules.l_occ) * rules.l_occ   # hits are added while below 3.5
    assert n == int(np.floor(top / -rules.l_free)) + 1 == 11


def test_ray_cast_skips_beams_leaving_the_grid():
    g = GridLevel(1.0, 10, origin_world=(0.0, 0.0))
    cast = g.update_by_scan(np.array([5.0, 5.0]), np.array([[20.0, 5.0], [8.0, 5.0]]))
    assert cast == 1
    assert g.logodds[5, 9] == 0.0


def test_multiresolution_levels_share_the_area():
    m = MultiResolutionMap(0.05, 256, 3)
    assert [lv.resolution for lv in m.levels] == [0.05, 0.1, 0.2]
    assert [lv.size for lv in m.levels] == [256, 128, 64]
    for lv in m.levels:   # the map centre is the world origin on every level
        centre = lv.world_to_cell(np.zeros((1, 2)))[0]
        assert centre == pytest.approx([(lv.size - 1) / 2] * 2)


# -- interpolation ------------------------------------------------------------------------------
def test_bilinear_value_at_nodes_and_midpoints():
    grid = np.array([[0.0, 1.0], [2.0, 3.0], [0.0, 0.0]])
    v, _, _ = interpolate(grid, np.array([0.0, 1.0 - 1e-12, 0.5, 0.5]),
                          np.array([0.0, 0.0, 0.0, 0.5]))
    assert v == pytest.approx([0.0, 1.0, 0.5, 1.5])


def test_bilinear_gradient_matches_finite_differences():
    rng = np.random.default_rng(1)
    grid = rng.uniform(0, 1, (30, 40))
    x = rng.uniform(1, 38, 200)
    y = rng.uniform(1, 28, 200)
    # stay away from cell borders where the bilinear patch has kinks
    x = np.floor(x) + np.clip(x - np.floor(x), 0.05, 0.95)
    y = np.floor(y) + np.clip(y - np.floor(y), 0.05, 0.95)
    _, gx, gy = interpolate(grid, x, y)
    h = 1e-6
    fx = (interpolate(grid, x + h, y)[0] - interpolate(grid, x - h, y)[0]) / (2 * h)
    fy = (interpolate(grid, x, y + h)[0] - interpolate(grid, x, y - h)[0]) / (2 * h)
    assert gx == pytest.approx(fx, abs=1e-6)
    assert gy == pytest.approx(fy, abs=1e-6)


def test_interpolation_outside_is_zero():
    grid = np.ones((5, 5))
    v, gx, gy = interpolate(grid, np.array([-1.0, 4.5, 2.0]), np.array([2.0, 2.0, 2.0]))
    assert v.tolist() == [0.0, 0.0, 1.0]
    assert gx.tolist() == [0.0, 0.0, 0.0]


# -- matcher ------------------------------------------------------------------------------------
def built_map(resolution=0.05, size=256, levels=3):
    p = SlamProcessor(SlamConfig(resolution=resolution, size=size, levels=levels))
    for pose in ([0.0, 0.0, 0.0], [0.3, -0.2, 0.4], [-0.5, 0.4, -0.5]):
        scan = room_scan(pose)
        pts, _ = p.scan_points_base(scan)
        p.integrate(np.array(pose), pts)
    return p


@pytest.mark.parametrize("offset", [(0.10, -0.06, 0.05), (-0.15, 0.12, -0.08), (0.0, 0.0, 0.15)])
def test_matcher_recovers_known_offset(offset):
    p = built_map()
    truth = np.array([0.2, 0.1, 0.1])
    pts, _ = p.scan_points_base(room_scan(truth))
    res = match(p.map, truth + np.array(offset), pts, coarse_steps=10, fine_steps=10)
    assert np.hypot(*(res.pose_world[:2] - truth[:2])) < 0.01       # under a fifth of a cell
    assert abs(res.pose_world[2] - truth[2]) < np.deg2rad(0.5)
    assert res.score > 0.6


def test_gauss_newton_step_points_downhill():
    p = built_map()
    lv = p.map.levels[0]
    truth = np.array([0.2, 0.1, 0.1])
    pts, _ = p.scan_points_base(room_scan(truth))
    guess = lv.pose_world_to_cell(truth + np.array([0.03, -0.02, 0.01]))
    delta, H, _ = gauss_newton_step(lv.prob, guess, pts / lv.resolution)
    err = guess - lv.pose_world_to_cell(truth)
    assert np.dot(delta, err) < 0
    assert np.all(np.linalg.eigvalsh(H) > 0)


def test_processor_tracks_a_drive_with_prior_without_and_constant_velocity():
    rng = np.random.default_rng(0)
    poses = [np.array([0.05 * k - 1.0, 0.02 * k - 0.5, 0.03 * k]) for k in range(25)]
    for use_prior, cv in ((False, False), (True, False), (False, True)):
        p = SlamProcessor(SlamConfig(resolution=0.05, size=256, update_distance=0.1,
                                     update_angle=0.1, constant_velocity=cv,
                                     restart_from_last=cv),
                          initial_pose_world=tuple(poses[0]))
        for k, pose in enumerate(poses):
            delta = relative(poses[k - 1], pose) if (use_prior and k) else None
            res = p.update(room_scan(pose, noise=0.005, rng=rng), delta_base=delta)
        assert np.hypot(*(res.pose_world[:2] - poses[-1][:2])) < 0.03
        assert abs(res.pose_world[2] - poses[-1][2]) < np.deg2rad(1.0)
        assert p.n_map_updates > 3


# -- invalid beams -------------------------------------------------------------------------------
def test_invalid_beams_are_dropped_and_counted():
    r = np.array([1.0, np.nan, np.inf, -np.inf, 0.0, 0.05, 31.0, 30.0, 2.0])
    ok, st = valid_beams(r, 0.1, 30.0)
    assert ok.tolist() == [True, False, False, False, False, False, False, False, True]
    assert (st.total, st.nan, st.inf, st.zero, st.too_short, st.too_long, st.used) == \
        (9, 1, 2, 1, 1, 2, 2)
    assert st.dropped == 7


def test_invalid_beams_never_reach_the_map():
    scan = room_scan([0.0, 0.0, 0.0], n_beams=100)
    r = scan.ranges.copy()
    r[::4] = np.nan
    r[1::4] = 0.0
    r[2::8] = np.inf
    bad = LaserScan(r, scan.angles, 30.0, 0.0)
    p = SlamProcessor(SlamConfig(resolution=0.05, size=256))
    res = p.update(bad)
    assert res.stats.nan == 25 and res.stats.zero == 25 and res.stats.inf == 13
    assert res.stats.used == 100 - 25 - 25 - 13
    assert p.stats.total == 100
    assert np.isfinite(p.map.levels[0].logodds).all()
    res2 = p.update(bad)
    assert np.isfinite(res2.pose_world).all()
    assert p.stats.nan == 50


def test_all_beams_invalid_keeps_pose():
    scan = LaserScan(np.full(50, np.nan), np.linspace(-1, 1, 50), 30.0, 0.0)
    p = SlamProcessor(SlamConfig(resolution=0.05, size=64))
    p.update(room_scan([0, 0, 0]))
    res = p.update(scan, pose_hint=np.array([0.1, 0.0, 0.0]))
    assert res.pose_world == pytest.approx([0.1, 0.0, 0.0])
    assert res.stats.used == 0


# -- SE(2) helpers and metric --------------------------------------------------------------------
def test_compose_relative_roundtrip_and_velocity_delta():
    a = np.array([1.0, -2.0, 0.7])
    b = np.array([0.3, 0.4, -1.2])
    assert relative(a, compose(a, b)) == pytest.approx(b)
    d = velocity_delta(1.0, np.pi / 2, 1.0)   # quarter circle of radius 2/π
    assert d == pytest.approx([2 / np.pi, 2 / np.pi, np.pi / 2])
    assert velocity_delta(0.5, 0.0, 2.0) == pytest.approx([1.0, 0.0, 0.0])


def test_relation_error_zero_for_exact_and_known_for_shifted():
    t = np.arange(5.0)
    poses = np.array([[k * 0.5, 0.1 * k, 0.2 * k] for k in range(5)])
    rels = []
    for i, j in ((0, 1), (1, 3), (4, 2)):
        d = relative(poses[i], poses[j])
        rels.append([t[i], t[j], d[0], d[1], 0.0, 0.0, 0.0, d[2]])
    rels = np.array(rels)
    e = relation_error(t, poses, rels)
    assert e.trans_mean == pytest.approx(0.0, abs=1e-12)
    assert e.rot_mean_deg == pytest.approx(0.0, abs=1e-10)
    rels[:, 2] += 0.1
    rels[:, 7] += np.deg2rad(2.0)
    e = relation_error(t, poses, rels)
    assert e.rot_mean_deg == pytest.approx(2.0)
    assert e.n == 3
    with pytest.raises(ValueError):
        relation_error(t + 10.0, poses, rels)


# -- robustness additions (heading search, extra starts, motion prior) ---------------------------
def test_heading_search_recovers_a_turn_plain_gauss_newton_misses():
    p = built_map()
    truth = np.array([0.2, 0.1, 0.1])
    pts, _ = p.scan_points_base(room_scan(truth))
    guess = truth + np.array([0.0, 0.0, 0.8])          # 46° off: outside the GN basin
    plain = match(p.map, guess, pts)
    searched = match(p.map, guess, pts, search_half_width=0.9)
    assert abs(plain.pose_world[2] - truth[2]) > np.deg2rad(2.0)
    assert abs(searched.pose_world[2] - truth[2]) < np.deg2rad(0.5)
    assert np.hypot(*(searched.pose_world[:2] - truth[:2])) < 0.01


def test_extra_start_wins_over_a_glitched_guess():
    p = built_map()
    truth = np.array([0.2, 0.1, 0.1])
    pts, _ = p.scan_points_base(room_scan(truth))
    glitch = truth + np.array([0.6, -0.4, 0.0])         # an odometry jump
    res = match(p.map, glitch, pts, extra_starts=[truth + np.array([0.03, 0.02, 0.01])])
    assert np.hypot(*(res.pose_world[:2] - truth[:2])) < 0.01


def test_motion_prior_holds_the_pose_where_the_scan_says_nothing():
    # only the two long walls of a corridor (no end): the axis is unobservable
    p = SlamProcessor(SlamConfig(resolution=0.05, size=256, prior_sigma_xy=0.05,
                                 prior_sigma_theta=0.05))
    angles = np.linspace(-2.0, 2.0, 301)
    with np.errstate(divide="ignore"):
        r = np.abs(0.525 / np.sin(angles))    # walls on cell nodes (see room_scan)
    scan = LaserScan(np.where(r < 5.0, r, np.inf), angles, 30.0, 0.0)
    p.update(scan)
    res = p.update(scan, delta_base=np.array([0.3, 0.0, 0.0]))
    assert res.pose_world[0] == pytest.approx(0.3, abs=0.02)
    assert abs(res.pose_world[1]) < 0.01


def test_constant_velocity_guess_repeats_the_last_motion():
    p = SlamProcessor(SlamConfig(resolution=0.05, size=256, constant_velocity=True))
    first = p.update(room_scan([0.0, 0.0, 0.0])).pose_world
    second = p.update(room_scan([0.1, 0.0, 0.05]), pose_hint=np.array([0.1, 0.0, 0.05]))
    assert second.pose_world == pytest.approx([0.1, 0.0, 0.05], abs=0.01)
    blind = LaserScan(np.full(10, np.nan), np.linspace(-1, 1, 10), 30.0, 0.0)
    res = p.update(blind)                      # nothing to match: the guess is the result
    expected = compose(second.pose_world, relative(first, second.pose_world))
    assert res.pose_world == pytest.approx(expected)
