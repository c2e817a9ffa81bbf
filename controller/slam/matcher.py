"""Gauss–Newton scan-to-map matching, coarse to fine (Kohlbrecher et al. 2011 §IV-B, eqs. 7–13).

One job: find the pose ``ξ = (p_x, p_y, ψ)`` of the robot (base frame) in the map that minimises

.. math::

    ξ^* = \\arg\\min_ξ \\sum_{i=1}^{n} [1 - M(S_i(ξ))]^2, \\qquad
    S_i(ξ) = R(ψ)\\, s_i + (p_x, p_y)^T

with ``s_i`` the scan end points in the base frame and ``M`` the bilinearly interpolated
occupancy (``interp.interpolate``). One Gauss–Newton step is (eq. 12–13)

.. math::

    Δξ = H^{-1} \\sum_i [∇M(S_i) ∂S_i/∂ξ]^T [1 - M(S_i)], \\qquad
    H = \\sum_i [∇M(S_i) ∂S_i/∂ξ]^T [∇M(S_i) ∂S_i/∂ξ]

    ∂S_i/∂ξ = \\begin{pmatrix} 1 & 0 & -\\sin ψ\\, s_{i,x} - \\cos ψ\\, s_{i,y} \\\\
                               0 & 1 & \\cos ψ\\, s_{i,x} - \\sin ψ\\, s_{i,y} \\end{pmatrix}

All beams are evaluated at once with numpy. The solve runs in each level's cell coordinates,
from the coarsest level to the finest, each level starting from the previous level's result
(hector ``MapRepMultiMap::matchData``, which runs a fixed 1 + 3 steps on coarse levels and 1 + 5
on the finest; here up to ``coarse_steps`` / ``fine_steps`` with a convergence test), and the
rotation step is clamped to ±0.2 rad as in hector's ``ScanMatcher``.

Additions to hector, each optional except the first (docs/slam.md says why): a backtracking
step control (``match_level``), a motion-prior term, a coarse heading search
(``search_rotation``) and extra starting poses; competing hypotheses are decided by the final
cost on the finest level.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..kinematics import wrap_angle
from ..linalg3 import solve3
from .grid import GridLevel, MultiResolutionMap
from .interp import interpolate, interpolate_xy


@dataclass(frozen=True)
class MatchResult:
    """Result of one scan match.

    pose_world : matched pose (x m, y m, θ rad) of the base frame in the map frame.
    hessian : H of the last step on the finest level, in that level's cell units.
    score : mean occupancy ``M`` at the matched end points on the finest level (0..1).
    iterations : Gauss–Newton steps taken over all levels.
    """

    pose_world: np.ndarray
    hessian: np.ndarray
    score: float
    iterations: int


def _cells(points_base: np.ndarray, resolution: float) -> np.ndarray:
    """End points (N, 2) in m → (2, N) in cells, the layout :func:`_linearise` takes."""
    return np.asarray(points_base, dtype=float).T / resolution


def _linearise(prob: np.ndarray, pose_cell: np.ndarray, pts: np.ndarray
               ) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """Cost ``Σ(1 − M)²``, Jacobian rows ``∇M ∂S/∂ξ`` (3, N), residuals ``1 − M`` and ``M``
    for end points ``pts`` (2, N) in cells (base frame)."""
    px, py, th = pose_cell.tolist()
    c, s = math.cos(th), math.sin(th)
    rot = np.array([[c, -s], [s, c]])
    turned = rot @ pts  # (2, N): R(ψ) s_i
    m, gx, gy = interpolate_xy(prob, turned + np.array([[px], [py]]))
    rx, ry = turned
    # ∂S/∂ψ = (−s sx − c sy, c sx − s sy) = (−ry, rx)
    J = np.empty((3, len(m)))
    J[0] = gx
    J[1] = gy
    np.subtract(gy * rx, gx * ry, out=J[2])
    r = 1.0 - m
    return float(r @ r), J, r, m


def _solve(J: np.ndarray, r: np.ndarray, max_rotation_step: float,
           W: np.ndarray | None = None, prior_err: np.ndarray | None = None
           ) -> tuple[np.ndarray, np.ndarray]:
    """Gauss–Newton step ``H⁻¹ Jᵀr`` (eq. 12) with the rotation clamped; zero if H is singular.

    With a motion prior (weight ``W``, 3×3, and ``prior_err = ξ − ξ_prior``) the step is that of
    the MAP cost, ``(H + W) Δξ = Jᵀr − W (ξ − ξ_prior)``.
    """
    H = J @ J.T
    g = J @ r
    if W is not None:
        A = H + W
        g = g - W @ prior_err
    else:
        A = H
    if A[0, 0] == 0.0 or A[1, 1] == 0.0:
        return np.zeros(3), H
    try:
        delta = solve3(A, g)
    except np.linalg.LinAlgError:
        return np.zeros(3), H
    delta[2] = np.clip(delta[2], -max_rotation_step, max_rotation_step)
    return delta, H


def gauss_newton_step(prob: np.ndarray, pose_cell: np.ndarray, points_cell: np.ndarray,
                      max_rotation_step: float = 0.2
                      ) -> tuple[np.ndarray, np.ndarray, float]:
    """One plain step of eq. 12 on one grid (no step control).

    Parameters
    ----------
    prob : occupancy probabilities, shape (ny, nx).
    pose_cell : ``(x_cell, y_cell, θ)`` of the base in the grid.
    points_cell : scan end points in the base frame scaled to cells (m / cell size), shape (N, 2).
    max_rotation_step : clamp of the rotation step in rad.

    Returns
    -------
    (Δξ in (cell, cell, rad), H (3×3), mean M at the current pose). Δξ is zero when H is singular.
    """
    _, J, r, m = _linearise(prob, pose_cell, _cells(points_cell, 1.0))
    delta, H = _solve(J, r, max_rotation_step)
    return delta, H, float(m.mean()) if len(m) else 0.0


def sigma_information(prior_sigma: tuple[float, float] | None) -> np.ndarray | None:
    """Diagonal prior information diag(σ_xy⁻², σ_xy⁻², σ_θ⁻²) (1/m², 1/rad²); None when off."""
    if prior_sigma is None or prior_sigma[0] <= 0 or prior_sigma[1] <= 0:
        return None
    return np.diag([prior_sigma[0] ** -2, prior_sigma[0] ** -2, prior_sigma[1] ** -2])


def _prior_weight(level: GridLevel, prior_info: np.ndarray | None) -> np.ndarray | None:
    """Prior information (3×3, world units m and rad) in a level's cell units; None when off."""
    if prior_info is None:
        return None
    S = np.array([level.resolution, level.resolution, 1.0])
    return prior_info * S[:, None] * S[None, :]


def _prior_cost(W: np.ndarray | None, err: np.ndarray) -> float:
    return 0.0 if W is None else float(err @ W @ err)


def match_level(level: GridLevel, pose_world: np.ndarray, points_base: np.ndarray,
                steps: int, tol_cell: float = 0.01, tol_rad: float = 5e-4,
                max_rotation_step: float = 0.2, max_halvings: int = 3,
                prior_world: np.ndarray | None = None,
                prior_info: np.ndarray | None = None
                ) -> tuple[np.ndarray, np.ndarray, float, int, float]:
    """Gauss–Newton on one level with a backtracking step control.

    The bilinear map has kinks at cell borders; a wall of end points lying along one row of cells
    crosses such a kink all at once and the plain step of eq. 12 then jumps back and forth
    (a two-cycle that never reaches the minimum). So a step is accepted only if it lowers the
    cost, else it is halved up to ``max_halvings`` times; the evaluation at the accepted pose is
    reused for the next step, so an accepted step costs one interpolation of all beams.

    Optional motion prior (not in hector): with ``prior_world`` (x m, y m, θ rad) and its
    information ``prior_info`` Ω (3×3, 1/m², 1/(m·rad), 1/rad²) the cost is
    ``Σ(1 − M)² + (ξ − ξ_p)ᵀ Ω (ξ − ξ_p)`` and the step solves ``(H + Ω) Δξ = Jᵀr − Ω (ξ − ξ_p)``:
    the information form. Along an eigenvector of H with a small eigenvalue (a long corridor's
    axis, an open hall) the pose follows the prior; where the scan is informative, the scan.

    ``points_base`` are the end points in the base frame in m, shape (N, 2). Returns
    (pose_world, H, mean M, steps taken, final cost).
    """
    pose = level.pose_world_to_cell(pose_world)
    pts = _cells(points_base, level.resolution)
    W = _prior_weight(level, prior_info) if prior_world is not None else None
    prior = level.pose_world_to_cell(prior_world) if W is not None else None

    def prior_err(p: np.ndarray) -> np.ndarray | None:
        if prior is None:
            return None
        e = p - prior
        e[2] = wrap_angle(e[2])
        return e

    cost, J, r, m = _linearise(level.prob, pose, pts)
    pe = prior_err(pose)
    cost += _prior_cost(W, pe) if W is not None else 0.0
    H = np.zeros((3, 3))
    taken = 0
    for _ in range(steps):
        delta, H = _solve(J, r, max_rotation_step, W, pe)
        taken += 1
        accepted = False
        for _ in range(max_halvings + 1):
            trial = pose + delta
            c_new, J_new, r_new, m_new = _linearise(level.prob, trial, pts)
            pe_new = prior_err(trial)
            if W is not None:
                c_new += _prior_cost(W, pe_new)
            if c_new < cost:
                pose, cost, J, r, m, pe = trial, c_new, J_new, r_new, m_new, pe_new
                accepted = True
                break
            delta = 0.5 * delta
        if not accepted or (abs(delta[0]) < tol_cell and abs(delta[1]) < tol_cell
                            and abs(delta[2]) < tol_rad):
            break
    return level.pose_cell_to_world(pose), H, float(m.mean()) if len(m) else 0.0, taken, cost


def scan_cost(level: GridLevel, pose_world: np.ndarray, points_base: np.ndarray) -> float:
    """Σ(1 − M)² of the end points (base frame, m, (N, 2)) at ``pose_world`` on ``level``."""
    return _linearise(level.prob, level.pose_world_to_cell(pose_world),
                      _cells(points_base, level.resolution))[0]


def decision_cost(grid_map: MultiResolutionMap, pose_world: np.ndarray,
                  points_base: np.ndarray) -> float:
    """Σ(1 − M)² at ``pose_world`` summed over the coarse levels (all but the finest; the
    finest alone when there is one level): the rule between far-apart hypotheses
    (``recovery.py`` says why)."""
    levels = grid_map.levels[1:] or grid_map.levels
    return float(sum(scan_cost(level, pose_world, points_base) for level in levels))


def search_rotation(level: GridLevel, pose_world: np.ndarray, points_base: np.ndarray,
                    half_width: float, step: float, sigma_theta: float = 0.0) -> np.ndarray:
    """Best heading of ``pose_world`` among ``θ + k·step``, ``|k·step| ≤ half_width`` (rad).

    A brute-force pre-step, not in hector: Gauss–Newton only converges within about a cell of the
    coarsest level, which a fast turn with a poor odometry heading (a few degrees at 20 m
    ranges) exceeds. All candidate headings are scored at once by ``Σ(1 − M)²`` on ``level``
    (plus ``(Δθ / σ_θ)²`` when ``sigma_theta > 0``); the guess is kept unless another heading is
    strictly better.
    """
    if half_width <= 0 or step <= 0 or len(points_base) == 0:
        return np.asarray(pose_world, dtype=float).copy()
    k = int(half_width / step)
    offsets = step * np.concatenate(([0], np.arange(-k, k + 1)))
    pose = level.pose_world_to_cell(pose_world)
    th = pose[2] + offsets
    pts = points_base / level.resolution
    c, s = np.cos(th)[:, None], np.sin(th)[:, None]
    x = c * pts[:, 0] - s * pts[:, 1] + pose[0]
    y = s * pts[:, 0] + c * pts[:, 1] + pose[1]
    m, _, _ = interpolate(level.prob, x.ravel(), y.ravel())
    cost = ((1.0 - m.reshape(x.shape)) ** 2).sum(axis=1)
    if sigma_theta > 0:
        cost = cost + (offsets / sigma_theta) ** 2
    best = int(np.argmin(cost))
    out = np.asarray(pose_world, dtype=float).copy()
    out[2] += offsets[best]
    return out


def match(grid_map: MultiResolutionMap, pose_world: np.ndarray, points_base: np.ndarray,
          coarse_steps: int = 10, fine_steps: int = 10, search_half_width: float = 0.0,
          search_step: float = np.deg2rad(1.0),
          prior_sigma: tuple[float, float] | None = None,
          extra_starts: list[np.ndarray] | tuple = (),
          prior_info: np.ndarray | None = None, decide_all_levels: bool = False) -> MatchResult:
    """Match a scan against all levels, coarse to fine (hector ``MapRepMultiMap::matchData``).

    Parameters
    ----------
    grid_map : the multi-resolution map.
    pose_world : initial guess (x m, y m, θ rad) of the base in the map frame.
    points_base : scan end points in the base frame in m, shape (N, 2).
    coarse_steps, fine_steps : maximum Gauss–Newton steps per coarse level / on the finest level.
    search_half_width, search_step : optional heading search on the coarsest level before
        Gauss–Newton (rad; 0 = off, as in hector), see ``search_rotation``.
    prior_sigma : (σ_xy m, σ_θ rad) of a motion prior centred on ``pose_world`` (the guess);
        None = off (pure hector), see ``match_level``.
    prior_info : the prior's full information matrix Ω (3×3, m and rad) instead of
        ``prior_sigma`` (e.g. the inverse of an odometry covariance).
    extra_starts : further initial guesses (e.g. the last pose when ``pose_world`` comes from
        odometry that may have glitched).
    decide_all_levels : decide between the hypotheses by ``decision_cost`` (Σ(1 − M)² over the
        coarse levels) instead of the finest level's cost (for hypotheses far apart:
        ``recovery.py`` says why).

    Every start is refined coarse to fine; with the heading search on, so is the best coarse
    heading around it. The hypothesis with the lowest final cost on the finest level wins, so an
    extra hypothesis only replaces the plain match where the scan fits it better.
    """
    pose = np.asarray(pose_world, dtype=float).copy()
    if len(points_base) == 0:
        return MatchResult(pose, np.zeros((3, 3)), 0.0, 0)
    if prior_info is None:
        prior_info = sigma_information(prior_sigma)
    prior = pose.copy() if prior_info is not None else None
    sigma_theta = float(prior_info[2, 2]) ** -0.5 if prior_info is not None and \
        prior_info[2, 2] > 0 else 0.0
    best = None
    total = 0
    for start in (pose, *[np.asarray(s, dtype=float) for s in extra_starts]):
        hyps = [start]
        if search_half_width > 0:
            turned = search_rotation(grid_map.levels[-1], start, points_base,
                                     search_half_width, search_step, sigma_theta)
            if turned[2] != start[2]:
                hyps.append(turned)
        for h in hyps:
            res = coarse_to_fine(grid_map, h, points_base, coarse_steps, fine_steps, prior,
                                 prior_info)
            total += res[3]
            if decide_all_levels:
                res = (*res[:4], decision_cost(grid_map, res[0], points_base))
            if best is None or res[4] < best[4]:
                best = res
    out, H, score, _, _ = best
    out[2] = wrap_angle(out[2])
    return MatchResult(out, H, score, total)


def coarse_to_fine(grid_map: MultiResolutionMap, pose: np.ndarray, points_base: np.ndarray,
                   coarse_steps: int, fine_steps: int, prior: np.ndarray | None = None,
                   prior_info: np.ndarray | None = None, first_level: int | None = None):
    """Levels ``first_level`` (default the coarsest) to the finest; returns
    (pose_world, H, score, steps, final cost) of the finest level."""
    H = np.zeros((3, 3))
    score = 0.0
    total = 0
    cost = 0.0
    top = len(grid_map.levels) - 1 if first_level is None else first_level
    for i in range(top, -1, -1):
        steps = fine_steps if i == 0 else coarse_steps
        pose, H, score, taken, cost = match_level(grid_map.levels[i], pose, points_base, steps,
                                                  prior_world=prior, prior_info=prior_info)
        total += taken
    return pose, H, score, total, cost
