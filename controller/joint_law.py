"""Joint law (paper eq. 3) and joint limits.

.. math::

    u = \\tilde B_σ^\\dagger \\tilde A_σ \\dot w_d + (I - \\tilde B_σ^\\dagger \\tilde B_σ)\\, α η \\quad (3)

B̃_σ stacks rows of the square lower-triangular B (diagonal −l), so it has full row rank and
B̃⁺ = B̃ᵀ(B̃B̃ᵀ)⁻¹. In the batched form a lifted link's row of B is zero; adding 1 on the
diagonal of B B ᵀ for those rows keeps the solve regular and leaves the result unchanged:

    u = α η + Bᵀ G⁻¹ (A ẇ_d − α B η),  G = B Bᵀ + diag(lifted).
"""

from __future__ import annotations

import numpy as np

from .status import Status


def joint_velocity(A: np.ndarray, B: np.ndarray, grounded: np.ndarray, w_dot_d: np.ndarray,
                   eta: np.ndarray, alpha: float) -> np.ndarray:
    """u (..., n−1) (rad/s) of eq. (3) for rows A (..., n−1, 3), B (..., n−1, n−1) of all
    wheeled links, masked by ``grounded`` (..., n−1); ẇ_d (..., 3), η (..., n−1)."""
    g = grounded.astype(float)[..., None]
    Bm = B * g
    G = Bm @ np.swapaxes(Bm, -1, -2) + np.eye(B.shape[-1]) * (1.0 - g)
    rhs = g * (A @ w_dot_d[..., None]) - alpha * (Bm @ eta[..., None])
    y = np.linalg.solve(G, rhs)
    return alpha * eta + (np.swapaxes(Bm, -1, -2) @ y)[..., 0]


HELD_RESIDUAL = 1e-9
"""Largest wheel-constraint residual |Ã ẇ_d − B̃ u| (m/s) a solution with held joints may
leave; above it the held joints cannot carry the head's motion and the scaled law is kept."""


def joint_velocity_held(A: np.ndarray, B: np.ndarray, grounded: np.ndarray,
                        w_dot_d: np.ndarray, eta: np.ndarray, alpha: float,
                        held: np.ndarray) -> np.ndarray | None:
    """Eq. (3) with the joints ``held`` (n−1,) bool fixed (u_k = 0): the head's motion and the
    redundancy are carried by the other joints, or None when they cannot carry it.

    A held joint's column of B̃ and its entry of η are removed, so the law is solved for the
    free joints only; the wheels' constraints Ã ẇ_d = B̃ u still hold exactly when the free
    columns keep B̃'s row rank (checked on the residual, :data:`HELD_RESIDUAL`). This is the
    saturation-in-the-null-space idea of Flacco, De Luca and Khatib (IEEE T-RO 31(3), 2015)
    applied to the one hard bound the law meets, the yaw angle limit: a joint that would pass
    its limit is held there instead of the whole command being scaled to zero. For one mode:
    A (n−1, 3), B (n−1, n−1), grounded (n−1,), ẇ_d (3,), η (n−1,).
    """
    u, ok = joint_velocity_held_batch(A[None], B[None], np.asarray(grounded)[None],
                                      np.asarray(w_dot_d)[None], np.asarray(eta)[None], alpha,
                                      np.asarray(held)[None])
    return u[0] if ok[0] else None


def joint_velocity_held_batch(A: np.ndarray, B: np.ndarray, grounded: np.ndarray,
                              w_dot_d: np.ndarray, eta: np.ndarray, alpha: float,
                              held: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`joint_velocity_held` for M candidates at once (the mode selection's prediction):
    A (M, n−1, 3), B (M, n−1, n−1), grounded and held (M, n−1), ẇ_d (M, 3), η (M, n−1).
    Returns u (M, n−1) (rad/s) and ok (M,): False where the free joints cannot carry the
    head's motion (a grounded wheel's row has only held joints, or the residual is above
    :data:`HELD_RESIDUAL`)."""
    free = ~np.asarray(held, dtype=bool)
    g = np.asarray(grounded, dtype=bool)
    Bh = np.where(free[:, None, :], B, 0.0)
    eta_f = np.where(free, eta, 0.0)
    M = len(A)
    u, ok = np.zeros((M, B.shape[-1])), np.ones(M, dtype=bool)
    try:
        u = joint_velocity(A, Bh, g, w_dot_d, eta_f, alpha)
    except np.linalg.LinAlgError:  # one singular system fails the batch: solve one by one
        for k in range(M):
            try:
                u[k] = joint_velocity(A[k], Bh[k], g[k], w_dot_d[k], eta_f[k], alpha)
            except np.linalg.LinAlgError:  # a grounded wheel's row has only held joints
                ok[k] = False
    residual = np.where(g, (A @ w_dot_d[..., None])[..., 0] - (Bh @ u[..., None])[..., 0], 0.0)
    ok &= np.all(np.isfinite(u), axis=1) & (np.max(np.abs(residual), axis=1) <= HELD_RESIDUAL)
    return u, ok


def joint_velocity_pinv(A_tilde: np.ndarray, B_tilde: np.ndarray, w_dot_d: np.ndarray,
                        eta: np.ndarray, alpha: float) -> np.ndarray:
    """Reference form of eq. (3) with an explicit pseudo-inverse, for one mode (tests)."""
    B_pinv = np.linalg.pinv(B_tilde)
    N = np.eye(B_tilde.shape[1]) - B_pinv @ B_tilde
    return B_pinv @ A_tilde @ w_dot_d + N @ (alpha * eta)


def apply_limits(u: np.ndarray, phi: np.ndarray, dt: float, yaw_limit: float,
                 yaw_speed_limit: float) -> tuple[np.ndarray, Status, list[int]]:
    """Clamp the joint command, scaling the whole vector so the wheels' constraints still hold.

    Per-joint clipping would break Ã ẇ = B̃ u (the grounded wheels would slip); a common
    scale s ∈ [0, 1] keeps the shape of the motion and slows it. Returns (u·s, status,
    joints that set the limit, numbered 1..n−1).

    Parameters
    ----------
    u : (n−1,) commanded yaw velocities (rad/s)
    phi : (n−1,) current yaw angles (rad)
    dt : control period (s) over which the angle limit must hold
    yaw_limit : |φ_i| limit (rad); yaw_speed_limit : |u_i| limit (rad/s)
    """
    if not np.all(np.isfinite(u)):
        return np.zeros_like(u), Status.BAD_INPUT, []
    scale, status, joints = 1.0, Status.OK, []
    peak = np.max(np.abs(u)) if len(u) else 0.0
    if peak > yaw_speed_limit:
        scale = yaw_speed_limit / peak
        status = Status.JOINT_SPEED_LIMIT
        joints = [int(i) + 1 for i in np.flatnonzero(np.abs(u) >= peak * (1 - 1e-12))]
    # Room left before each joint reaches its limit, in the direction it is moving.
    room = np.where(u > 0, yaw_limit - phi, yaw_limit + phi)
    room = np.maximum(room, 0.0)
    step = np.abs(u) * scale * dt
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(step > room, room / step, 1.0)
    if np.any(ratio < 1.0):
        k = int(np.argmin(ratio))
        scale *= float(ratio[k])
        status, joints = Status.JOINT_ANGLE_LIMIT, [k + 1]
    return u * scale, status, joints
