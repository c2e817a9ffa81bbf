"""Controller parameters (paper §V defaults, DESIGN §3), one schema with units and validation.

Each field documents its unit and whether it may change while running (``live``). Unknown
keys are errors: a misspelt option that is silently ignored is a bug.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

from .robot import ConfigError


@dataclass(frozen=True)
class ControllerParams:
    """Parameters of the joint law, the cost and the mode selection. Defaults: the paper's."""

    dT: float = 1.0
    """Switching period ΔT (s)."""
    alpha: float = -1.0
    """Redundancy gain α < 0 of eq. (3) (live)."""
    a_s: float = 0.3
    """Weight of the singularity cost V_s (live)."""
    a_l: float = 0.001
    """Weight of the joint-limit cost V_l (live)."""
    a_o: float = 30.0
    """Weight of the obstacle cost V_o (live); 0 turns obstacle avoidance off."""
    d0: float = 0.3
    """Border distance d_0 of f in eq. (9) (m) (live)."""
    steps: int = 10
    """Integration steps per ΔT in the prediction of eq. (6) (explicit Euler)."""
    mode_set: str = "reduced"
    """Candidate modes: 'reduced' (paper §IV-B), 'full' (all with ≥ 3 grounded links) or
    'config' (the robot config's list) (live)."""
    det_min: float = 1e-9
    """Rank-loss threshold on det(ÃᵀÃ) (m²): below it Ã has lost full column rank."""

    def validate(self) -> ControllerParams:
        _need(self.dT > 0, "dT", "must be > 0 s")
        _need(self.alpha < 0, "alpha", "must be < 0 (eq. 3)")
        for key in ("a_s", "a_l", "a_o"):
            _need(getattr(self, key) >= 0, key, "must be ≥ 0")
        _need(self.d0 > 0, "d0", "must be > 0 m")
        _need(isinstance(self.steps, int) and self.steps >= 1, "steps", "must be an integer ≥ 1")
        _need(self.mode_set in ("reduced", "full", "config"), "mode_set",
              "must be 'reduced', 'full' or 'config'")
        _need(self.det_min > 0, "det_min", "must be > 0")
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, float):
                _need(math.isfinite(v), f.name, "must be finite")
        return self

    def updated(self, **changes: Any) -> ControllerParams:
        """A validated copy with ``changes`` applied; unknown keys raise ConfigError."""
        return params_from_dict({**asdict(self), **changes})

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _need(ok: bool, key: str, why: str) -> None:
    if not ok:
        raise ConfigError(f"controller parameter '{key}' {why}")


def params_from_dict(data: dict[str, Any]) -> ControllerParams:
    """Build validated parameters from a dict; unknown keys and wrong types are errors."""
    known = {f.name: f for f in fields(ControllerParams)}
    out: dict[str, Any] = {}
    for key, value in data.items():
        if key not in known:
            raise ConfigError(f"unknown controller parameter '{key}'")
        default = getattr(ControllerParams, key)
        if isinstance(default, bool) or isinstance(default, str):
            if not isinstance(value, type(default)):
                raise ConfigError(f"controller parameter '{key}' must be a {type(default).__name__}")
        elif isinstance(default, int):
            if not isinstance(value, int) or isinstance(value, bool):
                raise ConfigError(f"controller parameter '{key}' must be an integer")
        elif isinstance(default, float):
            if not isinstance(value, (int, float)) or isinstance(value, bool):
                raise ConfigError(f"controller parameter '{key}' must be a number")
            value = float(value)
        out[key] = value
    return replace(ControllerParams(), **out).validate()
