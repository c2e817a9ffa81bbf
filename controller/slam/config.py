"""The SLAM's parameters (``SlamConfig``), every one with its unit (docs/slam.md)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class SlamConfig:
    """SLAM parameters (defaults: hector_mapping's, except ``laser_min_dist``; see docs/slam.md).

    resolution : finest cell size, m (hector 0.025).
    size : cells per side of the finest level (hector 1024, i.e. a 25.6 m square).
    levels : resolution levels, cell size ``resolution · 2^i`` (hector 3).
    update_distance, update_angle : map update thresholds, m and rad (hector 0.4 / 0.9).
    laser_min_dist : shorter beams are dropped, m (hector 0.4; ours 0.1, see docs/slam.md).
    laser_max_dist : longer beams are dropped, m (hector 30); the scan's range_max also applies.
    laser_pose_base : (x m, y m, θ rad) of the laser in the base frame.
    p_free, p_occ : cell update probabilities (docs/design.md §5: 0.4 / 0.9).
    logodds_max, logodds_min : the cells' log-odds bounds (hector: a hit is added while below
        50; −50 keeps ``exp`` finite). Near bounds (OctoMap's clamping, 3.5 / −2) let the map
        follow a scene that changes: a cell a box has left is free again after
        (max − 0) / |logit(p_free)| beams through it, not 122.
    coarse_steps, fine_steps : Gauss–Newton steps per coarse level / on the finest level
        (hector uses 1 + 3 and 1 + 5 fixed steps; ours stop early when converged).
    search_half_width, search_step : heading search before matching, rad (0 = off).
    prior_sigma_xy, prior_sigma_theta : m, rad; when both > 0 and a motion prior
        (``delta_base``) is given without its own covariance (``delta_cov``), the prior's
        covariance is diag(σ_xy², σ_xy², σ_θ²) (0 = off, pure hector).
    scan_sigma : standard deviation of a beam's residual 1 − M: the scan's information is
        H / scan_sigma² (H the Gauss–Newton Hessian, m and rad), the scale at which it meets
        the prior's covariance in information form.
    prior_floor_xy, prior_floor_theta : m, rad, added in quadrature to the prior's standard
        deviations (a prior never pins the pose exactly).
    recovery : run the correlative search (``correlative.py``) when the match fails the fit test.
    fit_min : fit test: the match passes when at least this fraction of its end points lies on
        occupied cells (M > 0.5) of the finest level.
    recovery_window_xy, recovery_window_theta_deg : half widths of the search window, m and
        degrees, around the predicted pose.
    recovery_level : map level searched (−1 = the coarsest).
    recovery_candidates : best coarse poses refined by Gauss–Newton.
    recovery_points : end points (evenly thinned) scored by the search.
    degenerate_ratio : with a prior, directions whose scan information is below this fraction
        of the largest (eigenvalues of H/σ², rotation at a 1 m lever) are taken from the
        prior alone (solution remapping, Zhang, Kaess and Singh, ICRA 2016): the scan's
        information there is an artefact (grazing beams, cell discretisation), and weighing it
        against the prior would let it drag the pose (0 = plain information form).
    consistency_window : with a prior, the scans' relative motion over this many s is tested
        against the prior's compounded increment (``consistency.py``); a window that fails
        takes the prior's pose and the scan stays out of the map. 0: off.
    consistency_chi2 : the test's threshold on d² (χ² with 3 degrees of freedom; 16.27 is
        its 0.999 quantile).
    restart_from_last : with a predicted guess (motion prior or constant velocity), also start a
        match from the last pose and keep the better fit (guards against odometry glitches:
        stalls, jumps, late headings, and against sudden changes of motion).
    constant_velocity : without a motion prior, guess the pose extrapolated at the scan's time
        with the last two matched poses' velocity (``extrapolator.py``; the last scan-to-scan
        motion repeated when the scans carry no times) instead of the last pose.
    gap_search : with ``constant_velocity`` and no pose hint or motion prior, search the
        extrapolator's window around the guess whenever it exceeds the plain match's reach,
        and decide between far-apart hypotheses by the cost over all levels
        (``recovery.gap_search``; docs/slam.md, "Gaps").
    gap_accel, gap_angular_accel : the platform's acceleration bounds, m/s² and rad/s²: the
        window after dt s is ½·a·dt² in x and y and ½·α·dt² in θ (at most π).
    gap_max_window_xy : cap of that window in x and y, m.
    gap_level : map level the gap search scores (branch and bound, ``branch_bound.py``).
    gap_candidates : its best poses refined by Gauss–Newton (wide windows hold look-alikes).
    gap_best_first : the branch and bound splits the open node with the highest bound first
        and stops when none reaches the ``gap_candidates``-th pick: the exhaustive search's
        candidates (False: the breadth-first search with a threshold from dives that it
        replaced; ``branch_bound.py``).
    gap_max_nodes : the gap search's budget: its branch and bound stops after scoring this
        many nodes (0: no budget) and the search counts as cut (``n_gap_cut``); its candidates
        are then the best leaves found (off by default: on MIT every 8th scan a budget of
        40 000 nodes, ~15–25 ms of this machine's CPU, cut 23–86 of 247 searches depending on
        the thinning's phase and changed all four phases' results; docs/slam.md, "Gaps").
    gap_accel_psd, gap_angular_accel_psd : q_xy (m²/s³, per axis) and q_θ (rad²/s³), the
        power spectral densities of the platform's white-noise acceleration about constant
        velocity: the extrapolator's prediction has the covariance diag(q_xy, q_xy, q_θ)·dt³/3
        and the gap search weighs its candidates against it (``recovery.gap_score``; 0 = the
        scan alone decides). Defaults: the largest of the fits to the constant-velocity errors
        of the every-scan MIT trajectory over 2, 4 and 8 scans (docs/slam.md, "Gaps").
    gap_search_prior : the gap search's branch and bound scores each pose by the scan less
        the extrapolator's prior (``correlative.SearchPrior``: eᵀ Σ⁻¹ e in the search score's
        units, w = 2 n σ_M² / N; its exact least value over a node's box keeps the bound
        valid), so its ``gap_candidates`` are the best by scan and prior, not by the scan
        alone (docs/slam.md, "Gaps", item 8). Needs ``gap_accel_psd`` and
        ``gap_angular_accel_psd`` > 0.
    gap_gate_candidates : of the ``gap_candidates``, this many come from a second search over
        the prior's 2σ box (±2σ_xy, ±2σ_θ within the window: each axis's 95 % interval), the
        rest from the whole window, so a look-alike outside the box cannot take them all
        (0 = off; needs the prior; docs/slam.md, "Gaps", item 9).
    gap_defer : a gap search whose decision is not clear keeps its runners-up as hypotheses,
        each in its own copy of the processor (map included), runs them all on for
        ``gap_defer_scans`` scans and keeps the one whose summed ``recovery.gap_score`` is
        lowest (``deferred.py``; the CLI's ``--every K`` runs only; docs/slam.md, "A way
        back from a wrong match"). Off by default.
    gap_defer_margin : not clear: a runner-up's ``gap_score`` within this of the best's
        (−2 log of likelihood × prior, no unit). 400: on the forced bench every decision
        miss of MIT every 8th (the right pose offered and ranked second) had a margin of at
        most 378, and 12–14 % of the searches fork at it (docs/slam.md).
    gap_defer_scans : scans after the fork's own over which the hypotheses' costs are summed.
    gap_defer_branches : hypotheses at most, the first decision included (≥ 2 to defer).
    gap_defer_common_map : score every hypothesis of a fork on the map before the fork (its
        coarse levels), not on its own map, which holds its own scans since the fork.
    refine : after the grid match, refine the pose point-to-line against the end points of
        the last ``refine_scans`` scans in the map frame (``refine.py``; docs/slam.md, "Local
        refinement"); with a motion prior it is part of the refinement's cost, and the
        degenerate directions are then taken from the prior as before.
    refine_scans : scans in the refinement's local point set.
    refine_keyframes : those scans are the last ones that updated the map (keyframes), not
        the last matched scans.
    refine_grid_weight : the weight of the grid match's own term (information H /
        scan_sigma²) in the refinement's cost, beside the motion prior (1 = the match's
        posterior is the refinement's prior; 0 = the refinement and the motion prior alone;
        ``SlamProcessor._refine``).
    refine_max_dist : its correspondence threshold, m.
    refine_sigma, refine_huber : an end point's range noise and the Huber threshold, m.
    refine_iterations : its Gauss–Newton steps at most.
    refine_max_correction_xy, refine_max_correction_theta : a refinement that moves the pose
        farther than this from the grid match (m, rad) is rejected.
    center_world : world position (m) of the map centre (the first pose is the world origin).
    """

    resolution: float = 0.025
    size: int = 1024
    levels: int = 3
    update_distance: float = 0.4
    update_angle: float = 0.9
    laser_min_dist: float = 0.1
    laser_max_dist: float = 30.0
    laser_pose_base: tuple[float, float, float] = (0.0, 0.0, 0.0)
    p_free: float = 0.4
    p_occ: float = 0.9
    logodds_max: float = 50.0
    logodds_min: float = -50.0
    coarse_steps: int = 10
    fine_steps: int = 10
    search_half_width: float = 0.0
    search_step: float = 0.0175
    prior_sigma_xy: float = 0.0
    prior_sigma_theta: float = 0.0
    restart_from_last: bool = False
    constant_velocity: bool = False
    center_world: tuple[float, float] = (0.0, 0.0)
    scan_sigma: float = 0.3
    prior_floor_xy: float = 2e-4
    prior_floor_theta: float = 2e-4
    recovery: bool = False
    fit_min: float = 0.5
    recovery_window_xy: float = 1.0
    recovery_window_theta_deg: float = 45.0
    recovery_level: int = -1
    recovery_candidates: int = 4
    recovery_points: int = 200
    degenerate_ratio: float = 0.0
    consistency_window: float = 0.0
    consistency_chi2: float = 16.27
    gap_search: bool = False
    gap_accel: float = 2.0
    gap_angular_accel: float = 6.0
    gap_max_window_xy: float = 2.0
    gap_level: int = 1
    gap_candidates: int = 8
    gap_best_first: bool = True
    gap_max_nodes: int = 0
    gap_accel_psd: float = 0.16
    gap_angular_accel_psd: float = 0.85
    gap_see_through: bool = True
    gap_search_prior: bool = False
    gap_gate_candidates: int = 0
    gap_defer: bool = False
    gap_defer_margin: float = 400.0
    gap_defer_scans: int = 1
    gap_defer_branches: int = 3
    gap_defer_common_map: bool = False
    refine: bool = False
    refine_scans: int = 3
    refine_keyframes: bool = False
    refine_grid_weight: float = 0.0
    refine_max_dist: float = 0.2
    refine_sigma: float = 0.02
    refine_huber: float = 0.03
    refine_iterations: int = 10
    refine_max_correction_xy: float = 0.1
    refine_max_correction_theta: float = 0.05
