"""Matches beyond the Gauss–Newton basin: the gap search and the recovery search (docs/slam.md).

One job: turn the correlative search's candidates (``correlative.py``) into a pose, and decide
whether it replaces the plain match. Two uses, both in ``SlamProcessor.update``:

* **Gap search** (``gap_search``), scan only (no pose hint, no motion prior): when the pose
  extrapolator's window (``extrapolator.py``) is wider than what the plain match covers, the
  window around the extrapolated pose is searched *before* any fit test, as Cartographer runs
  its real-time correlative matcher ahead of the least-squares refinement (Hess et al., ICRA
  2016; Olson, ICRA 2009). The candidates, refined by Gauss–Newton, compete with the plain
  match on the **cost over all levels** (``decision_cost``).
* **Recovery** (``recover``): a match failed its fit test; the window is searched around the
  guess and a candidate replaces the match only if it has the lower cost *and* passes the fit
  test with a better fit (a scan that sees mostly new space fails the test at the right pose too
  and must not be moved onto old walls that happen to fit).

Why the cost over all levels decides among hypotheses far apart. On MIT CSAIL with every 4th
scan, in a 2 m wide corridor, 273 of 361 end points are the side walls within 2 m. The finest
level's cells ahead along those walls have been seen only at grazing angles from the last pose
(low M), the cells at the last pose were just mapped: Σ(1 − M)² on the finest level preferred
the last pose (33.7) to the true pose 1 m ahead (37.7). The coarse levels' cells are large
enough to be mapped already (0.1 m level 23.5 vs 35.2, 0.2 m level 17.2 vs 38.1), and the far
end points, which tell the two apart, weigh more there.

Poses are (x m, y m, θ rad) of the base in the map frame; end points (N, 2) in m, base frame.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..kinematics import wrap_angle
from .branch_bound import branch_and_bound_search
from .correlative import SearchPrior, correlative_search
from .grid import GridLevel, MultiResolutionMap
from .interp import interpolate
from .matcher import MatchResult, coarse_to_fine, decision_cost, scan_cost
from .rays import see_through_cost


def scan_fit(level: GridLevel, pose_world: np.ndarray, points_base: np.ndarray) -> float:
    """Fraction of the end points on occupied cells (M > 0.5) of ``level`` at ``pose_world``."""
    if len(points_base) == 0:
        return 0.0
    p = level.pose_world_to_cell(pose_world)
    c, s = np.cos(p[2]), np.sin(p[2])
    pts = points_base / level.resolution
    m, _, _ = interpolate(level.prob, c * pts[:, 0] - s * pts[:, 1] + p[0],
                          s * pts[:, 0] + c * pts[:, 1] + p[1])
    return float(np.mean(m > 0.5))


@dataclass(frozen=True)
class SearchSettings:
    """A search and its refinement, taken from ``SlamConfig`` by the processor: ``level``
    (recovery_level or gap_level), ``candidates`` (recovery_ or gap_candidates), ``points``
    (recovery_points), the Gauss–Newton steps and ``fit_min`` as there; ``branch_and_bound``
    searches with ``branch_bound.py`` (the same candidates, fewer poses scored) instead of the
    exhaustive ``correlative.py``: best first (``best_first``, else the breadth-first search it
    replaced), cut after ``max_nodes`` nodes scored (0: never); ``search_prior``: the gap
    search's window search scores score − the motion prior (``correlative.SearchPrior``), so
    its candidates are the best by scan and prior together, not by the scan alone;
    ``gate_candidates`` of the ``candidates`` come from the prior's 2σ box (``gap_search``)."""

    level: int = -1
    candidates: int = 4
    points: int = 200
    coarse_steps: int = 10
    fine_steps: int = 10
    fit_min: float = 0.5
    branch_and_bound: bool = False
    best_first: bool = True
    max_nodes: int = 0
    search_prior: bool = False
    gate_candidates: int = 0


@dataclass(frozen=True)
class SearchOutcome:
    """What a search gave: the chosen ``match``, whether a candidate ``replaced`` the plain
    match, and whether the window search was ``complete`` (False: its node budget cut it).
    ``ranked`` (the gap search only): every hypothesis it scored, the plain match and each
    refined candidate, as (``gap_score``, match) pairs, lowest first (``ranked[0]`` is
    ``match``): what a deferred decision keeps (``deferred.py``)."""

    match: MatchResult
    replaced: bool
    complete: bool = True
    ranked: tuple[tuple[float, MatchResult], ...] = ()


def _candidates(grid_map: MultiResolutionMap, centre: np.ndarray,
                points_base: np.ndarray, window_xy: float, window_theta: float,
                s: SearchSettings, prior: SearchPrior | None = None) -> tuple[list, bool]:
    """Correlative search around ``centre`` (its score less ``prior``'s penalty, if given),
    each candidate refined coarse to fine without a prior: ([(pose, H, score, steps,
    finest-level cost), θ unwrapped], the search complete)."""
    k = s.level % len(grid_map.levels)
    level = grid_map.levels[k]
    if s.branch_and_bound:
        found = branch_and_bound_search(level, None, centre, points_base, window_xy,
                                        window_theta, s.candidates, s.points,
                                        best_first=s.best_first, max_nodes=s.max_nodes,
                                        prior=prior)
    else:
        found = correlative_search(level, None, centre, points_base, window_xy, window_theta,
                                   s.candidates, s.points)
    return [coarse_to_fine(grid_map, start, points_base, s.coarse_steps, s.fine_steps,
                           first_level=k) for start in found.poses_world], found.complete


def gap_search(grid_map: MultiResolutionMap, centre: np.ndarray,
               points_base: np.ndarray, window_xy: float, window_theta: float,
               plain: MatchResult, s: SearchSettings, prior_cov: np.ndarray | None = None,
               scan_sigma: float = 0.3, rays_origin: np.ndarray | None = None
               ) -> SearchOutcome:
    """Search the extrapolator's window around ``centre``; the refined candidate with the
    lowest ``gap_score`` replaces ``plain`` if it is lower than the plain match's.
    ``prior_cov`` is the prediction's covariance (m², rad²; None: the scan alone decides);
    with ``s.search_prior`` it weighs the window search's score too (``SearchPrior``), and
    with ``s.gate_candidates`` = G, G of the candidates come from a second search over the
    prior's 2σ box (±2σ per axis, within the window), the other ``s.candidates`` − G from the
    whole window.
    """
    def score(pose: np.ndarray) -> float:
        return gap_score(grid_map, pose, points_base, centre, prior_cov, scan_sigma,
                         rays_origin, s.points)

    scored = [(score(plain.pose_world), plain)]
    prior = None
    if s.search_prior and prior_cov is not None:
        prior = SearchPrior.from_covariance(prior_cov, scan_sigma, len(points_base), s.points)
    n_gate = min(s.gate_candidates, s.candidates) if prior_cov is not None else 0
    found, complete = [], True
    if s.candidates > n_gate:
        found, complete = _candidates(grid_map, centre, points_base, window_xy, window_theta,
                                      replace(s, candidates=s.candidates - n_gate), prior)
    if n_gate:  # the prior's 2σ box (each axis's 95 % interval), the same score inside it
        sd = np.sqrt(np.diag(prior_cov))
        more, done = _candidates(grid_map, centre, points_base,
                                 min(window_xy, 2.0 * float(max(sd[0], sd[1]))),
                                 min(window_theta, 2.0 * float(sd[2])),
                                 replace(s, candidates=n_gate), prior)
        found, complete = found + more, complete and done
    for pose, H, sc, steps, _ in found:
        cost = score(pose)
        pose[2] = wrap_angle(pose[2])
        scored.append((cost, MatchResult(pose, H, sc, steps)))
    # stable: among equal costs the earliest (the plain match, then the search's order) wins,
    # as the strict "lower than the best so far" rule this replaced
    ranked = tuple(sorted(scored, key=lambda cm: cm[0]))
    return SearchOutcome(ranked[0][1], ranked[0][1] is not plain, complete, ranked)


def gap_score(grid_map: MultiResolutionMap, pose: np.ndarray, points_base: np.ndarray,
              predicted: np.ndarray, prior_cov: np.ndarray | None, scan_sigma: float,
              rays_origin: np.ndarray | None = None, ray_points: int = 120) -> float:
    """The gap search's rule between far-apart hypotheses: −2 log of scan likelihood × prior,

    ``d / (L·σ_M²) + eᵀ Σ⁻¹ e``,

    d = ``decision_cost`` (Σ(1 − M)² summed over the L coarse levels: their mean is one
    look at the same beams, not L independent ones), σ_M = ``scan_sigma`` (a beam's residual
    1 − M, as in the fusion), e = pose − ``predicted`` (θ wrapped) and Σ = ``prior_cov`` the
    extrapolator's covariance. Without a prior it is ``d`` alone (the same order)."""
    d = decision_cost(grid_map, pose, points_base)
    if rays_origin is not None:
        d += sum(see_through_cost(level, pose, points_base, rays_origin, ray_points)
                 for level in (grid_map.levels[1:] or grid_map.levels))
    if prior_cov is None:
        return d
    n_levels = max(len(grid_map.levels) - 1, 1)
    e = np.asarray(pose, dtype=float) - predicted
    e[2] = wrap_angle(e[2])
    return float(d / (n_levels * scan_sigma ** 2) + e @ np.linalg.solve(prior_cov, e))


def recover(grid_map: MultiResolutionMap, guess: np.ndarray, points_base: np.ndarray,
            window_xy: float, window_theta: float, plain: MatchResult, s: SearchSettings,
            all_levels: bool = False) -> SearchOutcome:
    """Recovery after a failed fit test (module docstring): search around ``guess``; a
    candidate replaces ``plain`` only with a lower cost (the finest level's, or
    ``decision_cost`` with ``all_levels``) and a fit ≥ ``fit_min`` above the plain match's."""
    finest = grid_map.levels[0]

    def cost_of(pose: np.ndarray, fine_cost: float | None = None) -> float:
        if all_levels:
            return decision_cost(grid_map, pose, points_base)
        return scan_cost(finest, pose, points_base) if fine_cost is None else fine_cost

    best, best_cost = plain, cost_of(plain.pose_world)
    plain_fit = scan_fit(finest, plain.pose_world, points_base)
    recovered = False
    found, complete = _candidates(grid_map, guess, points_base, window_xy, window_theta, s)
    for pose, H, score, steps, fine_cost in found:
        cost = cost_of(pose, fine_cost)
        fit = scan_fit(finest, pose, points_base)
        if cost < best_cost and fit >= s.fit_min and fit > plain_fit:
            pose[2] = wrap_angle(pose[2])
            best, best_cost, recovered = MatchResult(pose, H, score, steps), cost, True
    return SearchOutcome(best, recovered, complete)
