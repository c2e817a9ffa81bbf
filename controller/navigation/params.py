"""Parameters of the head's autonomy (docs/autonomy.md): planner, follower, local check,
exploration. One schema with units, ranges and validation, in the style of
:mod:`controller.params`; unknown keys are errors.

They are read from the ``[navigation]`` table of the robot config (:func:`load_navigation`),
so a robot's file carries its own margins, and the defaults below are what every other
caller gets.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

from controller.params import _param
from controller.robot import ConfigError, read_config


@dataclass(frozen=True)
class NavParams:
    """The autonomy's parameters (SI units; the map frame)."""

    # -- the planning grid (controller/navigation/grid.py) ---------------------------------
    margin: float = _param(0.02, "m", 0.0, 0.5, label="inflation margin")
    """Added to the head's half-width (body_width / 2) to inflate the occupied cells: the
    planned path keeps at least half-width + margin from every occupied cell. It is the hard
    limit, what the head needs (its half-width) plus the slack for what the map and the pose
    get wrong; by default the local check's own ``check_margin`` (0.02 m), so the plan never
    asks the head to go where the check would refuse it. Wide berths are the soft cost's job
    (``clearance_soft``, ``clearance_weight``), not this one's (docs/autonomy.md §1.2)."""
    unknown: str = _param("free", "", choices=("free", "occupied"), label="unknown cells")
    """How a goal plan treats cells the map has never seen: 'free' (drive into unmapped space
    and replan as it is seen) or 'occupied' (only through mapped free cells). Exploration
    always moves through mapped free cells: its targets are the border of the unknown."""
    unknown_cost: float = _param(0.5, "", 0.0, 10.0, label="unknown cost")
    """Extra cost per metre through an unknown cell (with unknown = 'free'), on top of the
    clearance cost of a free cell at the inflation border (1 + ``clearance_weight``: an
    unseen cell's clearance is not known), so an unknown cell costs 1 + w + this: the plan
    prefers what the map has seen, a narrow seen passage included (docs/autonomy.md §1.3)."""
    low_cost: float = _param(10.0, "", 0.0, 1000.0, label="low-layer cost")
    """Extra cost per metre, relative to a free cell, where the head's centre would come
    within r of a point of the low layer (link-sensor obstacles the map does not hold,
    docs/autonomy.md §1.8): the plan goes round them when the way round is not more than
    about this many times longer than the stretch it avoids, and through them where there is
    no other way. A cost, not an obstacle: a cone sensor's point lies up to range × sin of its
    half-angle beside what it saw, so the layer also holds points in free space; the local
    check guards the head on the points it sees now."""
    occupied: float = _param(0.75, "", 0.5, 0.99, label="occupied above")
    """Occupancy probability above which a cell is an obstacle (the perception's threshold)."""
    clearance_soft: float = _param(0.3, "m", 0.0, 2.0, label="comfort clearance")
    """Below this clearance the path costs more (d_0 of eq. 9 by default): it keeps to the
    middle of a passage when the passage allows it."""
    clearance_weight: float = _param(2.0, "", 0.0, 50.0, label="clearance weight")
    """Extra cost per metre at the inflation border, falling linearly to 0 at
    ``clearance_soft``."""
    plan_resolution: float = _param(0.05, "m", 0.01, 0.2, label="plan cell")
    """Cell size of the search (m). The inflation is computed at the map's own resolution
    and a plan cell is free only if all of its map cells are, so a coarser search never
    comes closer to an obstacle; it only loses passages narrower than one plan cell."""
    body_clearance: float = _param(0.2, "m", 0.0, 1.0, label="body clearance")
    """The trailing links are an obstacle to the plan, widened by this on each side: the
    head drives only forward with its body behind it, so a plan may not turn back along the
    body closer than this (a U-turn needs a loop the whole body can follow, and the laser
    maps the returning links as obstacles)."""
    pad: float = _param(1.0, "m", 0.0, 10.0, label="search pad")
    """The search covers the known part of the map, the head and the goal, plus this border."""

    # -- following (controller/navigation/pure_pursuit.py) ---------------------------------
    speed: float = _param(0.05, "m/s", 0.005, 0.1, label="cruise v_t")
    """Cruise speed v_t of the head."""
    lookahead: float = _param(0.25, "m", 0.05, 1.0, label="look-ahead")
    """Pure-pursuit look-ahead along the plan."""
    v_r_max: float = _param(0.4, "rad/s", 0.05, 0.5, label="max v_r")
    """|v_r| limit of the follower and of the local check's candidates: with v_t it bounds
    the head's turning radius v_t / v_r from below."""
    goal_tolerance: float = _param(0.1, "m", 0.02, 1.0, label="goal tolerance")
    """The goal is reached when the estimated head centre is this close to it."""
    leave_distance: float = _param(0.25, "m", 0.05, 2.0, label="off-path distance")
    """The plan is made again when the head is farther than this from it."""
    rate: float = _param(20.0, "Hz", 1.0, 100.0, label="rate")
    """How often the command is computed (the teleop heartbeat's 20 Hz); held in between."""

    # -- the local check (controller/navigation/local_check.py) -----------------------------
    horizon: float = _param(2.0, "s", 0.2, 10.0, label="check horizon")
    """Each candidate (v_t, v_r) is held this long in the check."""
    samples: int = _param(10, "", 2, 50, label="check samples")
    """Poses per candidate along its arc."""
    check_margin: float = _param(0.02, "m", 0.0, 0.2, label="check margin")
    """A candidate is admissible if no obstacle point comes closer than this to the head's
    rectangle along its arc (or, already closer, if it does not come closer still)."""
    n_v: int = _param(5, "", 2, 21, label="v_t candidates")
    """Candidate speeds, evenly from 0 to ``speed``."""
    n_w: int = _param(11, "", 3, 41, label="v_r candidates")
    """Candidate turn rates, evenly from −v_r_max to v_r_max (odd keeps v_r = 0)."""
    body_guard: str = _param("off", "", choices=("on", "off"), label="body guard")
    """"on": slow the head while a trailing link closes on an obstacle, so that at the rate it
    has been closing no link comes within ``guard_margin`` over the check's reach (``speed`` ·
    ``horizon``); after holding the head ``blocked_timeout`` s it stands aside for that reach
    (controller/navigation/body_guard.py, docs/autonomy.md §2.1). Off by default: on the 51
    generated fields no run's first contact was a trailing link's with it (2 before), and 40
    succeeded against 42 (§8.14)."""
    guard_margin: float = _param(0.0, "m", 0.0, 0.2, label="body guard margin")
    """The clearance a trailing link may close to: 0, contact (the head's ``check_margin``,
    0.02 m, stopped 14 of the 51 generated fields' runs and shipped B and C as ``stuck``,
    docs/autonomy.md §8.14)."""
    blocked_timeout: float = _param(5.0, "s", 0.0, 120.0, label="blocked timeout")
    """Autonomy stops with 'blocked' after the head had no admissible move this long."""
    stuck_timeout: float = _param(10.0, "s", 0.0, 600.0, label="stuck timeout")
    """Autonomy stops with 'stuck' when, for this long, it has asked the head to move forward
    and the head's estimate has moved less than ``stuck_distance`` although it was asked to go
    at least twice as far: the body does not follow the command (the controller's status says
    why: a joint held at its limit, no feasible mode, a singular shape). 0 turns it off."""
    stuck_distance: float = _param(0.05, "m", 0.005, 1.0, label="stuck distance")
    """How far (m) the head must move within ``stuck_timeout`` to count as following."""

    # -- exploration (controller/navigation/planner.py: plan_to_frontier) -----------------
    frontier_min_size: float = _param(0.1, "m", 0.0, 2.0, label="frontier min length")
    """Frontier clusters shorter than this are ignored."""
    unknown_min_area: float = _param(0.01, "m²", 0.0, 1.0, label="unknown min area")
    """Unknown regions smaller than this (holes between laser beams) count as free."""

    def validate(self) -> NavParams:
        for f in fields(self):
            v, m = getattr(self, f.name), f.metadata
            if m["choices"]:
                if v not in m["choices"]:
                    raise ConfigError(f"navigation.{f.name}: must be "
                                      + " or ".join(map(repr, m["choices"])) + f" (got {v!r})")
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ConfigError(f"navigation.{f.name}: must be a number (got {v!r})")
            if isinstance(f.default, int) and not isinstance(v, int):
                raise ConfigError(f"navigation.{f.name}: must be an integer (got {v!r})")
            if not (math.isfinite(v) and m["min"] <= v <= m["max"]):
                raise ConfigError(f"navigation.{f.name}: must be in [{m['min']:g}, {m['max']:g}]"
                                  f"{' ' + m['unit'] if m['unit'] else ''} (got {v!r})")
        return self

    def updated(self, **changes: Any) -> NavParams:
        return nav_params_from_dict({**asdict(self), **changes})

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def nav_params_from_dict(data: dict[str, Any]) -> NavParams:
    """Validated :class:`NavParams` from a dict (unknown keys raise ConfigError)."""
    if not isinstance(data, dict):
        raise ConfigError("navigation: must be a table")
    known = {f.name for f in fields(NavParams)}
    for key in data:
        if key not in known:
            raise ConfigError(f"robot config: unknown key 'navigation.{key}'")
    values = {k: (float(v) if isinstance(v, int) and not isinstance(v, bool)
                  and isinstance(NavParams.__dataclass_fields__[k].default, float) else v)
              for k, v in data.items()}
    return NavParams(**values).validate()


def load_navigation(path: str | Path | None = None) -> NavParams:
    """The ``[navigation]`` table of a robot config (``.toml`` or ``.json``); defaults when the
    file has none or ``path`` is None."""
    if path is None:
        return NavParams().validate()
    return nav_params_from_dict(read_config(path).get("navigation", {}))
