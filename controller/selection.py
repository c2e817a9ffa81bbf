"""Mode selection (paper eq. 6) under the static-stability conditions (eqs. 7, 8).

At t_k every candidate mode σ is predicted over [t_k, t_k + ΔT] by integrating the joint
law (3) with the closed loop (4), ẇ = ẇ_d, against the obstacle points known at t_k:

.. math::

    \\min_{σ_k} \\int_{t_k}^{t_{k+1}} V_{σ_k}(\\hat q)\\, dt \\quad (6)

Integrator: explicit Euler with ``params.steps`` steps (default 10) of h = ΔT/steps; the
integral is the trapezoidal rule over the steps+1 samples. The lift window: from t_k until
the pitch joints have moved from the old mode's references to the candidate's
(:func:`lift_windows`, :mod:`controller.lift`) the joint law holds only the wheels grounded
both before and after the switch, and so does the prediction. A candidate is rejected when
(7), the centre of gravity inside the polygon of those common wheels, fails at t_k or at a
sample inside the lift window, when (8) fails at a later sample, when Ã loses full column
rank (det(ÃᵀÃ) ≤ det_min) or when the law cannot keep a yaw angle within its limit. Ties
break to the lower mode index; when no candidate is feasible the current mode stays (status
NO_FEASIBLE_MODE).

The yaw limit is predicted as the joint law executes it (:func:`controller.step.joint_step`):
a joint that the law would move past its limit within a step is held, and the other joints
carry the head's motion and the redundancy (:func:`~controller.joint_law.joint_velocity_held`);
the candidate is rejected only when they cannot (the executed law would then scale the head's
command down). Rejecting every candidate whose pure law (3) would pass a limit, as the paper's
rule reads, left the controller in a mode it could not drive while other modes could: on a
generated rubble field (``rubble-107``) joint 8 reached −π/2 at 38 s, every candidate was
rejected at every t_k after it, the current mode stayed, and the head stood still for 160 s
under a command of 0.04 m/s (docs/controller.md, "Mode selection").

:func:`select_mode` runs all candidates at once as one batch; :func:`select_mode_reference`
is the plain per-mode loop (explicit pseudo-inverse, scipy ConvexHull) that the tests and
the benchmark compare it with.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.spatial import ConvexHull

from .body import lift_duration, mode_clearances
from .cost import evaluate, f_obstacle
from .joint_law import (
    HELD_RESIDUAL,
    joint_velocity,
    joint_velocity_held_batch,
    joint_velocity_pinv,
)
from .kinematics import center_of_gravity, head_velocity_desired, link_angles, link_centers
from .model import constraint_matrices, geometry, grounded_mask
from .obstacles import ObstacleIndex
from .params import ControllerParams
from .robot import RobotParams
from .stability import inside_support, support_mask, support_points
from .status import Status

UNSTABLE_SWITCH = "unstable_switch"  # (7)
UNSTABLE = "unstable"  # (8)
SINGULAR = "singular"  # rank loss of Ã
JOINT_LIMIT = "joint_limit"


@dataclass
class Selection:
    """Result of one mode selection at t_k."""

    index: int
    """Index of the chosen mode in ``modes`` (or of the kept mode; −1 if it is not listed)."""
    lifted: frozenset[int]
    costs: np.ndarray
    """(M,) predicted ∫V dt per candidate; NaN where rejected."""
    reasons: list[str | None]
    """Per candidate: None if feasible, else the first reason it was rejected."""
    status: Status

    def table(self, modes: list[frozenset[int]]) -> list[dict]:
        """Per-candidate rows, JSON-ready, for recordings and the console."""
        return [{"mode": i, "lifted": sorted(m),
                 "cost": None if np.isnan(c) else float(c), "rejected": r}
                for i, (m, c, r) in enumerate(zip(modes, self.costs, self.reasons, strict=True))]


def _finish(modes, current, costs, reasons) -> Selection:
    feasible = [i for i, r in enumerate(reasons) if r is None]
    if not feasible:
        idx = modes.index(current) if current in modes else -1
        return Selection(idx, current, costs, reasons, Status.NO_FEASIBLE_MODE)
    best = min(feasible, key=lambda i: (costs[i], i))
    return Selection(best, modes[best], costs, reasons, Status.OK)


@lru_cache(maxsize=256)
def lift_windows(current: frozenset[int], modes: tuple[frozenset[int], ...],
                 robot: RobotParams) -> np.ndarray:
    """(M,) time (s) each candidate's lift from mode ``current`` takes (0 for ``current``)."""
    h_to = np.stack([mode_clearances(m, robot) for m in modes])
    out = lift_duration(mode_clearances(current, robot), h_to, robot)
    out.flags.writeable = False
    return out


def select_mode(q: np.ndarray, cmd: tuple[float, float], current: frozenset[int],
                modes: list[frozenset[int]], obstacles: ObstacleIndex, robot: RobotParams,
                params: ControllerParams) -> Selection:
    """Solve eq. (6) over ``modes`` for the configuration q (n+2,) at t_k, batched.

    Parameters
    ----------
    q : configuration estimate at t_k
    cmd : operator command (v_t m/s ≥ 0, v_r rad/s), held over the prediction
    current : lifted links of the mode in effect before t_k (for condition 7)
    modes : candidate modes; obstacles : points known at t_k (map frame)
    """
    n, l = robot.n, robot.l
    M = len(modes)
    g = grounded_mask(modes, n)  # (M, n−1)
    g_prev = grounded_mask([current], n)[0]
    masses = np.asarray(robot.mass_vector())
    h = params.dT / params.steps

    reason = np.zeros(M, dtype=np.int8)  # 0 feasible, else code
    codes = {1: UNSTABLE_SWITCH, 2: UNSTABLE, 3: SINGULAR, 4: JOINT_LIMIT}

    Q = np.repeat(np.asarray(q, dtype=float)[None, :], M, axis=0)
    window = lift_windows(frozenset(current), tuple(modes), robot)  # (M,) s
    common = g & g_prev
    integral = np.zeros(M)
    for j in range(params.steps + 1):
        last = j == params.steps
        lifting = j * h < window - 1e-12  # the lift is still under way at this sample
        g_j = np.where(lifting[:, None], common, g)  # the wheels the law holds now
        geom = geometry(Q, l, gradients=not last)
        terms = evaluate(Q, g_j, obstacles, params, l, gradient=not last, geom=geom,
                         head_distance=False)
        cog = center_of_gravity(geom.p, masses)
        points = support_points(geom.p, geom.normals, robot.b)
        if j == 0:
            # (7): C_G(t_k) inside the polygon of the links grounded before and after the switch.
            reason[~inside_support(cog, points, support_mask(common))] = 1
        # (7) again while the lift runs, then (8) with the new mode's links.
        stable = inside_support(cog, points, support_mask(g_j))
        reason[(reason == 0) & ~stable] = np.where(lifting, 1, 2)[(reason == 0) & ~stable]
        reason[(reason == 0) & ~(terms.det > params.det_min)] = 3
        integral += (0.5 if j == 0 or last else 1.0) * h * np.where(np.isfinite(terms.V), terms.V, 0.0)
        if last:
            break
        w_dot_d = head_velocity_desired(Q[:, 2], cmd[0], cmd[1])
        u = joint_velocity(geom.A, geom.B, g_j, w_dot_d, terms.eta, params.alpha)
        u, carried = _hold_passing(u, Q[:, 3:], geom.A, geom.B, g_j, w_dot_d, terms.eta,
                                   params.alpha, h, robot.yaw_limit, reason == 0)
        reason[(reason == 0) & ~carried] = 4
        live = (reason == 0)[:, None]  # rejected candidates stop moving
        Q = Q + np.where(live, h * np.concatenate([w_dot_d, u], axis=1), 0.0)

    reasons = [codes.get(int(r)) for r in reason]
    costs = np.where(reason == 0, integral, np.nan)
    return _finish(modes, current, costs, reasons)


def _passing(phi: np.ndarray, u: np.ndarray, h: float, limit: float) -> np.ndarray:
    """Joints (bool, shape of φ) that a step h of u moves past the yaw limit, outward."""
    nxt = phi + h * u
    return (np.abs(nxt) > limit) & (np.abs(nxt) > np.abs(phi))


def _hold_passing(u, phi, A, B, g, w_dot_d, eta, alpha: float, h: float, limit: float,
                    live: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The prediction's form of the tick's ``controller.step._hold_at_limits``, batched over M
    candidates (module docstring):
    u (M, n−1) of eq. (3) with every joint that a step h would move past ``limit`` held, until
    no other joint passes. Returns the law and (M,) whether it carries the head's motion
    (False: the free joints cannot; the executed law would scale the command down)."""
    held = np.zeros(u.shape, dtype=bool)
    carried = np.ones(len(u), dtype=bool)
    for _ in range(u.shape[1]):
        passing = _passing(phi, u, h, limit) & ~held & (live & carried)[:, None]
        rows = np.flatnonzero(passing.any(axis=1))
        if not len(rows):
            break
        held[rows] |= passing[rows]
        u_held, ok = joint_velocity_held_batch(A[rows], B[rows], g[rows], w_dot_d[rows],
                                               eta[rows], alpha, held[rows])
        u[rows[ok]] = u_held[ok]
        carried[rows[~ok]] = False
    return u, carried


def _hold_passing_reference(u, qh, A_t, B_t, eta, w_dot_d, alpha: float, h: float,
                              limit: float) -> np.ndarray | None:
    """:func:`_hold_passing` for one candidate with the explicit pseudo-inverse (Ã, B̃ the
    grounded rows); None when the free joints cannot carry the head."""
    held = np.zeros(len(u), dtype=bool)
    for _ in range(len(u)):
        passing = _passing(qh[3:], u, h, limit) & ~held
        if not passing.any():
            return u
        held |= passing
        Bh = np.where(held[None, :], 0.0, B_t)
        if np.linalg.matrix_rank(Bh) < len(Bh):  # the free columns lost B̃'s row rank
            return None
        u = joint_velocity_pinv(A_t, Bh, w_dot_d, np.where(held, 0.0, eta), alpha)
        if not np.max(np.abs(A_t @ w_dot_d - Bh @ u), initial=0.0) <= HELD_RESIDUAL:
            return None
    return u


def _point_in_hull(point: np.ndarray, pts: np.ndarray) -> bool:
    try:
        hull = ConvexHull(pts)
    except Exception:  # degenerate (collinear) support: no area
        return False
    return bool(np.all(hull.equations[:, :2] @ point + hull.equations[:, 2] < -1e-12))


def _stable_reference(q, lifted, robot) -> bool:
    theta = link_angles(q)
    p = link_centers(q, robot.l, theta)
    pts = [p[0]]
    for i in range(2, robot.n + 1):
        if i not in lifted:
            nrm = np.array([-np.sin(theta[i - 1]), np.cos(theta[i - 1])])
            pts += [p[i - 1] + robot.b * nrm, p[i - 1] - robot.b * nrm]
    cog = center_of_gravity(p, np.asarray(robot.mass_vector()))
    return _point_in_hull(cog, np.array(pts))


def _cost_reference(q, lifted, obstacles, params, robot):
    A_t, B_t = constraint_matrices(q, lifted, robot)
    det = float(np.linalg.det(A_t.T @ A_t))
    V_s = 1.0 / det if det > 0 else np.inf
    V_l = float(np.sum(q[3:] ** 4))
    p = link_centers(q, robot.l)
    V_o = 0.0
    for i in range(1, robot.n):
        d, _ = obstacles.nearest(p[i])
        V_o += float(f_obstacle(np.asarray(d), params.d0))
    return params.a_s * V_s + params.a_l * V_l + params.a_o * V_o, det, A_t, B_t


def select_mode_reference(q, cmd, current, modes, obstacles, robot, params) -> Selection:
    """The plain per-mode loop of eq. (6): same method, one candidate and one step at a time."""
    n = robot.n
    h = params.dT / params.steps
    prev_grounded = set(range(2, n + 1)) - set(current)
    costs = np.full(len(modes), np.nan)
    reasons: list[str | None] = []
    for m, lifted in enumerate(modes):
        grounded = set(range(2, n + 1)) - set(lifted)
        common_lifted = frozenset(set(range(2, n + 1)) - (grounded & prev_grounded))
        if not _stable_reference(q, common_lifted, robot):
            reasons.append(UNSTABLE_SWITCH)
            continue
        qh = np.asarray(q, dtype=float).copy()
        total, why = 0.0, None
        window = float(lift_duration(mode_clearances(frozenset(current), robot),
                                     mode_clearances(lifted, robot), robot))
        for j in range(params.steps + 1):
            lifting = j * h < window - 1e-12
            active = common_lifted if lifting else lifted  # the law's wheels during the lift
            g = grounded_mask([active], n)[0]
            V, det, A_t, B_t = _cost_reference(qh, active, obstacles, params, robot)
            if not _stable_reference(qh, active, robot):
                why = UNSTABLE_SWITCH if lifting else UNSTABLE
            elif not det > params.det_min:
                why = SINGULAR
            if why:
                break
            total += (0.5 if j in (0, params.steps) else 1.0) * h * V
            if j == params.steps:
                break
            eta = evaluate(qh, g, obstacles, params, robot.l).eta
            w_dot_d = head_velocity_desired(qh[2], cmd[0], cmd[1])
            u = joint_velocity_pinv(A_t, B_t, w_dot_d, eta, params.alpha)
            u = _hold_passing_reference(u, qh, A_t, B_t, eta, w_dot_d, params.alpha, h,
                                        robot.yaw_limit)
            if u is None:
                why = JOINT_LIMIT
                break
            qh = qh + h * np.concatenate([w_dot_d, u])
        reasons.append(why)
        if why is None:
            costs[m] = total
    return _finish(modes, current, costs, reasons)
