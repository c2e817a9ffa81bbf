"""Generated fields (docs/design.md §7): corridors, zigzags, rubble, pipes, moving boxes.

:func:`generate` (kind, seed) returns one field document in the shipped JSON format; the same
kind, seed, parameters and robot give the same document, and :func:`dumps` the same bytes.
Every parameter is a range [lo, hi] drawn from uniformly (counts: integers, both ends
included), or one value; probabilities are in [0, 1]; lengths in m, angles in degrees (keys
ending in ``_deg``). The document carries them under ``generator`` with what was drawn.

What varies: corridor widths per leg, bends, thin poles (r 8–25 mm) and thin walls (5 mm)
sticking into the passage, boxes on the walls, boxes below the 0.08 m laser plane and above
the 0.03 m link sensors, open ends, each obstacle's ``surface``, boxes that slide in through a
gap in a wall and back out. Before a document is returned, :func:`controller.world.passability.head_path`
must find a head path keeping the body's half-width plus ``margin`` from every obstacle at
every instant; features are dropped, last first, until it does. That path is the field's
``path`` (what the autopilot follows) and ends at the ``goal``. The start shape
``robot.phi`` is a bent wave (a straight or evenly curved body is singular, eq. 1),
collision-free by ``margin``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..kinematics import link_angles, link_rectangles
from ..model import constraint_rows
from ..robot import RobotParams
from .field import SURFACES, FieldError, field_from_dict
from .passability import head_path

VERSION = 1
"""Bumped whenever the same parameters would give a different field."""

_COMMON: dict[str, Any] = {
    "length": [2.5, 4.0], "legs": [1, 3], "width": [0.45, 0.8], "bend_deg": [30.0, 90.0],
    "boxes": [0, 2], "poles": [0, 2], "thin_walls": [0, 1], "low_boxes": [0, 2],
    "movers": [0, 0], "mover_speed": [0.01, 0.03], "open_end": 0.3, "open_back": 0.2,
    "surface_dark": 0.2, "surface_glass": 0.1, "low_height": [0.035, 0.075], "margin": 0.03,
}
KINDS: dict[str, dict[str, Any]] = {
    "corridor": {},
    "zigzag": {"legs": [4, 6], "width": [0.45, 0.7], "bend_deg": [45.0, 100.0], "boxes": [0, 1],
               "poles": [0, 1], "low_boxes": [0, 1]},
    "pipe": {"legs": [4, 7], "width": [0.26, 0.36], "bend_deg": [10.0, 30.0], "boxes": [0, 0],
             "poles": [0, 0], "thin_walls": [0, 0], "low_boxes": [0, 0], "open_end": 0.5,
             "open_back": 0.5},
    "moving": {"length": [2.5, 3.5], "legs": [1, 2], "width": [0.7, 1.0], "bend_deg": [20.0, 60.0],
               "boxes": [0, 0], "poles": [0, 1], "thin_walls": [0, 0], "low_boxes": [0, 0],
               "movers": [1, 2]},
    "rubble": {"length": [3.0, 4.5], "area_width": [1.4, 2.2], "pieces": [8, 16], "poles": [0, 3],
               "thin_walls": [0, 2], "low_boxes": [1, 3], "legs": [1, 1]},
}
_COUNTS = {"legs", "boxes", "poles", "thin_walls", "low_boxes", "movers", "pieces"}
_PROBABILITIES = {"open_end", "open_back", "surface_dark", "surface_glass"}


class GeneratorError(ValueError):
    """Bad generator parameters (the message names the key), or no passable field."""


def parameters(kind: str, overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """The generator's parameters for ``kind``: the defaults with ``overrides`` checked."""
    if kind not in KINDS:
        raise GeneratorError(f"generator: 'kind' must be one of {', '.join(KINDS)}, got {kind!r}")
    out = {**_COMMON, **KINDS[kind]}
    for key, value in (overrides or {}).items():
        if key not in out:
            raise GeneratorError(f"generator: unknown key '{key}' for a {kind}")
        out[key] = _checked(key, value)
    return {k: out[k] for k in sorted(out)}


def _checked(key: str, value: Any) -> Any:
    vals = value if isinstance(value, (list, tuple)) else [value]
    kind = int if key in _COUNTS else float
    if key in _PROBABILITIES:
        ok = len(vals) == 1 and _num(vals[0]) and 0 <= vals[0] <= 1
        if not ok:
            raise GeneratorError(f"generator: '{key}' must be a probability in [0, 1], got {value!r}")
        return float(vals[0])
    if not (1 <= len(vals) <= 2 and all(_num(v) and v >= 0 for v in vals)
            and (kind is float or all(float(v).is_integer() for v in vals)) and vals[0] <= vals[-1]):
        raise GeneratorError(f"generator: '{key}' must be a number ≥ 0 or a range [lo, hi]"
                             f"{' of integers' if kind is int else ''}, got {value!r}")
    return [kind(vals[0]), kind(vals[-1])] if key != "margin" else float(vals[0])


def _num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


@dataclass
class _Draw:
    """The random draws of one field (numpy Generator seeded by the field's seed)."""

    rng: np.random.Generator
    p: dict[str, Any]
    kind: str
    seed: int
    robot: RobotParams
    version: int = VERSION

    def u(self, key_or_range) -> float:
        lo, hi = self.p[key_or_range] if isinstance(key_or_range, str) else key_or_range
        return float(self.rng.uniform(lo, hi))

    def count(self, key: str) -> int:
        lo, hi = self.p[key]
        return int(self.rng.integers(lo, hi + 1))

    def chance(self, key: str) -> bool:
        return bool(self.rng.uniform() < self.p[key])

    def surface(self) -> str:
        x = self.rng.uniform()
        dark, glass = self.p["surface_dark"], self.p["surface_glass"]
        return SURFACES[1] if x < dark else SURFACES[2] if x < dark + glass else SURFACES[0]


def generate(kind: str, seed: int, robot: RobotParams | None = None,
             overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """One passable field document of ``kind`` from ``seed`` (see the module docstring)."""
    robot = (robot or RobotParams()).validate()
    p = parameters(kind, overrides)
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise GeneratorError(f"generator: 'seed' must be an integer ≥ 0, got {seed!r}")
    d = _Draw(np.random.default_rng([VERSION, seed, sorted(KINDS).index(kind)]), p, kind, seed, robot)
    radius = robot.body_width / 2 + p["margin"]
    from . import layout  # the shapes of each kind
    plan = layout.rubble(d, robot) if kind == "rubble" else layout.passage(d, robot)
    phi = _start_shape(d, robot, plan.walls)
    features = plan.features
    while True:
        try:
            doc = _document(kind, seed, p, robot, phi, plan, features, radius)
        except FieldError as exc:  # a drawn shape the loader refuses: a generator bug, said so
            raise GeneratorError(f"generator: {kind} seed {seed} drew an invalid field ({exc})"
                                 ) from exc
        if doc is not None:
            return doc
        if not features:
            raise GeneratorError(f"generator: {kind} seed {seed} has no passable layout "
                                 "even without features (widen 'width' or lower 'margin')")
        features = features[:-1]


def _document(kind, seed, p, robot, phi, plan, features, radius) -> dict[str, Any] | None:
    """The field document with ``features``, or None when the start or the head path fails."""
    obstacles = plan.walls + features
    head = [0.0, 0.0, math.pi]
    draft = {"name": f"{kind}-{seed}", "bounds": [0, 0, 1, 1], "robot": {"head": head, "phi": phi},
             "path": [[0.0, 0.0], plan.goal], "goal": {"center": plan.goal, "radius": 0.2},
             "obstacles": obstacles}
    fld = field_from_dict(draft)
    body = link_rectangles(fld.q0, robot)
    bounds = _bounds(obstacles, np.vstack([body.reshape(-1, 2), [plan.goal]]))
    if fld.world.at(0.0).rectangle_distances(body).min() < p["margin"]:
        return None
    found = head_path(fld.world, np.array(bounds), np.zeros(2), np.array(plan.goal), radius)
    if found is None:
        return None
    path = _round(found.points, 3).tolist()
    path[-1] = plan.goal
    placed: dict[str, int] = {}
    for o in features:  # labels are "<what> <k>"
        what = o["label"].rsplit(" ", 1)[0]
        placed[what] = placed.get(what, 0) + 1
    doc = {
        "name": f"{kind}-{seed}",
        "description": plan.describe(placed),
        "bounds": bounds,
        "robot": {"head": head, "phi": phi},
        "path": path,
        "goal": {"center": plan.goal, "radius": 0.2},
        "obstacles": obstacles,
        "generator": {"kind": kind, "seed": seed, "version": VERSION, "params": p,
                      "robot": {"n": robot.n, "l": robot.l, "body_width": robot.body_width},
                      "drawn": {**plan.drawn, "placed": placed},
                      "check": {"head_radius": round(radius, 4), "resolution": 0.02,
                                "head_path_clearance": round(found.clearance, 4)}},
    }
    field_from_dict(doc)  # the document as written must load
    return doc


def _start_shape(d: _Draw, robot: RobotParams, walls: list[dict[str, Any]]) -> list[float]:
    """A bent wave φ (rad), far from singular (det ÃᵀÃ > 0.1 over the n−1 wheeled links) and
    ``margin`` clear of the walls: the drawn amplitude, smaller if the passage is narrow."""
    pattern = [1, -1, -1, 1] if d.rng.uniform() < 0.5 else [1, -1]
    sign = 1.0 if d.rng.uniform() < 0.5 else -1.0
    amp = d.u([0.2, 0.35])
    world = field_from_dict({"name": "start", "bounds": [-1, -1, 1, 1],
                             "robot": {"head": [0, 0, 1], "phi": [1, 1]}, "path": [[0, 0], [1, 0]],
                             "goal": {"center": [1, 0], "radius": 1}, "obstacles": walls}).world
    while True:
        phi = [round(sign * amp * pattern[k % len(pattern)], 4) for k in range(robot.n - 1)]
        q = np.r_[0.0, 0.0, math.pi, phi]
        A, _ = constraint_rows(link_angles(q), robot.l)
        if np.linalg.det(A.T @ A) <= 0.1:
            raise GeneratorError(f"generator: {d.kind} seed {d.seed}: the start shape does not "
                                 "fit the passage without being nearly straight (singular)")
        if world.at(0.0).rectangle_distances(link_rectangles(q, robot)).min() >= d.p["margin"]:
            return phi
        amp *= 0.9


def _bounds(obstacles: list[dict], extra: np.ndarray) -> list[float]:
    pts = [extra]
    for o in obstacles:
        if o["type"] == "circle":
            c, r = np.array(o["center"]), o["radius"]
            pts.append(np.array([c - r, c + r]))
        elif o["type"] == "box":
            c, h = np.array(o["center"]), np.hypot(*o["size"]) / 2
            pts.append(np.array([c - h, c + h]))
        elif o["type"] == "segment":
            pts.append(np.array([o["a"], o["b"]]))
        else:
            pts.append(np.array(o["points"]))
        if "motion" in o:
            pts.append(np.array(o["motion"]["waypoints"]))
    allp = np.vstack(pts)
    lo, hi = allp.min(axis=0) - 0.15, allp.max(axis=0) + 0.15
    return _round(np.r_[lo, hi], 2).tolist()


def _round(a, digits: int) -> np.ndarray:
    return np.round(np.asarray(a, dtype=float), digits) + 0.0  # + 0.0: no "-0.0" in the file


def dumps(doc: dict[str, Any]) -> str:
    """The document as JSON, one obstacle per line (the same document gives the same bytes)."""
    lines = ["{"]
    keys = [k for k in doc if k != "obstacles"]
    for k in keys:
        lines.append(f"  {json.dumps(k)}: {json.dumps(doc[k], ensure_ascii=False)},")
    lines.append('  "obstacles": [')
    obs = [f"    {json.dumps(o, ensure_ascii=False)}" for o in doc["obstacles"]]
    lines.append(",\n".join(obs))
    lines.append("  ]")
    lines.append("}")
    return "\n".join(lines) + "\n"
