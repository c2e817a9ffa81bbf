"""The scan-matched trajectory tested against the motion prior over a window (docs/slam.md,
"Moving obstacles").

The fusion (``SlamProcessor._fuse``) weighs one scan against one increment of the prior; a
bias in the scans that is small at every scan (a box's face moving at 2 cm/s, seen far ahead
through a gap in the one wall in view) passes that test every time and turns the estimate
by 0.08 rad in 10 s (generated field moving-102). Over a window of ``window`` s the same bias
is many standard deviations of the prior's compounded increment, while an unbiased match
stays within a few (shipped field A: the largest d² over 30 s is 3.2 for a 4 s window; on
moving-102 the median is 14).

:class:`OdometryWindow` keeps, per scan, the committed pose x_k and the prior's increments
compounded into P_k with covariance Σ_k (first order, :func:`controller.odometry.compound_cov`),
and compares the scans' relative motion over the window, Δ_scan = x_j⁻¹ ⊕ x_k, with the
prior's, Δ_prior = P_j⁻¹ ⊕ P_k: e = Δ_prior⁻¹ ⊕ Δ_scan, d² = eᵀ Σ_W⁻¹ e. Above ``chi2`` (χ²
with 3 degrees of freedom) the scans disagree with the prior over the window, and the pose
the prior gives, x_j ⊕ Δ_prior, is the consistent one.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from ..kinematics import wrap_angle
from ..odometry import compound_cov
from .se2 import compose, relative


class OdometryWindow:
    """See the module docstring.

    Parameters
    ----------
    window : s of scans the test spans
    chi2 : the d² above which the scans and the prior disagree (16.27: χ²₃ at 0.999)

    P_k and Σ_k are compounded from a base scan, so a test costs the same whatever the
    window: the increment from scan j to k is P_j⁻¹ ⊕ P_k, and its covariance in frame j, to
    first order, R_jᵀ (Σ_k − J Σ_j Jᵀ) R_j with J = ∂(P_j ⊕ Δ)/∂P_j (:func:`_relative`). Σ_k
    grows with the distance from the base, but the difference keeps its digits: after 2 h of
    straight driving at 0.05 m/s the d² differs from a fresh window's by 1e-6 of itself.
    """

    def __init__(self, window: float, chi2: float = 16.27):
        self.window, self.chi2 = float(window), float(chi2)
        self._scans: deque[tuple[float, np.ndarray, np.ndarray, np.ndarray]] = deque()
        """(t, committed pose, P_k, Σ_k) per scan of the window."""
        self.n_failed = 0
        """Scans whose pose the test replaced."""
        self.last_d2: float | None = None

    def reset(self) -> None:
        """Forget the window (a scan without a trusted prior)."""
        self._scans.clear()

    def test(self, t: float, pose: np.ndarray, delta: np.ndarray | None,
             cov: np.ndarray | None) -> np.ndarray | None:
        """The scan at ``t`` (s) matched at ``pose`` (3,) with the prior's increment ``delta``
        (3,) and covariance ``cov`` (3, 3) since the previous scan (None: no prior). Returns
        the prior's pose when the window fails the test, else None; either way the scan joins
        the window with the pose it is committed at."""
        scans = self._scans
        self.last_d2 = None
        if delta is None or cov is None or not (np.all(np.isfinite(delta))
                                                and np.all(np.isfinite(cov))):
            scans.clear()  # no prior, or a broken one: nothing to test against
            return None
        if not scans:
            scans.append((t, np.asarray(pose, float).copy(), np.zeros(3), np.zeros((3, 3))))
            return None
        _, _, p_prev, c_prev = scans[-1]
        p_k = compose(p_prev, np.asarray(delta, float))
        c_k = compound_cov(p_prev, c_prev, np.asarray(delta, float), np.asarray(cov, float))
        while len(scans) > 1 and scans[1][0] <= t - self.window:
            scans.popleft()
        t_j, x_j, p_j, c_j = scans[0]
        out = None
        if t - t_j >= 0.9 * self.window:
            d, c_rel = _relative(p_j, c_j, p_k, c_k)
            e = relative(d, relative(x_j, pose))
            e[2] = wrap_angle(e[2])
            self.last_d2 = float(e @ np.linalg.solve(c_rel + 1e-12 * np.eye(3), e))
            if self.last_d2 > self.chi2:
                out = compose(x_j, d)
                self.n_failed += 1
        scans.append((t, np.asarray(pose if out is None else out, float).copy(), p_k, c_k))
        return out


def _relative(p_j: np.ndarray, c_j: np.ndarray, p_k: np.ndarray,
              c_k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The increment P_j⁻¹ ⊕ P_k of two compounded poses and its covariance in frame j, to
    first order: R_jᵀ (Σ_k − J Σ_j Jᵀ) R_j, J = ∂(P_j ⊕ Δ)/∂P_j (exact for the first-order
    compounding of independent increments)."""
    dx, dy = p_k[0] - p_j[0], p_k[1] - p_j[1]
    jac = np.array([[1.0, 0.0, -dy], [0.0, 1.0, dx], [0.0, 0.0, 1.0]])
    c, s = np.cos(p_j[2]), np.sin(p_j[2])
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return relative(p_j, p_k), rot.T @ (c_k - jac @ c_j @ jac.T) @ rot
