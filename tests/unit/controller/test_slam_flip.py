"""The gap search's rule between look-alikes (controller/slam, docs/slam.md "Gaps"): in a box
symmetric under a half turn the scan at a pose and at the pose turned 180° about the centre
are the same, so the map cannot tell them apart and the extrapolator's prior must; and the
see-through residual (``rays.py``) counts beams that cross a mapped wall."""

from __future__ import annotations

import numpy as np
import pytest

from controller.slam import LaserScan, SlamConfig, SlamProcessor, compose, relative
from controller.slam.extrapolator import PoseExtrapolator
from controller.slam.grid import GridLevel
from controller.slam.matcher import coarse_to_fine
from controller.slam.rays import see_through_cost
from controller.slam.recovery import gap_score

PERIOD = 0.1  # s
HALF = (4.0, 1.0)  # m: the box x ∈ ±4, y ∈ ±1, walls on cell nodes of a 0.05 m grid


def box_scan(pose, t=0.0, n_beams=721):
    """A 360° laser at ``pose`` in the box centred on the origin: the scan at (x, y, θ) is the
    scan at (−x, −y, θ + π)."""
    angles = -np.pi + 2 * np.pi * np.arange(n_beams) / n_beams
    d = np.column_stack((np.cos(angles + pose[2]), np.sin(angles + pose[2])))
    with np.errstate(divide="ignore", invalid="ignore"):
        tx = np.where(d[:, 0] > 0, (HALF[0] - pose[0]) / d[:, 0], (-HALF[0] - pose[0]) / d[:, 0])
        ty = np.where(d[:, 1] > 0, (HALF[1] - pose[1]) / d[:, 1], (-HALF[1] - pose[1]) / d[:, 1])
    return LaserScan(np.minimum(np.abs(tx), np.abs(ty)), angles, 30.0, t)


def flipped(pose):
    return np.array([-pose[0], -pose[1], pose[2] + np.pi])


def _drive_into_gap(prior: bool, n_twin: int = 1):
    """The map is first built (poses given) along the half-turned twin of the path, so the
    twin's view is mapped once more than the truth's and the scan alone prefers the twin; then
    scan only at 10 Hz, 0.05 m a scan along +x, and 15 scans missing (1.6 s at the same
    speed): the truth and its twin are 0.9 m apart, both inside the extrapolator's window."""
    cfg = SlamConfig(resolution=0.05, size=256, constant_velocity=True, gap_search=True,
                     update_distance=0.01, gap_see_through=False,
                     gap_accel_psd=0.16 if prior else 0.0,
                     gap_angular_accel_psd=0.85 if prior else 0.0)
    pose = np.array([-1.2, 0.3, 0.0])
    p = SlamProcessor(cfg, initial_pose_world=tuple(flipped(pose)))
    for k in range(n_twin):                        # the twin's path, mapped n_twin times
        q = flipped(compose(pose, np.array([0.05 * k - 0.1, 0.0, 0.0])))
        p.update(box_scan(q), pose_hint=q)
    t = 0.0
    p.update(box_scan(pose, t), pose_hint=pose)
    for _ in range(2):
        pose, t = compose(pose, np.array([0.05, 0.0, 0.0])), t + PERIOD
        p.update(box_scan(pose, t), pose_hint=pose)
    truth = compose(pose, np.array([0.8, 0.0, 0.0]))
    t += 16 * PERIOD
    return p, truth, p.extrapolator.predict(t), t


def test_half_turned_twin_fits_the_map_as_well_and_the_prior_decides():
    p, truth, pred, t = _drive_into_gap(prior=True)
    pts, _ = p.scan_points_base(box_scan(truth))
    twin = flipped(truth)
    assert np.hypot(*(twin[:2] - truth[:2])) < p.extrapolator.window(pred.dt)[0]
    # each refined by Gauss–Newton, as the gap search refines its candidates
    truth_fit, twin_fit = (coarse_to_fine(p.map, x, pts, 10, 10)[0] for x in (truth, twin))
    # the scan alone: nearly the same cost at both (the box's symmetry), the twin's lower
    # (measured 69.5 vs 67.4: Σ(1 − M)² over the coarse levels)
    alone = [gap_score(p.map, x, pts, pred.pose_world, None, 0.3) for x in (truth_fit, twin_fit)]
    assert alone[1] < alone[0] < alone[1] + 5.0
    # the prior (σ_θ ≈ 1.1 rad after 1.6 s) costs the twin (π / σ_θ)² ≈ 8 more, the scan's
    # advantage (69.5 − 67.4) / (2 · 0.3²) ≈ 12 being outweighed by it and the translation's
    sigma_th = np.sqrt(pred.covariance[2, 2])
    assert 0.8 < sigma_th < 1.5
    with_prior = [gap_score(p.map, x, pts, pred.pose_world, pred.covariance, 0.3)
                  for x in (truth_fit, twin_fit)]
    assert with_prior[0] < with_prior[1]
    res = p.update(box_scan(truth, t))
    err = relative(truth, res.pose_world)
    assert p.n_gap_searches == 1
    assert np.hypot(*err[:2]) < 0.05 and abs(err[2]) < np.deg2rad(2.0)   # half a cell: 0.035


def test_without_the_prior_the_half_turned_twin_wins():
    p, truth, pred, t = _drive_into_gap(prior=False)
    assert pred.covariance is None
    res = p.update(box_scan(truth, t))
    err = relative(flipped(truth), res.pose_world)
    assert p.n_gap_searches == 1 and p.n_gap_replaced == 1
    assert np.hypot(*err[:2]) < 0.1 and abs(err[2]) < np.deg2rad(3.0)


def test_extrapolator_covariance_grows_as_dt_cubed():
    ex = PoseExtrapolator(accel_psd=0.16, angular_accel_psd=0.85)
    c1, c2 = ex.covariance(0.4), ex.covariance(0.8)
    assert c1 == pytest.approx(np.diag([0.16, 0.16, 0.85]) * 0.4 ** 3 / 3)
    assert c2 == pytest.approx(8 * c1)
    assert PoseExtrapolator().covariance(1.0) is None         # no densities: no prior
    assert ex.covariance(0.0) is None


def test_see_through_counts_beams_that_cross_a_mapped_wall():
    g = GridLevel(0.1, 100, origin_world=(-5.0, -5.0))
    # a wall across x = 1 m (cells at x = 1.0, y ∈ [−2, 2]), mapped occupied
    ix = int(round((1.0 + 5.0) / 0.1))
    g.logodds[30:71, ix] = 5.0
    g.prob[:] = 1.0 / (1.0 + np.exp(-g.logodds))
    pose = np.array([0.0, 0.0, 0.0])
    short = np.array([[0.5, 0.0], [0.5, 0.3]])         # end before the wall
    on = np.array([[1.0, 0.0], [1.0, -0.5]])           # end on it (within the margin)
    through = np.array([[2.5, 0.0], [2.0, 1.0]])       # end beyond it: seen through
    assert see_through_cost(g, pose, short) == 0.0
    assert see_through_cost(g, pose, on) == 0.0
    rho = 2 * (1.0 / (1.0 + np.exp(-5.0)) - 0.5)
    assert see_through_cost(g, pose, through) == pytest.approx(2 * rho ** 2)
    # mixed, thinned: the sum over the kept beams is scaled back to all of them
    mixed = np.vstack([short, through])
    assert see_through_cost(g, pose, mixed) == pytest.approx(2 * rho ** 2)
    assert see_through_cost(g, pose, mixed, max_points=2) == pytest.approx(2 * rho ** 2)
    # the same end points seen from beyond the wall cross nothing
    assert see_through_cost(g, np.array([3.0, 0.0, np.pi]),
                            np.array([[0.5, 0.0], [1.0, 1.0]])) == 0.0
