"""Pose extrapolation between scans when there is no motion prior (docs/slam.md, "Gaps").

One job: from the last matched poses and their scan times, predict the pose at the next scan's
time with a constant body-frame velocity, and bound how far the truth can be from that
prediction. The idea is Cartographer's ``PoseExtrapolator`` (Hess et al., ICRA 2016): the
velocity is estimated from the poses the matcher produced, not from a sensor; our own code.

* **Velocity.** The body twist of the SE(2) motion between the last two poses (``se2``'s
  logarithm), per scan period, applied for the periods since the last pose (the exponential:
  the same arc, longer or shorter). A laser scans at a fixed period; the log's times jitter
  around it (MIT CSAIL: 0.207–0.222 s for 0.210 s), so a gap is counted in whole periods,
  n = max(1, round(dt / T)), T the median of the recent time steps. With no scans missing the
  guess is the last motion repeated exactly; after k missing scans it is (k + 1) times that
  motion along the arc. Without usable times (timestamps 0 or not increasing) n = 1.
* **Window.** With bounded acceleration ``a`` (m/s²) and angular acceleration ``α`` (rad/s²)
  the truth after dt s lies within ½·a·dt² (m) and ½·α·dt² (rad) of the constant-velocity
  prediction; the window is that, capped (``window``). At a dense scan rate it is a few
  centimetres and the plain Gauss–Newton match covers it; over a gap it grows quadratically
  and the correlative search has to cover it (``processor``, ``recovery.gap_search``).
* **Prior.** Within the window the truth is not equally likely everywhere: the prediction is
  the mean of a constant-velocity model driven by continuous white-noise acceleration of power
  spectral density q (Bar-Shalom, Li, Kirubarajan, "Estimation with Applications to Tracking
  and Navigation", 2001, §6.2.2), whose position (and heading) variance after dt s is
  q·dt³/3. ``covariance`` is that, diag(q_xy, q_xy, q_θ)·dt³/3 (m², rad²): the gap search
  weighs its candidates against it, so a look-alike far from the prediction (a corridor seen
  turned 180°) needs more evidence than one near it (``recovery.gap_search``).

Poses are (x m, y m, θ rad) of the base in the map frame; times are the scans' own, in s.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

from .se2 import compose, motion_twist, relative, twist_motion


@dataclass(frozen=True)
class Prediction:
    """The extrapolated pose at a scan time and its search window.

    pose_world : (3,) predicted pose (x m, y m, θ rad) of the base in the map frame.
    dt : s since the last matched pose (0 without usable times).
    window_xy, window_theta : half widths (m, rad) within which the truth is expected.
    covariance : (3, 3) covariance of the prediction (m², rad², map frame), None when the
        extrapolator has no noise densities (``accel_psd``, ``angular_accel_psd`` zero).
    """

    pose_world: np.ndarray
    dt: float
    window_xy: float
    window_theta: float
    covariance: np.ndarray | None = None


@dataclass
class PoseExtrapolator:
    """Constant-velocity extrapolation from the last two matched poses (module docstring).

    accel, angular_accel : the platform's acceleration bounds (m/s², rad/s²) setting the window.
    max_window_xy, max_window_theta : caps of the window (m, rad; θ at most π).
    accel_psd, angular_accel_psd : q_xy (m²/s³, each of x and y) and q_θ (rad²/s³), the power
        spectral densities of the white-noise acceleration around constant velocity: the
        prediction's covariance (0 = none).
    period_samples : time steps whose median is the scan period T.
    """

    accel: float = 2.0
    angular_accel: float = 6.0
    max_window_xy: float = 2.0
    max_window_theta: float = np.pi
    period_samples: int = 15
    accel_psd: float = 0.0
    angular_accel_psd: float = 0.0
    _poses: list = field(default_factory=list, init=False, repr=False)
    _steps: deque = field(default_factory=deque, init=False, repr=False)

    def add(self, t: float, pose_world: np.ndarray) -> None:
        """Record the matched pose of the scan at time ``t`` (s); the last two are kept."""
        if self._poses and t > self._poses[-1][0]:
            self._steps.append(t - self._poses[-1][0])
            while len(self._steps) > self.period_samples:
                self._steps.popleft()
        self._poses = [*self._poses[-1:], (float(t), np.asarray(pose_world, float).copy())]

    @property
    def ready(self) -> bool:
        """Two poses recorded: a velocity can be estimated."""
        return len(self._poses) == 2

    def periods(self, dt: float) -> int:
        """Whole scan periods in a time step of ``dt`` s (1 without a period or a positive dt)."""
        if dt <= 0 or not self._steps:
            return 1
        return max(1, int(round(dt / float(np.median(self._steps)))))

    def predict(self, t: float) -> Prediction:
        """The pose at scan time ``t`` (s) and its window; needs ``ready``."""
        (t0, p0), (t1, p1) = self._poses
        delta = relative(p0, p1)
        n_prev, n = self.periods(t1 - t0), self.periods(t - t1)
        if n != n_prev:
            delta = twist_motion(motion_twist(delta) * (n / n_prev))
        dt = max(t - t1, 0.0)
        return Prediction(compose(p1, delta), dt, *self.window(dt), self.covariance(dt))

    def covariance(self, dt: float) -> np.ndarray | None:
        """diag(q_xy, q_xy, q_θ)·dt³/3 (m², rad²): the constant-velocity prediction's spread
        after ``dt`` s under white-noise acceleration (module docstring); None without q."""
        if self.accel_psd <= 0 or self.angular_accel_psd <= 0 or dt <= 0:
            return None
        return np.diag([self.accel_psd, self.accel_psd, self.angular_accel_psd]) * dt ** 3 / 3.0

    def window(self, dt: float) -> tuple[float, float]:
        """Half widths (m, rad) of where the truth can be after ``dt`` s: ½·a·dt², ½·α·dt²."""
        xy = min(0.5 * self.accel * dt * dt, self.max_window_xy)
        th = min(0.5 * self.angular_accel * dt * dt, self.max_window_theta, np.pi)
        return xy, th
