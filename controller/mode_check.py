"""Which modes the body can hold (``snake-console modes --check``, docs/body.md): a mode is
realisable when, resting at its pitch references (:func:`controller.body.pitch_reference`), exactly
its links are off the floor and the centre of gravity stays inside the floor contacts, and
torque-feasible when no static pitch torque exceeds the servo's stall torque."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .body import STATIC_MARGIN, BodyPose, pitch_reference, statics
from .robot import RobotParams


@dataclass(frozen=True)
class ModeCheck:
    """What the body model says about one mode (``snake-console modes --check``)."""

    lifted: frozenset[int]
    psi: tuple[float, ...]
    clearance: float | None
    """Smallest floor clearance of the lifted wheels (m); None for the all-grounded mode."""
    head_pitch: float
    peak_torque: float
    """Largest static pitch torque (N·m)."""
    torque_joint: int
    """Joint (1..n−1) with the peak torque."""
    realizable: bool
    torque_ok: bool
    reason: str | None
    """Why the mode is infeasible, or None."""

    @property
    def feasible(self) -> bool:
        return self.realizable and self.torque_ok

    def to_dict(self) -> dict:
        return {"lifted": sorted(self.lifted), "clearance": _round(self.clearance),
                "head_pitch": round(self.head_pitch, 5), "peak_torque": round(self.peak_torque, 4),
                "torque_joint": self.torque_joint, "realizable": self.realizable,
                "torque_ok": self.torque_ok, "feasible": self.feasible, "reason": self.reason,
                "psi": [round(p, 5) for p in self.psi]}


def _round(x):
    return None if x is None else round(x, 5)


def check_mode(lifted: frozenset[int], robot: RobotParams) -> ModeCheck:
    """Rest the body at the mode's pitch references and compare with the mode: realizable
    when exactly its links are off the floor (by ≥ ``lift_clearance``), the caster and every
    other wheel touch and the underside does not; torque-feasible when no static pitch
    torque exceeds ``pitch_stall_torque``."""
    lifted = frozenset(lifted)
    psi = pitch_reference(lifted, robot)
    st = statics(psi, robot)
    pose = st.pose
    want = np.ones(robot.n - 1, dtype=bool)
    for i in lifted:
        want[i - 2] = False
    reason = None
    tol = robot.contact_tolerance
    lifted_idx = [i - 2 for i in sorted(lifted)]
    clearance = float(pose.wheel_clearance[lifted_idx].min()) if lifted else None
    if not bool(pose.caster):
        reason = "the head lifts off its caster: the body tips backward onto the tail"
    elif np.any(pose.contact & ~want):
        down = [int(i) + 2 for i in np.flatnonzero(pose.contact & ~want)]
        reason = (f"link(s) {down} stay on the floor: the centre of gravity is behind the last "
                  "grounded wheel, the body tips")
    elif np.any(~pose.contact & want):
        up = [int(i) + 2 for i in np.flatnonzero(~pose.contact & want)]
        reason = f"link(s) {up} leave the floor"
    elif (margin := _support_margin(pose, st.u_cog, want)) < STATIC_MARGIN:
        reason = (f"the centre of gravity lies only {margin * 1000:.1f} mm inside the floor "
                  "contacts: the body would tip")
    elif bool(pose.belly):
        reason = "the body's underside touches the floor"
    elif clearance is not None and clearance < robot.lift_clearance - tol:
        reason = f"lifted wheels clear the floor by only {clearance * 1000:.1f} mm"
    realizable = reason is None
    k = int(np.argmax(np.abs(st.torque)))
    peak = st.peak_torque
    torque_ok = bool(np.isfinite(peak) and peak <= robot.pitch_stall_torque)
    if realizable and not torque_ok:
        reason = (f"pitch joint {k + 1} needs {peak:.2f} N·m, more than the servo's "
                  f"{robot.pitch_stall_torque:.2f} N·m stall torque")
    return ModeCheck(lifted=lifted, psi=tuple(float(p) for p in psi), clearance=clearance,
                     head_pitch=float(pose.head_pitch), peak_torque=peak, torque_joint=k + 1,
                     realizable=realizable, torque_ok=torque_ok, reason=reason)


def _support_margin(pose: BodyPose, u_cog: float, grounded: np.ndarray) -> float:
    """How far (m) the centre of gravity lies inside [caster, last grounded wheel]."""
    u_last = float(pose.u[1:][grounded].max()) if np.any(grounded) else float(pose.u[0])
    return min(u_cog - float(pose.u[0]), u_last - u_cog)


@lru_cache(maxsize=64)
def check_modes(modes: tuple[frozenset[int], ...], robot: RobotParams) -> tuple[ModeCheck, ...]:
    """:func:`check_mode` for every mode (cached: the mode sets of a robot never change)."""
    return tuple(check_mode(m, robot) for m in modes)
