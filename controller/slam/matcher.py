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
(hector ``MapRepMultiMap::matchData``: 1 + 3 steps on coarse levels, 1 + 5 on the finest), and the
rotation step is clamped to ±0.2 rad as in hector's ``ScanMatcher``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .grid import GridLevel, MultiResolutionMap
from .interp import interpolate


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


def _linearise(prob: np.ndarray, pose_cell: np.ndarray, points_cell: np.ndarray
               ) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """Cost ``Σ(1 − M)²``, Jacobian rows ``∇M ∂S/∂ξ`` (3, N), residuals ``1 − M`` and ``M``."""
    c, s = np.cos(pose_cell[2]), np.sin(pose_cell[2])
    sx = points_cell[:, 0]
    sy = points_cell[:, 1]
    rx = c * sx - s * sy
    ry = s * sx + c * sy
    m, gx, gy = interpolate(prob, rx + pose_cell[0], ry + pose_cell[1])
    # ∂S/∂ψ = (−s sx − c sy, c sx − s sy) = (−ry, rx)
    J = np.stack((gx, gy, gy * rx - gx * ry))
    r = 1.0 - m
    return float(r @ r), J, r, m


def _solve(J: np.ndarray, r: np.ndarray, max_rotation_step: float
           ) -> tuple[np.ndarray, np.ndarray]:
    """Gauss–Newton step ``H⁻¹ Jᵀr`` (eq. 12) with the rotation clamped; zero if H is singular."""
    H = J @ J.T
    if H[0, 0] == 0.0 or H[1, 1] == 0.0:
        return np.zeros(3), H
    try:
        delta = np.linalg.solve(H, J @ r)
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
    _, J, r, m = _linearise(prob, pose_cell, points_cell)
    delta, H = _solve(J, r, max_rotation_step)
    return delta, H, float(m.mean()) if len(m) else 0.0


def match_level(level: GridLevel, pose_world: np.ndarray, points_base: np.ndarray,
                steps: int, tol_cell: float = 0.01, tol_rad: float = 5e-4,
                max_rotation_step: float = 0.2, max_halvings: int = 3
                ) -> tuple[np.ndarray, np.ndarray, float, int]:
    """Gauss–Newton on one level with a backtracking step control.

    The bilinear map has kinks at cell borders; a wall of end points lying along one row of cells
    crosses such a kink all at once and the plain step of eq. 12 then jumps back and forth
    (a two-cycle that never reaches the minimum). So a step is accepted only if it lowers
    ``Σ(1 − M)²``, else it is halved up to ``max_halvings`` times; the evaluation at the accepted
    pose is reused for the next step, so an accepted step costs one interpolation of all beams.

    ``points_base`` are the end points in the base frame in m, shape (N, 2). Returns
    (pose_world, H, mean M, steps taken).
    """
    pose = level.pose_world_to_cell(pose_world)
    pts = points_base / level.resolution
    cost, J, r, m = _linearise(level.prob, pose, pts)
    H = np.zeros((3, 3))
    taken = 0
    for _ in range(steps):
        delta, H = _solve(J, r, max_rotation_step)
        taken += 1
        accepted = False
        for _ in range(max_halvings + 1):
            trial = pose + delta
            c_new, J_new, r_new, m_new = _linearise(level.prob, trial, pts)
            if c_new < cost:
                pose, cost, J, r, m = trial, c_new, J_new, r_new, m_new
                accepted = True
                break
            delta = 0.5 * delta
        if not accepted or (abs(delta[0]) < tol_cell and abs(delta[1]) < tol_cell
                            and abs(delta[2]) < tol_rad):
            break
    return level.pose_cell_to_world(pose), H, float(m.mean()) if len(m) else 0.0, taken


def search_rotation(level: GridLevel, pose_world: np.ndarray, points_base: np.ndarray,
                    half_width: float, step: float) -> np.ndarray:
    """Best heading of ``pose_world`` among ``θ + k·step``, ``|k·step| ≤ half_width`` (rad).

    A brute-force pre-step, not in hector: Gauss–Newton only converges within about a cell of the
    coarsest level, which a fast turn with a poor odometry heading (a few degrees at 20 m
    ranges) exceeds. All candidate headings are scored at once by ``Σ(1 − M)²`` on ``level``; the
    guess itself is kept unless another heading is strictly better.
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
    best = int(np.argmin(cost))
    out = np.asarray(pose_world, dtype=float).copy()
    out[2] += offsets[best]
    return out


def match(grid_map: MultiResolutionMap, pose_world: np.ndarray, points_base: np.ndarray,
          coarse_steps: int = 10, fine_steps: int = 10, search_half_width: float = 0.0,
          search_step: float = np.deg2rad(1.0)) -> MatchResult:
    """Match a scan against all levels, coarse to fine (hector ``MapRepMultiMap::matchData``).

    Parameters
    ----------
    grid_map : the multi-resolution map.
    pose_world : initial guess (x m, y m, θ rad) of the base in the map frame.
    points_base : scan end points in the base frame in m, shape (N, 2).
    coarse_steps, fine_steps : maximum Gauss–Newton steps per coarse level / on the finest level.
    search_half_width, search_step : optional heading search on the coarsest level before
        Gauss–Newton (rad; 0 = off, as in hector), see ``search_rotation``.
    """
    pose = np.asarray(pose_world, dtype=float).copy()
    if len(points_base) == 0:
        return MatchResult(pose, np.zeros((3, 3)), 0.0, 0)
    pose = search_rotation(grid_map.levels[-1], pose, points_base, search_half_width,
                           search_step)
    H = np.zeros((3, 3))
    score = 0.0
    total = 0
    for i in range(len(grid_map.levels) - 1, -1, -1):
        steps = fine_steps if i == 0 else coarse_steps
        pose, H, score, taken = match_level(grid_map.levels[i], pose, points_base, steps)
        total += taken
    pose[2] = (pose[2] + np.pi) % (2 * np.pi) - np.pi
    return MatchResult(pose, H, score, total)
