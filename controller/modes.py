"""Mode sets (paper §II, §IV-B; docs/design.md §3). Pitch references come from the body
model (:func:`controller.body.pitch_reference`).

A mode is the set of lifted link numbers (a ``frozenset`` of values in 2..n); link 1 rides
on a ball caster and is never lifted. The mode *index* is the position in the list in use.
"""

from __future__ import annotations

from itertools import combinations

from .mode_check import check_modes
from .robot import RobotParams

MIN_GROUNDED = 3
"""Ã (m×3) needs at least three grounded wheeled links for full column rank."""


def full_modes(n: int) -> list[frozenset[int]]:
    """Every mode with at least 3 grounded wheeled links, by number lifted then lexicographic.

    Index 0 is the all-grounded mode. For n = 9 there are 219 modes (paper §IV-B).
    """
    wheeled = range(2, n + 1)
    max_lifted = (n - 1) - MIN_GROUNDED
    return [frozenset(c) for k in range(0, max_lifted + 1) for c in combinations(wheeled, k)]


def reduced_modes(n: int) -> list[frozenset[int]]:
    """The paper's §IV-B set, generalised to any n.

    Each pair of adjacent links {i, i+1} for i = 2..n−2, then the tail {n} alone (7 modes for
    n = 9, Fig. 7). The rule follows the paper's two torque limits: no three adjacent links
    lifted, and never the last two links together (a cantilever). Modes that would leave
    fewer than 3 grounded wheeled links are dropped; if none remains (n ≤ 4) the set is the
    all-grounded mode alone.
    """
    modes = [frozenset({i, i + 1}) for i in range(2, n - 1)] + [frozenset({n})]
    modes = [m for m in modes if (n - 1) - len(m) >= MIN_GROUNDED]
    return modes or [frozenset()]


def mode_set(name: str, n: int, config_modes=None,
             robot: RobotParams | None = None) -> list[frozenset[int]]:
    """The candidate list by name: 'reduced', 'full', or 'config' (the robot config's list).

    With ``robot`` the list keeps only the modes its body can hold (:func:`feasible_modes`,
    docs/body.md): for 'full' and 'reduced' the others are left out (``snake-console modes
    --check`` lists them with the reason), while a 'config' mode that cannot be held is an
    error naming the mode and the reason.
    """
    if name == "reduced":
        modes = reduced_modes(n)
    elif name == "full":
        modes = full_modes(n)
    elif name == "config":
        if not config_modes:
            raise ValueError("mode_set 'config' needs a 'modes' list in the robot config")
        modes = [frozenset(m) for m in config_modes]
    else:
        raise ValueError(f"unknown mode set '{name}'")
    if robot is None:
        return modes
    kept = feasible_modes(modes, robot)
    if name == "config" and len(kept) < len(modes):
        bad = next(c for c in check_modes(tuple(modes), robot) if not c.feasible)
        raise ValueError(f"robot config mode {sorted(bad.lifted)} cannot be held: {bad.reason}")
    return kept or [frozenset()]


def feasible_modes(modes: list[frozenset[int]], robot: RobotParams) -> list[frozenset[int]]:
    """The modes that the body model can realise within the pitch servos' torque (in order)."""
    checks = check_modes(tuple(modes), robot)
    return [c.lifted for c in checks if c.feasible]
