"""The SLAM loop: match each scan, update the map when the pose moved enough (docs/design.md §5).

One job: hector's ``HectorSlamProcessor::update(dataContainer, poseHintWorld)``. For every scan:

1. drop invalid beams (NaN, ±inf, zero, shorter than ``laser_min_dist``, at or beyond
   ``laser_max_dist`` / the sensor's maximum), counting each reason (``BeamStats``);
2. take the initial guess: ``pose_hint`` if given, else the last pose composed with the motion
   prior ``delta_base`` (odometry delta or commanded velocity × dt) if given, else (with
   ``constant_velocity``) the pose extrapolated at the scan's time (``extrapolator.py``),
   else the last pose;
3. match the scan to the map coarse to fine (``matcher.match``; optionally with the heading
   search, the motion-prior term and a second start from the last pose, see ``SlamConfig``);
   scan only, with ``gap_search``, when the extrapolator's window is beyond the match's reach,
   also search that window by branch and bound (``recovery.gap_search``); with ``recovery``,
   a match that fails the fit test runs the recovery search (``recovery.recover``);
4. if the matched pose is more than ``update_distance`` m or ``update_angle`` rad from the pose of
   the last map update (or this is the first scan), ray-cast the scan into every level.

Frames: ``pose_world`` is the base frame in the map frame (x m, y m, θ rad); ``laser_pose_base``
is the laser frame in the base frame; scan ranges and angles are in the laser frame.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..kinematics import wrap_angle
from .config import SlamConfig
from .consistency import OdometryWindow
from .extrapolator import PoseExtrapolator, Prediction
from .grid import LogOddsRules, MultiResolutionMap
from .matcher import MatchResult, match
from .recovery import SearchOutcome, SearchSettings, gap_score, gap_search, recover, scan_fit
from .refine import LocalPoints, refine
from .scan import BeamStats, LaserScan, valid_beams
from .se2 import compose

__all__ = ["BeamStats", "Degeneracy", "LaserScan", "PendingScan", "SlamProcessor", "SlamResult",
           "valid_beams"]


@dataclass(frozen=True)
class Degeneracy:
    """The least-constrained direction of a scan match: the smallest eigenvalue of the scan's
    information H / scan_sigma² (1/m², rotation taken at a 1 m lever) and its unit
    eigenvector (x, y, θ) in the map frame. A small value means the scan leaves that direction
    to the prior (a corridor's axis)."""

    eigenvalue: float
    direction: np.ndarray


@dataclass(frozen=True)
class SlamResult:
    """Output of ``SlamProcessor.update`` for one scan.

    fit : fraction of the end points on occupied cells (M > 0.5) of the finest level.
    information : (3, 3) the scan's information H / scan_sigma² (m, rad), None without a match.
    covariance : (3, 3) covariance of the pose, scan and prior fused in information form.
    degenerate : the scan's least-constrained direction.
    searched, recovered : the correlative search ran / replaced the plain match.
    gap_cost : with ``gap_defer``, the gap search's rule (``recovery.gap_score``, −2 log of
        scan likelihood × prior) at the committed pose on the map before the scan; None
        without an extrapolated prediction with a covariance.
    """

    pose_world: np.ndarray
    stats: BeamStats
    map_updated: bool
    match: MatchResult | None = None
    fit: float | None = None
    information: np.ndarray | None = None
    covariance: np.ndarray | None = None
    degenerate: Degeneracy | None = None
    searched: bool = False
    recovered: bool = False
    gap_cost: float | None = None
    inconsistent: bool = False
    """The window test (``consistency_window``) replaced the pose by the prior's; the scan
    stayed out of the map."""


@dataclass(frozen=True)
class PendingScan:
    """A scan ``SlamProcessor.prepare`` matched and ``commit`` has not yet committed.

    timestamp : s. points_base : (N, 2) valid end points, base frame, m. stats : their counts.
    guess : (3,) the initial guess (x m, y m, θ rad, map frame).
    prediction : the extrapolator's prediction when it gave the guess, else None.
    gap : the gap search ran.
    prior_cov, prior_inv : (3, 3) the motion prior's covariance and its inverse, or None.
    result : the match (the gap search's choice), None on the first scan.
    ranked : the gap search's hypotheses, (``gap_score``, match) lowest first (() without it).
    delta : (3,) the motion prior's increment since the previous scan, or None.
    """

    timestamp: float
    points_base: np.ndarray
    stats: BeamStats
    guess: np.ndarray
    prediction: Prediction | None
    gap: bool
    prior_cov: np.ndarray | None
    prior_inv: np.ndarray | None
    result: MatchResult | None
    ranked: tuple = ()
    delta: np.ndarray | None = None


@dataclass
class SlamProcessor:
    """Hector-style SLAM on a multi-resolution log-odds map.

    ``update(scan, pose_hint=None, delta_base=None)`` returns the pose of the base in the map
    frame for that scan. ``stats`` accumulates the beam counts over all scans.
    """

    config: SlamConfig = field(default_factory=SlamConfig)
    initial_pose_world: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        cfg = self.config
        self.map = MultiResolutionMap(cfg.resolution, cfg.size, cfg.levels, cfg.center_world,
                                      LogOddsRules(p_free=cfg.p_free, p_occ=cfg.p_occ,
                                                   l_max=cfg.logodds_max, l_min=cfg.logodds_min))
        self.pose_world = np.asarray(self.initial_pose_world, dtype=float).copy()
        self._last_update_pose: np.ndarray | None = None
        self.stats = BeamStats()
        self.n_scans = 0
        self.n_map_updates = 0
        self._laser = np.asarray(cfg.laser_pose_base, dtype=float)
        self.extrapolator = PoseExtrapolator(cfg.gap_accel, cfg.gap_angular_accel,
                                             max_window_xy=cfg.gap_max_window_xy,
                                             accel_psd=cfg.gap_accel_psd,
                                             angular_accel_psd=cfg.gap_angular_accel_psd)
        """Constant-velocity guess and window without a motion prior (``extrapolator.py``)."""
        self.n_gap_searches = 0
        """Scans on which the gap search ran (the extrapolator's window beyond the match's reach)."""
        self.n_gap_replaced = 0
        """Scans whose pose a gap-search candidate gave."""
        self.gap_seconds: list[float] = []
        """Process CPU time (s) of each gap search with its refinements."""
        self.n_gap_cut = 0
        """Gap searches that their node budget (``gap_max_nodes``) cut before they were
        exhaustive (their candidates are the best found, not necessarily the window's)."""
        self.n_searches = 0
        """Scans on which the correlative search ran (the match failed its fit test)."""
        self.n_recovered = 0
        """Scans whose pose the correlative search replaced."""
        self.search_seconds: list[float] = []
        """Process CPU time (s) of each search with its refinements (CPU, not wall: what the
        search costs, whatever else the machine runs)."""
        self.last: SlamResult | None = None
        """The result of the latest scan."""
        self.local_points = LocalPoints(cfg.refine_scans) if cfg.refine else None
        """The last scans' end points for the point-to-line refinement (``refine.py``)."""
        self.n_refined = 0
        """Scans whose pose the point-to-line refinement moved."""
        self.window = (OdometryWindow(cfg.consistency_window, cfg.consistency_chi2)
                       if cfg.consistency_window > 0 else None)
        """The window test of the scans against the motion prior (``consistency.py``)."""

    def scan_points_base(self, scan: LaserScan) -> tuple[np.ndarray, BeamStats]:
        """Valid end points of a scan in the base frame (m), shape (N, 2), and the beam counts."""
        max_dist = min(self.config.laser_max_dist, float(scan.range_max))
        ok, stats = valid_beams(scan.ranges, self.config.laser_min_dist, max_dist)
        r = np.asarray(scan.ranges, dtype=float)[ok]
        a = np.asarray(scan.angles, dtype=float)[ok] + self._laser[2]
        pts = np.column_stack((r * np.cos(a) + self._laser[0], r * np.sin(a) + self._laser[1]))
        return pts, stats

    def update(self, scan: LaserScan, pose_hint: np.ndarray | None = None,
               delta_base: np.ndarray | None = None,
               delta_cov: np.ndarray | None = None) -> SlamResult:
        """Process one scan (see the module docstring); returns the matched pose and counts.

        ``delta_base`` is the motion since the previous scan in the base frame of that scan
        (x m, y m, θ rad) and ``delta_cov`` its covariance (3×3): the motion prior. With a
        prior the match minimises scan and prior together in information form; without
        ``delta_cov`` the prior's covariance comes from ``prior_sigma_*`` (if set).
        ``update`` is ``commit(prepare(...))``: the two halves let a deferred decision
        (``deferred.py``) commit another of the gap search's hypotheses in a copy.
        """
        return self.commit(self.prepare(scan, pose_hint, delta_base, delta_cov))

    def prepare(self, scan: LaserScan, pose_hint: np.ndarray | None = None,
                delta_base: np.ndarray | None = None,
                delta_cov: np.ndarray | None = None) -> PendingScan:
        """Steps 1–3 up to the gap search (module docstring): the scan matched against the map,
        nothing of it committed (the pose, the extrapolator and the map are unchanged; only
        the counters move). ``commit`` finishes it."""
        cfg = self.config
        points_base, stats = self.scan_points_base(scan)
        self.stats += stats
        self.n_scans += 1
        predicted, gap, pred = False, None, None
        if pose_hint is not None:
            guess = np.asarray(pose_hint, dtype=float)
        elif delta_base is not None:
            guess = compose(self.pose_world, np.asarray(delta_base, dtype=float))
            predicted = True
        elif cfg.constant_velocity and self.extrapolator.ready:
            pred = self.extrapolator.predict(scan.timestamp)
            guess, predicted = pred.pose_world, True
            if cfg.gap_search and self._beyond_reach(pred.window_xy, pred.window_theta,
                                                     points_base):
                gap = pred
        else:
            guess = self.pose_world
        prior_cov = self._prior_cov(guess, delta_base, delta_cov)
        # matcher cost Σ(1 − M)² + σ_M² eᵀ Σ_p⁻¹ e  ⇔  Σ(1 − M)²/σ_M² + eᵀ Σ_p⁻¹ e
        prior_inv = None if prior_cov is None else np.linalg.inv(prior_cov)
        prior_info = None if prior_inv is None else cfg.scan_sigma ** 2 * prior_inv
        result, ranked = None, ()
        if self._last_update_pose is not None:
            result = match(self.map, guess, points_base, cfg.coarse_steps, cfg.fine_steps,
                           cfg.search_half_width, cfg.search_step, None,
                           (self.pose_world,) if (cfg.restart_from_last and predicted) else (),
                           prior_info=prior_info, decide_all_levels=gap is not None)
            if gap is not None and len(points_base) >= 10:
                out = self._timed(gap_search, guess, points_base, gap.window_xy,
                                  gap.window_theta, result, gap=True,
                                  prior_cov=gap.covariance, scan_sigma=cfg.scan_sigma,
                                  rays_origin=self.rays_origin())
                result, ranked = out.match, out.ranked
        return PendingScan(scan.timestamp, points_base, stats, guess, pred, gap is not None,
                           prior_cov, prior_inv, result, ranked,
                           None if delta_base is None else np.asarray(delta_base, float))

    def commit(self, pending: PendingScan, choice: MatchResult | None = None) -> SlamResult:
        """Step 3's fit test and recovery, the refinement, and step 4 for a ``prepare``d scan,
        with its match or ``choice`` (another of its gap search's hypotheses) as the pose."""
        cfg = self.config
        points_base, guess, gap = pending.points_base, pending.guess, pending.gap
        result = pending.result if choice is None else choice
        fit, searched, recovered = None, False, False
        if result is None:
            pose = guess.copy()
        else:
            fit = self.fit(result.pose_world, points_base)
            if cfg.recovery and fit < cfg.fit_min and len(points_base) >= 10:
                searched = True
                out = self._timed(recover, guess, points_base, cfg.recovery_window_xy,
                                  np.deg2rad(cfg.recovery_window_theta_deg), result,
                                  all_levels=gap)
                result, recovered = out.match, out.replaced
                fit = self.fit(result.pose_world, points_base)
            pose = result.pose_world.copy()
            if self.local_points is not None:
                pose = self._refine(result, points_base, guess, pending.prior_inv)
        info = cov = degenerate = None
        if result is not None:
            info, cov, degenerate, eig = self._fuse(result, pending.prior_inv)
            if pending.prior_cov is not None and cfg.degenerate_ratio > 0 and not recovered:
                pose = self._remap(pose, guess, eig)
        gap_cost = None
        pred = pending.prediction
        if cfg.gap_defer and result is not None and pred is not None \
                and pred.covariance is not None:  # before the scan enters the map
            gap_cost = gap_score(self.map, pose, points_base, pred.pose_world, pred.covariance,
                                 cfg.scan_sigma, self.rays_origin(), cfg.recovery_points)
        inconsistent = False
        if self.window is not None and recovered:
            self.window.reset()  # the recovery search replaced a match the prior led astray
        elif self.window is not None and result is not None:
            prior_pose = self.window.test(pending.timestamp, pose, pending.delta,
                                          pending.prior_cov)
            if prior_pose is not None:
                pose, inconsistent = prior_pose, True
        self.extrapolator.add(pending.timestamp, pose)
        self.pose_world = pose

        updated = False
        if not inconsistent and (self._last_update_pose is None or self._moved_enough(pose)):
            self.integrate(pose, points_base)
            updated = True
        if self.local_points is not None and (updated or not cfg.refine_keyframes):
            self.local_points.add(pose, points_base)
        self.last = SlamResult(pose.copy(), pending.stats, updated, result, fit, info, cov,
                               degenerate, searched, recovered, gap_cost, inconsistent)
        return self.last

    def rays_origin(self) -> np.ndarray | None:
        """The laser's position in the base frame (m) for the see-through residual, or None
        when ``gap_see_through`` is off."""
        return self._laser[:2] if self.config.gap_see_through else None

    def _refine(self, result: MatchResult, points_base: np.ndarray, guess: np.ndarray,
                prior_inv: np.ndarray | None) -> np.ndarray:
        """The grid match's pose refined point-to-line against the last scans (``refine.py``).

        The refinement's cost adds the motion prior (centre ``guess``, information P =
        ``prior_inv`` in m, rad) and w = ``refine_grid_weight`` times the grid's own term, in one
        Gaussian (information form). The grid's term is G = H/σ_M² about the grid-only optimum
        ξ_g, and the match ξ_m minimised it together with the prior, so G (ξ_m − ξ_g) =
        P (guess − ξ_m); the sum is then wG + P about ξ_m + (1 − w)(wG + P)⁻¹ P (guess − ξ_m)
        (w = 1: the match's own posterior; w = 0: the motion prior alone), with no inverse of
        G, which a corridor makes singular."""
        cfg = self.config
        pose = result.pose_world
        target = self.local_points.target()
        if target is None:
            return pose
        centre, omega = (guess, prior_inv) if prior_inv is not None else (None, None)
        if cfg.refine_grid_weight > 0:
            grid_info = cfg.refine_grid_weight * self._scan_information(result)
            if omega is None:
                centre, omega = pose, grid_info
            else:
                e = centre - pose
                e[2] = wrap_angle(e[2])
                omega = omega + grid_info
                centre = pose + (1.0 - cfg.refine_grid_weight) * np.linalg.solve(
                    omega, prior_inv @ e)
        out = refine(target, pose, points_base, max_dist=cfg.refine_max_dist,
                     sigma=cfg.refine_sigma, huber=cfg.refine_huber,
                     iterations=cfg.refine_iterations, prior_world=centre, prior_info=omega,
                     max_correction_xy=cfg.refine_max_correction_xy,
                     max_correction_theta=cfg.refine_max_correction_theta)
        self.n_refined += int(out.accepted)
        return out.pose_world

    def _prior_cov(self, guess: np.ndarray, delta_base, delta_cov) -> np.ndarray | None:
        """Covariance (world frame, 3×3) of the motion prior centred on ``guess``, or None."""
        cfg = self.config
        if delta_base is None:
            return None
        if delta_cov is None:
            if cfg.prior_sigma_xy <= 0 or cfg.prior_sigma_theta <= 0:
                return None
            delta_cov = np.diag([cfg.prior_sigma_xy ** 2, cfg.prior_sigma_xy ** 2,
                                 cfg.prior_sigma_theta ** 2])
        c, s = np.cos(self.pose_world[2]), np.sin(self.pose_world[2])
        R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])  # base → world
        cov = R @ np.asarray(delta_cov, dtype=float) @ R.T
        return cov + np.diag([cfg.prior_floor_xy ** 2, cfg.prior_floor_xy ** 2,
                              cfg.prior_floor_theta ** 2])

    def _fuse(self, result: MatchResult, prior_inv: np.ndarray | None):
        """The scan's information, the fused covariance and the least-constrained direction
        (``prior_inv``: the inverse of the prior's covariance, None without a prior)."""
        info = self._scan_information(result)
        total = info if prior_inv is None else info + prior_inv
        try:
            cov = np.linalg.inv(total)
        except np.linalg.LinAlgError:
            cov = np.linalg.pinv(total)
        vals, vecs = np.linalg.eigh(0.5 * (info + info.T))
        v = vecs[:, 0] * (1.0 if vecs[np.argmax(np.abs(vecs[:, 0])), 0] >= 0 else -1.0)
        return info, cov, Degeneracy(float(vals[0]), v), (vals, vecs)

    def _scan_information(self, result: MatchResult) -> np.ndarray:
        """The grid match's information H / scan_sigma² (3×3, m and rad)."""
        S = np.array([1.0 / self.map.levels[0].resolution, 1.0 / self.map.levels[0].resolution,
                      1.0])  # cell → m
        return result.hessian * S[:, None] * S[None, :] / self.config.scan_sigma ** 2

    def _remap(self, pose: np.ndarray, prior: np.ndarray,
               eig: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
        """Move the pose back onto the prior along the scan's degenerate directions
        (``eig``: eigenvalues and eigenvectors of the scan's symmetrised information)."""
        vals, vecs = eig
        weak = vals < self.config.degenerate_ratio * max(vals[-1], 1e-12)
        if not np.any(weak):
            return pose
        e = pose - prior
        e[2] = wrap_angle(e[2])
        V = vecs[:, weak]
        out = pose - V @ (V.T @ e)
        out[2] = wrap_angle(out[2])
        return out

    def fit(self, pose_world: np.ndarray, points_base: np.ndarray) -> float:
        """Fraction of the end points on occupied cells (M > 0.5) of the finest level."""
        return scan_fit(self.map.levels[0], pose_world, points_base)

    def reach(self, points_base: np.ndarray) -> tuple[float, float]:
        """What the plain match reaches from its start (m, rad): one cell c of the coarsest
        level in x and y; in θ the heading search's half width, or c / d₉₀ if larger (the
        turn that moves the 90th-percentile end point by one coarse cell; without end
        points only the heading search's)."""
        c = self.map.levels[-1].resolution
        if len(points_base) == 0:
            return c, self.config.search_half_width
        d90 = float(np.percentile(np.hypot(points_base[:, 0], points_base[:, 1]), 90))
        return c, max(self.config.search_half_width, c / max(d90, c))

    def _beyond_reach(self, window_xy: float, window_theta: float,
                      points_base: np.ndarray) -> bool:
        """The extrapolator's window exceeds the plain match's reach (``reach``)."""
        reach_xy, reach_theta = self.reach(points_base)
        if window_xy > reach_xy:
            return True
        if len(points_base) == 0:
            return False
        return bool(window_theta > reach_theta)

    def _timed(self, search, guess: np.ndarray, points_base: np.ndarray, window_xy: float,
               window_theta: float, plain: MatchResult, gap: bool = False, **kw
               ) -> SearchOutcome:
        """Run ``recovery.gap_search`` (``gap``) or ``recovery.recover`` with this map and
        settings, count it and its CPU time; returns its outcome."""
        cfg = self.config
        settings = SearchSettings(cfg.gap_level if gap else cfg.recovery_level,
                                  cfg.gap_candidates if gap else cfg.recovery_candidates,
                                  cfg.recovery_points,
                                  cfg.coarse_steps, cfg.fine_steps, cfg.fit_min,
                                  branch_and_bound=gap, best_first=cfg.gap_best_first,
                                  max_nodes=cfg.gap_max_nodes,
                                  search_prior=cfg.gap_search_prior,
                                  gate_candidates=cfg.gap_gate_candidates)
        t0 = time.process_time()
        out = search(self.map, guess, points_base, window_xy, window_theta, plain, settings,
                     **kw)
        if gap:
            self.n_gap_searches += 1
            self.n_gap_cut += int(not out.complete)
            self.n_gap_replaced += int(out.replaced)
            self.gap_seconds.append(time.process_time() - t0)
            return out
        self.n_searches += 1
        self.n_recovered += int(out.replaced)
        self.search_seconds.append(time.process_time() - t0)
        return out

    def integrate(self, pose_world: np.ndarray, points_base: np.ndarray) -> None:
        """Ray-cast end points (base frame, m) seen from ``pose_world`` into the map."""
        c, s = np.cos(pose_world[2]), np.sin(pose_world[2])
        ends = np.column_stack((c * points_base[:, 0] - s * points_base[:, 1] + pose_world[0],
                                s * points_base[:, 0] + c * points_base[:, 1] + pose_world[1]))
        origin = compose(pose_world, self._laser)[:2]
        self.map.update_by_scan(origin, ends)
        self._last_update_pose = np.asarray(pose_world, dtype=float).copy()
        self.n_map_updates += 1

    def _moved_enough(self, pose: np.ndarray) -> bool:
        last = self._last_update_pose
        d = np.hypot(pose[0] - last[0], pose[1] - last[1])
        return bool(d > self.config.update_distance
                    or abs(wrap_angle(pose[2] - last[2])) > self.config.update_angle)
