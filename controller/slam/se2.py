"""SE(2) helpers for poses (x m, y m, θ rad): composition, relative pose, the exponential and
logarithm of a constant body twist, and the motion of a forward speed and yaw rate."""

from __future__ import annotations

import numpy as np

from ..kinematics import wrap_angle


def compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """SE(2) composition ``a ⊕ b`` of poses (x, y, θ): b given in the frame of a."""
    c, s = np.cos(a[2]), np.sin(a[2])
    return np.array([a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1],
                     float(wrap_angle(a[2] + b[2]))])


def relative(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """SE(2) ``a⁻¹ ⊕ b``: pose b expressed in the frame of pose a."""
    c, s = np.cos(a[2]), np.sin(a[2])
    dx, dy = b[0] - a[0], b[1] - a[1]
    return np.array([c * dx + s * dy, -s * dx + c * dy, float(wrap_angle(b[2] - a[2]))])


def motion_twist(delta: np.ndarray) -> np.ndarray:
    """SE(2) logarithm: the constant body twist (v_x, v_y, ω)·dt (m, m, rad) whose motion is
    ``delta`` (x m, y m, θ rad in the start frame): ``twist_motion(motion_twist(d)) == d``."""
    x, y, th = (float(v) for v in delta)
    if abs(th) < 1e-9:
        return np.array([x, y, th])
    half = 0.5 * th
    a = half / np.tan(half)  # (θ/2) cot(θ/2); V⁻¹ = [[a, θ/2], [−θ/2, a]]
    return np.array([a * x + half * y, -half * x + a * y, th])


def twist_motion(twist: np.ndarray) -> np.ndarray:
    """SE(2) exponential: the motion (x m, y m, θ rad) of a constant body twist·dt, the arc
    ``V u`` with V = [[sin θ, −(1 − cos θ)], [1 − cos θ, sin θ]] / θ."""
    u, w, th = (float(v) for v in twist)
    if abs(th) < 1e-9:
        return np.array([u, w, th])
    s, c = np.sin(th) / th, (1.0 - np.cos(th)) / th
    return np.array([s * u - c * w, c * u + s * w, th])


def velocity_delta(v: float, omega: float, dt: float) -> np.ndarray:
    """Motion prior (base frame) from forward speed v (m/s), yaw rate ω (rad/s) over dt (s):
    the arc of ``twist_motion((v·dt, 0, ω·dt))``, written out."""
    th = omega * dt
    if abs(th) < 1e-9:
        return np.array([v * dt, 0.0, 0.0])
    r = v / omega
    return np.array([r * np.sin(th), r * (1.0 - np.cos(th)), th])
