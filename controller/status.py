"""Status of one controller step (MoveIt Servo style): an enum with a message for the operator."""

from __future__ import annotations

from enum import StrEnum

COMMAND_TIMEOUT = 0.25
"""An operator command older than this (s) counts as zero: the robot stops (docs/design.md §10)."""


class Status(StrEnum):
    """Why the robot moves the way it does this tick. The value is what recordings carry."""

    OK = "ok"
    IDLE = "idle"
    SINGULAR = "singular"
    JOINT_SPEED_LIMIT = "joint_speed_limit"
    JOINT_ANGLE_LIMIT = "joint_angle_limit"
    NO_FEASIBLE_MODE = "no_feasible_mode"
    STALE_COMMAND = "stale_command"
    E_STOP = "e_stop"
    BAD_INPUT = "bad_input"
    BACKEND_FAULT = "backend_fault"
    DEGRADED = "degraded"
    SELECTION_LATE = "selection_late"
    AUTONOMY = "autonomy"
    """From the operator's gate: the autonomy enable is held, the heartbeat is fresh and the
    stick is neutral, so the head's autonomy may drive (docs/autonomy.md §4)."""

    @property
    def message(self) -> str:
        return MESSAGES[self]

    @property
    def halts(self) -> bool:
        """True when this status means the joints were commanded to stop."""
        return self in (Status.E_STOP, Status.STALE_COMMAND, Status.BAD_INPUT,
                        Status.BACKEND_FAULT, Status.IDLE)


MESSAGES = {
    Status.OK: "tracking the commanded head velocity",
    Status.IDLE: "no command: holding still",
    Status.SINGULAR: "body shape near singular (det(ÃᵀÃ) below threshold): head velocity not tracked exactly",
    Status.JOINT_SPEED_LIMIT: "joint speed limit: the whole command was scaled down",
    Status.JOINT_ANGLE_LIMIT: "joint angle limit: a joint is held at its limit and the others carry the motion "
                              "(or, when they cannot, the command was scaled to keep it in range)",
    Status.NO_FEASIBLE_MODE: "no candidate mode is feasible (statically stable, non-singular, able to carry "
                             "the head within the joint limits): kept the current mode",
    Status.STALE_COMMAND: f"operator command is stale (> {COMMAND_TIMEOUT:g} s) or the control socket closed: stopped",
    Status.E_STOP: "E-stop latched: stopped until the operator clears it",
    Status.BAD_INPUT: "invalid sensor or state data (NaN/inf): stopped",
    Status.BACKEND_FAULT: "backend fault: stopped",
    Status.DEGRADED: "a device did not deliver: driving on its last good data",
    Status.SELECTION_LATE: "mode selection missed its switching time: kept the current mode until one is on time",
    Status.AUTONOMY: "the operator holds the autonomy enable: the head's autonomy drives",
}
