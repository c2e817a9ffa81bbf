"""Pose extrapolation between scans when there is no motion prior (docs/slam.md, "Gaps").

One job: from the last matched poses and their scan times, predict the pose at the next scan's
time with a constant body-frame velocity, and bound how far the truth can be from that
prediction. The idea is Cartographer's ``PoseExtrapolator`` (Hess et al., ICRA 2016): the
velocity is estimated from the poses the matcher produced, not from a sensor; our own code.

* **Velocity.** The body-frame twist (v_x, v_y, ω) of the SE(2) motion between the last two
  poses, divided by their time difference: a constant twist over dt is the motion
  ``exp(dt · twist)`` (``twist_motion``), the same arc the robot drove, scaled to the new gap.
  Without usable times (a scan time not after the last, or timestamps all 0) the last motion
  is repeated as it was (the old constant-velocity guess).
* **Window.** With a bounded acceleration ``a`` (m/s²) and angular acceleration ``α`` (rad/s²)
  the truth after dt lies within ½·a·dt² (m) and ½·α·dt² (rad) of the constant-velocity
  prediction; the window is that, floored and capped (``window``). At a dense scan rate the
  window is a few centimetres and the plain Gauss–Newton match covers it; over a gap it grows
  quadratically and the correlative search has to cover it (``processor``).

Poses are (x m, y m, θ rad) of the base in the map frame; times are the scans' own, in s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .se2 import compose, motion_twist, relative, twist_motion


@dataclass(frozen=True)
class Prediction:
    """The extrapolated pose at a scan time and its search window.

    pose_world : (3,) predicted pose (x m, y m, θ rad) of the base in the map frame.
    dt : s since the last matched pose (0 without usable times).
    window_xy, window_theta : half widths (m, rad) within which the truth is expected.
    """

    pose_world: np.ndarray
    dt: float
    window_xy: float
    window_theta: float


@dataclass
class PoseExtrapolator:
    """Constant-velocity extrapolation from the last two matched poses (module docstring).

    accel, angular_accel : the platform's acceleration bounds (m/s², rad/s²) setting the window.
    min_window_xy, min_window_theta : the window's floor (m, rad).
    max_window_xy, max_window_theta : its cap (m, rad; θ at most π).
    """

    accel: float = 2.0
    angular_accel: float = 8.0
    min_window_xy: float = 0.0
    min_window_theta: float = 0.0
    max_window_xy: float = 2.0
    max_window_theta: float = np.pi

    def __post_init__(self) -> None:
        self._poses: list[tuple[float, np.ndarray]] = []

    def add(self, t: float, pose_world: np.ndarray) -> None:
        """Record a matched pose at scan time ``t`` (s); only the last two are kept."""
        self._poses = [*self._poses[-1:], (float(t), np.asarray(pose_world, float).copy())]

    @property
    def ready(self) -> bool:
        """Two poses recorded: a velocity can be estimated."""
        return len(self._poses) == 2

    def predict(self, t: float) -> Prediction:
        """The pose at scan time ``t`` (s) and its window; needs ``ready``."""
        (t0, p0), (t1, p1) = self._poses
        delta = relative(p0, p1)
        dt_prev, dt = t1 - t0, t - t1
        if dt_prev > 0 and dt > 0:
            step = twist_motion(motion_twist(delta) * (dt / dt_prev))
        else:  # no usable times: repeat the last motion
            step, dt = delta, 0.0
        return Prediction(compose(p1, step), dt, *self.window(dt))

    def window(self, dt: float) -> tuple[float, float]:
        """Half widths (m, rad) of where the truth can be after ``dt`` s: ½·a·dt², ½·α·dt²."""
        xy = min(max(0.5 * self.accel * dt * dt, self.min_window_xy), self.max_window_xy)
        th = min(max(0.5 * self.angular_accel * dt * dt, self.min_window_theta),
                 self.max_window_theta, np.pi)
        return xy, th
