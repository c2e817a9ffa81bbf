"""Field files (docs/design.md §7): load, validate, and find the shipped ones by name.

A field is one JSON object with keys ``name``, ``description``, ``bounds``, ``robot``
(``head`` = q[0:3], ``phi``), ``path``, ``goal``, ``obstacles`` and, for a generated field,
``generator`` (the parameters it was made from, :mod:`controller.world.generate`). Unknown
keys and bad geometry raise :class:`FieldError`, whose message names the key
(``obstacles[3] 'box B'.size``). The shipped fields live in
``controller/world/fields/<name>.json``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from controller.world import geometry as geo

FIELDS_DIR = Path(__file__).parent / "fields"

_TOP = {"name", "description", "bounds", "robot", "path", "goal", "obstacles", "generator"}
_REQUIRED_TOP = {"name", "bounds", "robot", "path", "goal", "obstacles"}
_COMMON = {"type", "label", "height", "motion", "surface"}
_SHAPE_KEYS = {"polygon": {"points"}, "segment": {"a", "b", "thickness"},
               "circle": {"center", "radius"}, "box": {"center", "size", "yaw"}}
_OPTIONAL = {"label", "height", "motion", "yaw", "surface"}
SURFACES = ("matte", "dark", "glass")
"""What an obstacle's surface is made of (docs/design.md §7); the sensor models read it."""


class FieldError(ValueError):
    """A field file is malformed; the message names the offending key."""


@dataclass(frozen=True)
class Field:
    """A validated field. Arrays are in the map frame (m, rad)."""

    name: str
    description: str
    bounds: np.ndarray
    """(4,) [xmin, ymin, xmax, ymax]."""
    head: np.ndarray
    """(3,) start q[0:3] = [x_1, y_1, θ_1]."""
    phi: np.ndarray
    """(n−1,) start yaw angles (rad)."""
    path: np.ndarray
    """(P, 2) the head path for the autopilot."""
    goal_center: np.ndarray
    goal_radius: float
    world: geo.World
    raw: dict[str, Any]
    """The JSON document as loaded (for recordings)."""

    @property
    def q0(self) -> np.ndarray:
        """(n+2,) start configuration."""
        return np.concatenate([self.head, self.phi])


def shipped_fields() -> list[str]:
    """Names of the fields that ship with the project."""
    return sorted(p.stem for p in FIELDS_DIR.glob("*.json"))


def load_field(name_or_path: str | Path) -> Field:
    """Load a shipped field by name (``"A"``) or any field file by path."""
    p = Path(name_or_path)
    if not p.suffix and (FIELDS_DIR / f"{p}.json").exists():
        p = FIELDS_DIR / f"{p}.json"
    if not p.exists():
        raise FieldError(f"no field '{name_or_path}' (shipped: {', '.join(shipped_fields())})")
    try:
        data = json.loads(p.read_text())
    except json.JSONDecodeError as exc:
        raise FieldError(f"field {p}: not valid JSON: {exc}") from exc
    return field_from_dict(data, source=str(p))


def field_from_dict(data: Any, source: str = "field") -> Field:
    """Validate a field document and build :class:`Field`."""
    def err(key: str, why: str) -> FieldError:
        return FieldError(f"{source}: '{key}' {why}")

    if not isinstance(data, dict):
        raise FieldError(f"{source}: the document must be a JSON object")
    for key in data:
        if key not in _TOP:
            raise err(key, "is not a known key")
    for key in sorted(_REQUIRED_TOP - data.keys()):
        raise err(key, "is missing")
    if not isinstance(data["name"], str):
        raise err("name", "must be a string")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise err("description", "must be a string")
    if "generator" in data and not (isinstance(data["generator"], dict)
                                    and isinstance(data["generator"].get("kind"), str)):
        raise err("generator", "must be an object with at least a 'kind' string")
    bounds = _array(data["bounds"], (4,), "bounds", err)
    if not (bounds[0] < bounds[2] and bounds[1] < bounds[3]):
        raise err("bounds", "must be [xmin, ymin, xmax, ymax] with xmin < xmax, ymin < ymax")

    robot = data["robot"]
    if not isinstance(robot, dict):
        raise err("robot", "must be an object")
    for key in robot:
        if key not in ("head", "phi"):
            raise err(f"robot.{key}", "is not a known key")
    for key in ("head", "phi"):
        if key not in robot:
            raise err(f"robot.{key}", "is missing")
    head = _array(robot["head"], (3,), "robot.head", err)
    phi = _array(robot["phi"], (-1,), "robot.phi", err)
    if len(phi) < 2:
        raise err("robot.phi", "needs n−1 ≥ 2 yaw angles")
    if np.all(np.abs(phi) < 1e-6):
        raise err("robot.phi", "is a straight body, which is singular: start bent")

    path = _array(data["path"], (-1, 2), "path", err)
    if len(path) < 2:
        raise err("path", "needs at least 2 points")
    goal = data["goal"]
    if not isinstance(goal, dict) or set(goal) != {"center", "radius"}:
        raise err("goal", "must be an object with exactly 'center' and 'radius'")
    goal_center = _array(goal["center"], (2,), "goal.center", err)
    goal_radius = _positive(goal["radius"], "goal.radius", err)

    if not isinstance(data["obstacles"], list):
        raise err("obstacles", "must be a list")
    obstacles = [_obstacle(o, i, err) for i, o in enumerate(data["obstacles"])]
    return Field(name=data["name"], description=description, bounds=bounds, head=head,
                 phi=phi, path=path, goal_center=goal_center, goal_radius=goal_radius,
                 world=geo.World(obstacles), raw=data)


def _obstacle(o: Any, i: int, err) -> geo.Obstacle:
    label = o.get("label", "") if isinstance(o, dict) else ""
    where = f"obstacles[{i}]" + (f" '{label}'" if label else "")
    if not isinstance(o, dict):
        raise err(where, "must be an object")
    kind = o.get("type")
    if kind not in _SHAPE_KEYS:
        raise err(f"{where}.type", f"must be one of {sorted(_SHAPE_KEYS)}, got {kind!r}")
    allowed = _COMMON | _SHAPE_KEYS[kind]
    for key in o:
        if key not in allowed:
            raise err(f"{where}.{key}", f"is not a known key for a {kind}")
    for key in sorted(_SHAPE_KEYS[kind] - _OPTIONAL - o.keys()):
        raise err(f"{where}.{key}", "is missing")
    if not isinstance(label, str):
        raise err(f"{where}.label", "must be a string")
    height = _positive(o.get("height", geo.DEFAULT_HEIGHT), f"{where}.height", err)
    motion = _motion(o["motion"], f"{where}.motion", err) if "motion" in o else None
    surface = o.get("surface", "matte")
    if surface not in SURFACES:
        raise err(f"{where}.surface", f"must be one of {', '.join(map(repr, SURFACES))}, "
                  f"got {surface!r}")
    kw = {"height": height, "label": label, "motion": motion, "surface": surface}
    if kind == "polygon":
        pts = _array(o["points"], (-1, 2), f"{where}.points", err)
        if len(pts) < 3 or abs(_area(pts)) < 1e-9:
            raise err(f"{where}.points", "must have ≥ 3 points enclosing a nonzero area")
        if self_intersecting(pts):
            raise err(f"{where}.points", "must not cross itself")
        return geo.polygon(pts, **kw)
    if kind == "segment":
        a = _array(o["a"], (2,), f"{where}.a", err)
        b = _array(o["b"], (2,), f"{where}.b", err)
        if np.linalg.norm(b - a) < 1e-9:
            raise err(f"{where}.b", "must differ from 'a'")
        return geo.segment(a, b, _positive(o["thickness"], f"{where}.thickness", err), **kw)
    if kind == "circle":
        center = _array(o["center"], (2,), f"{where}.center", err)
        return geo.circle(center, _positive(o["radius"], f"{where}.radius", err), **kw)
    center = _array(o["center"], (2,), f"{where}.center", err)
    size = _array(o["size"], (2,), f"{where}.size", err)
    if np.any(size <= 0):
        raise err(f"{where}.size", "must be two numbers > 0 (m)")
    yaw = _number(o.get("yaw", 0.0), f"{where}.yaw", err)
    return geo.box(center, size, yaw, **kw)


def _motion(m: Any, where: str, err) -> geo.Motion:
    if not isinstance(m, dict):
        raise err(where, "must be an object")
    for key in m:
        if key not in ("waypoints", "speed", "loop"):
            raise err(f"{where}.{key}", "is not a known key")
    for key in ("waypoints", "speed"):
        if key not in m:
            raise err(f"{where}.{key}", "is missing")
    wp = _array(m["waypoints"], (-1, 2), f"{where}.waypoints", err)
    if len(wp) < 1:
        raise err(f"{where}.waypoints", "needs at least one point")
    loop = m.get("loop", False)
    if not isinstance(loop, bool):
        raise err(f"{where}.loop", "must be true or false")
    return geo.Motion(waypoints=wp, speed=_positive(m["speed"], f"{where}.speed", err),
                      loop=loop)


def _number(v: Any, key: str, err) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise err(key, f"must be a finite number, got {v!r}")
    return float(v)


def _positive(v: Any, key: str, err) -> float:
    x = _number(v, key, err)
    if x <= 0:
        raise err(key, f"must be > 0, got {v!r}")
    return x


def _array(v: Any, shape: tuple[int, ...], key: str, err) -> np.ndarray:
    try:
        a = np.asarray(v, dtype=float)
    except (TypeError, ValueError):
        raise err(key, "must be numbers") from None
    ok = a.ndim == len(shape) and all(s in (-1, d) for s, d in zip(shape, a.shape, strict=True))
    if not ok or a.dtype == object:
        want = " × ".join("N" if s == -1 else str(s) for s in shape)
        raise err(key, f"must be an array of shape {want}, got {np.shape(v)}")
    if not np.all(np.isfinite(a)):
        raise err(key, "must be finite numbers")
    return a


def _area(p: np.ndarray) -> float:
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def self_intersecting(p: np.ndarray) -> bool:
    """True when the closed polygon ``p`` (M, 2) has two edges that cross (not adjacent)."""
    a, b = p, np.roll(p, -1, axis=0)
    m = len(p)
    hit = geo.segments_intersect(a[:, None], b[:, None], a[None], b[None])
    idx = np.arange(m)
    adjacent = (np.abs(idx[:, None] - idx[None]) <= 1) | (np.abs(idx[:, None] - idx[None])
                                                           == m - 1)
    return bool(np.any(hit & ~adjacent))
