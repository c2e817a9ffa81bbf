"""The per-tick pipeline, MoveIt Servo style: command → mode → joint law → limits.

:func:`joint_step` is pure: it takes the estimate, the mode and the command and returns the
yaw velocities, pitch references, cost terms and a :class:`Status`. :class:`Controller`
adds the only state the method has, the mode σ(t) and its switching times t_k = kΔT, and
calls :func:`controller.selection.select_mode` at each t_k. Neither knows whether the robot
is real or simulated.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from .body import pitch_reference
from .cost import CostTerms, evaluate
from .joint_law import apply_limits, joint_velocity, joint_velocity_held
from .kinematics import head_velocity_desired
from .lift import PitchPlan
from .model import geometry, grounded_mask
from .modes import mode_set
from .obstacles import ObstacleIndex
from .params import ControllerParams
from .robot import RobotParams
from .selection import Selection, select_mode
from .status import Status

DISPLAY_RANGE = 1.0
"""Radius (m) of the nearest-obstacle search for the displayed d_i (V_o needs only d_0): the
link sensors reach 1 m, and beyond that a distance says little to the operator."""


@dataclass
class StepResult:
    """What one control tick decided."""

    u: np.ndarray
    """(n−1,) yaw joint velocities (rad/s), after limits."""
    psi_ref: np.ndarray
    """(n−1,) pitch references (rad)."""
    lifted: frozenset[int]
    terms: CostTerms
    status: Status
    limited_joints: list[int] = field(default_factory=list)
    scale: float = 1.0
    """Factor the limits scaled the whole command by (0..1): the head moves at scale·ẇ_d."""
    grounded: np.ndarray | None = None
    """(n−1,) the wheels whose constraints the joint law held (the mode's, or during a lift
    those on the floor, :mod:`controller.lift`)."""
    lifting: bool = False
    """A lift between two modes is in progress."""


@lru_cache(maxsize=512)
def _mode_arrays(lifted: frozenset[int], robot: RobotParams) -> tuple[np.ndarray, np.ndarray]:
    """ψ_d and the grounded mask of a mode (read-only, cached: modes repeat every tick)."""
    psi, g = pitch_reference(lifted, robot), grounded_mask([lifted], robot.n)[0]
    psi.flags.writeable = g.flags.writeable = False
    return psi, g


def joint_step(q: np.ndarray, lifted: frozenset[int], cmd: tuple[float, float],
               obstacles: ObstacleIndex, robot: RobotParams, params: ControllerParams,
               dt: float, grounded: np.ndarray | None = None,
               psi_ref: np.ndarray | None = None) -> StepResult:
    """One tick of the joint law for mode ``lifted``: eq. (2) → eq. (3) → limits.

    Parameters
    ----------
    q : (n+2,) configuration estimate; cmd : (v_t m/s, v_r rad/s)
    dt : control period (s), over which the joint-angle limit must hold
    grounded, psi_ref : the wheels the law holds (n−1,) and the pitch references during a
        lift (:class:`controller.lift.PitchPlan`); default the mode's own
    """
    n = robot.n
    psi_mode, g_mode = _mode_arrays(lifted, robot)
    g = g_mode if grounded is None else np.asarray(grounded, dtype=bool)
    psi_ref = psi_mode if psi_ref is None else psi_ref
    q = np.asarray(q, dtype=float)
    if q.shape != (n + 2,) or not np.all(np.isfinite(q)) or not np.all(np.isfinite(cmd)):
        zero = np.zeros(n - 1)
        nan = np.full((), np.nan)
        terms = CostTerms(V=nan, V_s=nan, V_l=nan, V_o=nan, det=nan, d=np.full(n, np.inf))
        return StepResult(zero, psi_ref, lifted, terms, Status.BAD_INPUT, scale=0.0,
                          grounded=g)
    geom = geometry(q, robot.l, gradients=True)
    terms = evaluate(q, g, obstacles, params, robot.l, geom=geom, d_query=DISPLAY_RANGE)
    w_dot_d = head_velocity_desired(q[2], cmd[0], cmd[1])
    u_law = joint_velocity(geom.A, geom.B, g, w_dot_d, terms.eta, params.alpha)
    u_law, u, status, joints = _hold_at_limits(u_law, q[3:], geom, g, w_dot_d, terms.eta,
                                               robot, params, dt)
    scale = 0.0 if status is Status.BAD_INPUT else _scale(u, u_law)
    if status is not Status.BAD_INPUT and not terms.det > params.det_min:
        status = Status.SINGULAR  # the most important thing to tell the operator
    return StepResult(u, psi_ref, lifted, terms, status, joints, scale=scale, grounded=g)


def _hold_at_limits(u_law, phi, geom, g, w_dot_d, eta, robot: RobotParams,
                    params: ControllerParams, dt: float):
    """:func:`apply_limits`, holding each joint that would pass its angle limit and solving
    eq. (3) for the others (:func:`joint_velocity_held`) while they can carry the motion.

    Without it, a joint pushed against its limit by η (an obstacle on that side) scales the
    whole command to zero and keeps it there: the redundancy that would free the joint is
    scaled away with it (seen in field B, case 1: φ_7 at −π/2 for 100 s). Returns
    (u_law, u, status, joints): the law actually limited, the command, its status, and the
    joints that limit it (held ones included, 1..n−1)."""
    limits = (robot.yaw_limit, robot.yaw_speed_limit)
    u, status, joints = apply_limits(u_law, phi, dt, *limits)
    held = np.zeros(len(phi), dtype=bool)
    while status is Status.JOINT_ANGLE_LIMIT and not held[joints[0] - 1]:
        held[joints[0] - 1] = True
        u_held = joint_velocity_held(geom.A, geom.B, g, w_dot_d, eta, params.alpha, held)
        if u_held is None:  # the free joints cannot carry the head: keep the scaled law
            break
        u_law = u_held
        u, status, joints = apply_limits(u_law, phi, dt, *limits)
        if status is Status.OK or status is Status.JOINT_SPEED_LIMIT:
            status = Status.JOINT_ANGLE_LIMIT  # the operator still sees a joint at its limit
            joints = sorted(set(joints) | {int(k) + 1 for k in np.flatnonzero(held)})
            break
    return u_law, u, status, joints


def _scale(u: np.ndarray, u_law: np.ndarray) -> float:
    """The common factor s of :func:`apply_limits` (u = s·u_law); 1 for a zero command."""
    k = int(np.argmax(np.abs(u_law))) if len(u_law) else 0
    return float(u[k] / u_law[k]) if len(u_law) and u_law[k] != 0 else 1.0


class Controller:
    """The switched controller: the mode σ(t), re-selected by eq. (6) at every t_k = kΔT.

    ``modes`` defaults to the set named by ``params.mode_set``. The starting mode is all
    links grounded (the safe state on power-up) until the first selection at t = 0.
    """

    def __init__(self, robot: RobotParams, params: ControllerParams | None = None,
                 modes: list[frozenset[int]] | None = None):
        if robot.n < 4:
            raise ValueError("the controller needs n ≥ 4 (at least 3 wheeled links for rank 3)")
        self.robot = robot
        self.params = (params or ControllerParams()).validate()
        self.modes = modes if modes is not None else mode_set(self.params.mode_set, robot.n,
                                                              robot.modes, robot)
        self.lifted: frozenset[int] = frozenset()
        self.pitch = PitchPlan(robot)
        """Pitch references and the law's wheel set, with the lift between modes."""
        self.mode_index = -1
        self.next_switch = 0.0
        self.last_selection: Selection | None = None

    def set_params(self, params: ControllerParams) -> None:
        """Apply new parameters (validated) and the mode set they name, from the next tick."""
        self.params = params.validate()
        self.modes = mode_set(params.mode_set, self.robot.n, self.robot.modes, self.robot)
        self.mode_index = self.modes.index(self.lifted) if self.lifted in self.modes else -1

    def due(self, t: float) -> bool:
        """True when t has reached the next switching time t_k."""
        return t >= self.next_switch - 1e-9

    def select(self, t: float, q: np.ndarray, cmd: tuple[float, float],
               obstacles: ObstacleIndex) -> Selection:
        """Run eq. (6) for the switching time at or before t and adopt its mode."""
        sel = select_mode(q, cmd, self.lifted, self.modes, obstacles, self.robot, self.params)
        self.adopt(t, sel)
        return sel

    def adopt(self, t: float, sel: Selection) -> None:
        """Take a selection's mode (computed here or elsewhere) and schedule the next t_k."""
        self.last_selection = sel
        if sel.lifted != self.lifted:
            self.pitch.start(sel.lifted)  # the lift from the old mode's pitch to the new
        self.lifted, self.mode_index = sel.lifted, sel.index
        k = int(np.floor(t / self.params.dT + 1e-9))
        self.next_switch = (k + 1) * self.params.dT

    def step(self, t: float, q: np.ndarray, cmd: tuple[float, float],
             obstacles: ObstacleIndex, dt: float, select: bool = True,
             psi: np.ndarray | None = None) -> tuple[StepResult, Selection | None]:
        """One tick at time t (s): mode selection if t_k is due (and ``select``; a caller that
        runs the selection elsewhere passes False and calls :meth:`adopt`), then the pitch
        references (with the lift between modes) and the joint law. ``psi`` is the measured
        pitch (n−1,) (rad), if any: wheels on the floor at it keep their constraints."""
        sel = None
        if select and self.due(t) and np.all(np.isfinite(q)):
            sel = self.select(t, q, cmd, obstacles)
        lifting = self.pitch.lifting
        psi_ref, grounded = self.pitch.step(dt, psi)
        result = joint_step(q, self.lifted, cmd, obstacles, self.robot, self.params, dt,
                            grounded=grounded, psi_ref=psi_ref)
        result.lifting = lifting
        if sel is not None and sel.status is Status.NO_FEASIBLE_MODE and result.status is Status.OK:
            result.status = Status.NO_FEASIBLE_MODE
        return result, sel
