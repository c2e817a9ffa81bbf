"""Cost function V = a_s V_s + a_l V_l + a_o V_o (paper eqs. 9–11) and its gradient η = ∂V/∂φ.

.. math::

    V_o = \\sum_{i=2}^{n} f(d_i),\\quad f(x) = (x-d_0)^2 \\text{ for } x < d_0,\\ 0 \\text{ otherwise} \\quad (9)

    V_s = 1/\\det(\\tilde A_σ^T \\tilde A_σ),\\quad V_l = \\sum_{i=1}^{n-1} φ_i^4 \\quad (10)

    V = a_s V_s + a_l V_l + a_o V_o \\quad (11)

Everything is vectorised over a leading batch axis (candidate modes); a mode enters as a
``grounded`` mask over the wheeled links 2..n (see :mod:`controller.model`). The gradient
is analytic, with w = [x_1, y_1, θ_1] held fixed, as eq. (3) needs it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .kinematics import link_angles, link_centers
from .model import constraint_rows
from .obstacles import ObstacleIndex
from .params import ControllerParams


@dataclass
class CostTerms:
    """V and its terms for a batch (all arrays of the batch shape), plus the data behind them."""

    V: np.ndarray
    V_s: np.ndarray
    V_l: np.ndarray
    V_o: np.ndarray
    det: np.ndarray
    """det(ÃᵀÃ) (m²): near zero means a singular shape (rank loss)."""
    d: np.ndarray
    """(…, n) distances d_i from link centers to the nearest obstacle point (m); inf if none
    within the query radius; d_1 included for display though V_o skips it."""
    eta: np.ndarray | None = None
    """(…, n−1) gradient ∂V/∂φ, when asked for."""


def _det3(M: np.ndarray) -> np.ndarray:
    """Determinant of (..., 3, 3) matrices by the explicit formula (faster than LAPACK here)."""
    return (M[..., 0, 0] * (M[..., 1, 1] * M[..., 2, 2] - M[..., 1, 2] * M[..., 2, 1])
            - M[..., 0, 1] * (M[..., 1, 0] * M[..., 2, 2] - M[..., 1, 2] * M[..., 2, 0])
            + M[..., 0, 2] * (M[..., 1, 0] * M[..., 2, 1] - M[..., 1, 1] * M[..., 2, 0]))


def _adj3(M: np.ndarray) -> np.ndarray:
    """Adjugate of symmetric (..., 3, 3) matrices: M⁻¹ = adj(M) / det(M)."""
    a, b, c = M[..., 0, 0], M[..., 0, 1], M[..., 0, 2]
    d, e, f = M[..., 1, 1], M[..., 1, 2], M[..., 2, 2]
    adj = np.empty_like(M)
    adj[..., 0, 0] = d * f - e * e
    adj[..., 0, 1] = adj[..., 1, 0] = c * e - b * f
    adj[..., 0, 2] = adj[..., 2, 0] = b * e - c * d
    adj[..., 1, 1] = a * f - c * c
    adj[..., 1, 2] = adj[..., 2, 1] = b * c - a * e
    adj[..., 2, 2] = a * d - b * b
    return adj


def f_obstacle(d: np.ndarray, d0: float) -> np.ndarray:
    """f(x) of eq. (9): (x − d_0)² below d_0, else 0."""
    return np.where(d < d0, (d - d0) ** 2, 0.0)


def evaluate(q: np.ndarray, grounded: np.ndarray, obstacles: ObstacleIndex,
             params: ControllerParams, l: float, gradient: bool = True,
             theta: np.ndarray | None = None, centers: np.ndarray | None = None,
             rows: tuple[np.ndarray, np.ndarray] | None = None,
             d_query: float | None = None) -> CostTerms:
    """V and (optionally) η = ∂V/∂φ for configurations q (..., n+2) and masks (..., n−1).

    Parameters
    ----------
    q : (..., n+2) configurations
    grounded : (..., n−1) bool, True where wheeled link i = 2..n is grounded
    obstacles : obstacle points (map frame)
    params : weights a_s, a_l, a_o and d_0 (m)
    l : half link length (m)
    theta, centers, rows : precomputed link angles, centers and (A, B) rows, to share work
    d_query : radius (m) of the nearest-point search; default d_0 (beyond it f = 0 anyway)
    """
    q = np.asarray(q, dtype=float)
    theta = link_angles(q) if theta is None else theta
    p = link_centers(q, l, theta) if centers is None else centers
    if rows is None or (gradient and len(rows) < 3):
        rows = constraint_rows(theta, l, gradients=gradient)
    A = rows[0]
    g = grounded.astype(float)

    # V_s (eq. 10): M = ÃᵀÃ = Σ over grounded rows of a_iᵀ a_i.
    Ag = A * g[..., None]
    M = np.einsum("...ri,...rj->...ij", Ag, A)
    det = _det3(M)
    with np.errstate(divide="ignore"):
        V_s = np.where(det > 0, 1.0 / det, np.inf)

    # V_l (eq. 10)
    phi = q[..., 3:]
    V_l = np.sum(phi**4, axis=-1)

    # V_o (eq. 9): links 2..n only.
    radius = params.d0 if d_query is None else max(d_query, params.d0)
    d, o = obstacles.nearest(p, max_distance=radius)
    V_o = np.sum(f_obstacle(d[..., 1:], params.d0), axis=-1)

    V = params.a_s * V_s + params.a_l * V_l + params.a_o * V_o
    terms = CostTerms(V=V, V_s=V_s, V_l=V_l, V_o=V_o, det=det, d=d)
    if gradient:
        terms.eta = (params.a_s * _grad_Vs(rows[2], Ag, M, det, V_s)
                     + params.a_l * 4.0 * phi**3
                     + params.a_o * _grad_Vo(theta, p, d, o, params.d0, l))
    return terms


def _grad_Vs(dA, Ag, M, det, V_s):
    """∂V_s/∂φ_k = −V_s tr(M⁻¹ ∂M/∂φ_k) = −2 V_s Σ_i g_i (a_i M⁻¹) · ∂a_i/∂φ_k."""
    with np.errstate(divide="ignore", invalid="ignore"):
        Minv = _adj3(M) / det[..., None, None]
    Z = np.einsum("...ri,...ij->...rj", Ag, Minv)  # g_i a_i M⁻¹, (..., n−1, 3)
    tr = np.einsum("...rj,...rjk->...k", Z, dA)
    with np.errstate(invalid="ignore", over="ignore"):
        grad = -2.0 * V_s[..., None] * tr
    return np.where(np.isfinite(grad), grad, 0.0)


def _grad_Vo(theta, p, d, o, d0, l):
    """∂V_o/∂φ_k = Σ_{i ≥ k+1} f'(d_i) (p_i − o_i)/d_i · ∂p_i/∂φ_k, with
    ∂p_i/∂φ_k = 2l Σ_{m=k+1}^{i} e⊥_m − l e⊥_i (e⊥ = (−sin θ, cos θ)), summed in O(n)."""
    active = d < d0
    active[..., 0] = False  # f(d_1) is not in V_o
    with np.errstate(invalid="ignore", divide="ignore"):
        unit = (p - o) / d[..., None]
    G = np.where(active[..., None], 2.0 * (d - d0)[..., None] * unit, 0.0)  # (..., n, 2)
    G = np.where(np.isfinite(G), G, 0.0)
    e_perp = np.stack([-np.sin(theta), np.cos(theta)], axis=-1)
    R = np.cumsum(G[..., ::-1, :], axis=-2)[..., ::-1, :]  # R_m = Σ_{i ≥ m} G_i
    h = 2.0 * l * np.sum(e_perp * R, axis=-1) - l * np.sum(G * e_perp, axis=-1)  # (..., n)
    eta = np.cumsum(h[..., ::-1], axis=-1)[..., ::-1]  # Σ_{m ≥ k+1} h_m at index k+1
    return eta[..., 1:]
