"""Shapes of the generated fields (:mod:`controller.world.generate`), map frame (m).

Every field starts with the head at the origin facing +x (θ_1 = π) and the body trailing
toward −x, inside a passage that reaches ``2 l n + 0.35`` m behind the head. A *passage*
(corridor, zigzag, pipe, moving) is a centreline of straight legs joined by bends, walled on
both sides (inner faces ``width / 2`` from the centreline, mitred at the bends); *rubble* is a
walled area strewn with blocks, cylinders and crates. Features (boxes, poles, thin walls, low
boxes, moving boxes) are obstacle documents in the field file format; the generator drops
them, last first, until the field is passable.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..robot import RobotParams
from .field import self_intersecting

WALL = 0.05
"""Wall thickness (m)."""
END_ROOM = 0.35
"""Passage (m) beyond the goal centre."""
AHEAD = 0.35
"""Features start this far (m) ahead of the head, so the start shape is clear of them."""


@dataclass
class Plan:
    """A field's layout before the passability check."""

    walls: list[dict[str, Any]]
    features: list[dict[str, Any]]
    goal: list[float]
    drawn: dict[str, Any]
    """What was drawn (widths, bends, open ends), for the ``generator`` record."""
    title: str
    notes: list[str] = field(default_factory=list)

    def describe(self, placed: dict[str, int]) -> str:
        parts = [f"{k} {v}" for k, v in sorted(placed.items())]
        return (f"{self.title}. " + "; ".join(self.notes)
                + (". Features: " + ", ".join(parts) if parts else ". No features") + ".")


def _r(x) -> Any:
    """Round to 0.1 mm for the file (lists stay lists)."""
    a = np.round(np.asarray(x, dtype=float), 4) + 0.0
    return a.tolist() if a.ndim else float(a)


def _segment(a, b, thickness, label, surface, extend=0.0, **kw) -> dict[str, Any]:
    a, b = np.asarray(a, float), np.asarray(b, float)
    u = (b - a) / np.linalg.norm(b - a)
    return {"type": "segment", "a": _r(a - extend * u), "b": _r(b + extend * u),
            "thickness": thickness, "label": label, "surface": surface, **kw}


def _unit(h: float) -> np.ndarray:
    return np.array([math.cos(h), math.sin(h)])


def _left(h: float) -> np.ndarray:
    return np.array([-math.sin(h), math.cos(h)])


def _intersect(p, u, q, v) -> np.ndarray:
    """Where the line p + s u meets the line q + t v (they are never parallel here)."""
    m = np.array([u, -v]).T
    s, _ = np.linalg.solve(m, q - p)
    return p + s * u


def passage(d, robot: RobotParams) -> Plan:
    """A walled passage (corridor, zigzag, pipe or moving) from the draws ``d``."""
    rng = d.rng
    legs = d.count("legs")
    length = d.u("length")
    weights = rng.uniform(0.6, 1.4, legs)
    L = length * weights / weights.sum()
    widths = [d.u("width") for _ in range(legs)]
    zig = 1.0 if rng.uniform() < 0.5 else -1.0
    bends = []
    for k in range(legs - 1):
        sign = zig * (-1) ** k if d.kind == "zigzag" else _side(d)
        bends.append(sign * d.u("bend_deg"))
    heading = [0.0]
    for b in bends:
        heading.append(heading[-1] + math.radians(b))
    verts = [np.zeros(2)]
    for k in range(legs):
        verts.append(verts[-1] + L[k] * _unit(heading[k]))
    goal = verts[-1].copy()
    back = 2 * robot.l * robot.n + 0.35
    line = [np.array([-back, 0.0])] + verts[1:-1] + [goal + END_ROOM * _unit(heading[-1])]
    open_back, open_end = d.chance("open_back"), d.chance("open_end")

    movers, gaps = _movers(d, verts, L, heading, widths)
    walls: list[dict[str, Any]] = []
    rails = {}
    for side, name in ((1.0, "left"), (-1.0, "right")):
        off = [side * (w / 2 + WALL / 2) for w in widths]
        pts = [line[0] + off[0] * _left(heading[0])]
        for k in range(1, legs):
            pts.append(_intersect(line[k] + off[k - 1] * _left(heading[k - 1]), _unit(heading[k - 1]),
                                  line[k] + off[k] * _left(heading[k]), _unit(heading[k])))
        pts.append(line[-1] + off[-1] * _left(heading[-1]))
        rails[side] = pts
        for k in range(legs):
            pieces = [(pts[k], pts[k + 1])]
            for g_side, g_leg, g_mid, g_half in gaps:
                if g_side == side and g_leg == k:
                    u = _unit(heading[k])
                    a, b = pieces.pop()
                    pieces += [(a, g_mid - g_half * u), (g_mid + g_half * u, b)]
            for a, b in pieces:
                walls.append(_segment(a, b, WALL, f"{name} wall {len(walls)}", d.surface(),
                                      extend=WALL / 2))
    if not open_back:
        walls.append(_segment(rails[1.0][0], rails[-1.0][0], WALL, "back wall", d.surface(),
                              extend=WALL / 2))
    if not open_end:
        walls.append(_segment(rails[1.0][-1], rails[-1.0][-1], WALL, "end wall", d.surface(),
                              extend=WALL / 2))
    frames = _frames(verts, L, heading, widths)
    features = movers + _features(d, frames)
    drawn = {"legs": legs, "leg_lengths": _r(L), "widths": _r(widths), "bends_deg": _r(bends),
             "open_back": open_back, "open_end": open_end}
    notes = [f"{legs} leg{'s' if legs > 1 else ''} ({', '.join(f'{x:.2f}' for x in L)} m)",
             f"widths {min(widths):.2f}-{max(widths):.2f} m",
             "bends " + (", ".join(f"{b:+.0f}°" for b in bends) if bends else "none"),
             ("open back" if open_back else "closed back") + ", "
             + ("open end" if open_end else "closed end")]
    return Plan(walls=walls, features=features, goal=_r(goal), drawn=drawn,
                title=f"Generated {d.kind} (seed {d.seed}, generator v{d.version})", notes=notes)


def _frames(verts, L, heading, widths):
    """Where a feature may go: (leg, first and last arc length (m), width) per leg."""
    out = []
    for k in range(len(L)):
        lo = AHEAD if k == 0 else 0.05
        if L[k] - 0.05 > lo:
            out.append((verts[k], heading[k], lo, L[k] - 0.05, widths[k]))
    return out


def _pick(d, frames):
    """A random point on the centreline: (centre (2,), heading, left normal, width)."""
    span = np.array([f[3] - f[2] for f in frames])
    k = int(d.rng.choice(len(frames), p=span / span.sum()))
    v, h, lo, hi, w = frames[k]
    return v + d.u([lo, hi]) * _unit(h), h, _left(h), w


def _side(d) -> float:
    return 1.0 if d.rng.uniform() < 0.5 else -1.0


def _features(d, frames) -> list[dict[str, Any]]:
    out: list[dict[str, Any]] = []
    if not frames:
        return out
    for j in range(d.count("boxes")):
        c, h, n, w = _pick(d, frames)
        s, along, into = _side(d), d.u([0.15, 0.4]), d.u([0.15, 0.4]) * w
        out.append({"type": "box", "center": _r(c + s * n * (w / 2 - into / 2 + 0.01)),
                    "size": _r([along, into + 0.02]), "yaw": _r(h), "label": f"box {j + 1}",
                    "surface": d.surface()})
    for j in range(d.count("poles")):
        c, h, n, w = _pick(d, frames)
        r = d.u([0.008, 0.025])
        out.append({"type": "circle", "center": _r(c + _side(d) * n * (w / 2 - d.u([0.06, 0.25]))),
                    "radius": _r(r), "label": f"pole {j + 1}", "surface": d.surface()})
    for j in range(d.count("thin_walls")):
        c, h, n, w = _pick(d, frames)
        s = _side(d)
        root = c + s * n * (w / 2 + 0.01)
        tip_dir = -s * n @ _rot(math.radians(d.u([-30.0, 30.0]))).T
        out.append(_segment(root, root + d.u([0.15, 0.45]) * w * tip_dir, 0.005,
                            f"thin wall {j + 1}", d.surface()))
    for j in range(d.count("low_boxes")):
        c, h, n, w = _pick(d, frames)
        out.append(_low_box(d, c + n * d.u([-w / 2 + 0.05, w / 2 - 0.05]), j))
    return out


def _low_box(d, center, j: int) -> dict[str, Any]:
    return {"type": "box", "center": _r(center), "size": _r([d.u([0.1, 0.3]), d.u([0.08, 0.25])]),
            "yaw": _r(d.u([-math.pi / 2, math.pi / 2])), "height": _r(d.u("low_height")),
            "label": f"low box {j + 1}", "surface": d.surface()}


def _rot(a: float) -> np.ndarray:
    return np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])


def _movers(d, verts, L, heading, widths):
    """Boxes that slide in through a gap in a wall toward the centreline, stop short of it
    (near face ``head radius`` + 0.02–0.15 m from it), and go back out (loop)."""
    movers, gaps = [], []
    radius = d.robot.body_width / 2 + d.p["margin"]
    for j in range(d.count("movers")):
        ok = [k for k in range(len(L)) if L[k] > 0.9]
        if not ok:
            break
        k = int(d.rng.choice(ok))
        lo = max(0.25 * L[k], AHEAD + 0.3 if k == 0 else 0.25 * L[k])
        if lo >= 0.8 * L[k]:
            continue
        h, w, s = heading[k], widths[k], _side(d)
        c = verts[k] + d.u([lo, 0.8 * L[k]]) * _unit(h)
        size = d.u([0.2, 0.35])
        stop = d.u([radius + 0.02, max(radius + 0.03, min(radius + 0.15, w / 2 - 0.05))])
        n = _left(h)
        start = c + s * n * (w / 2 + WALL + size / 2 + 0.05)
        end = c + s * n * (stop + size / 2)
        movers.append({"type": "box", "center": _r(start), "size": _r([size, size]), "yaw": _r(h),
                       "label": f"moving box {j + 1}", "surface": d.surface(),
                       "motion": {"waypoints": [_r(end)], "speed": _r(d.u("mover_speed")),
                                  "loop": True}})
        gaps.append((s, k, c + s * n * (w / 2 + WALL / 2), size / 2 + 0.06))
    return movers, gaps


def _crate(rng: np.random.Generator, c: np.ndarray) -> list:
    """A crate's four corners (m, rounded as written) round ``c``: corners at sorted random
    angles, radii 0.1–0.22 m. Four corners whose angles span less than π can make a polygon
    that crosses itself (the closing edge cuts another), which the field loader refuses: such
    a draw is drawn again from the same generator, so a seed still gives one field, and every
    field whose first draw was simple is unchanged."""
    while True:
        ang = np.sort(rng.uniform(0, 2 * math.pi, 4))
        rad = rng.uniform(0.1, 0.22, 4)
        pts = _r(c + np.stack([rad * np.cos(ang), rad * np.sin(ang)], axis=1))
        if not self_intersecting(np.asarray(pts)):
            return pts


def rubble(d, robot: RobotParams) -> Plan:
    """A walled area with rubble between the start (west) and the goal (east)."""
    rng = d.rng
    lx, wy = d.u("length"), d.u("area_width")
    back = 2 * robot.l * robot.n + 0.35
    x0, x1, y0, y1 = -back, lx + END_ROOM, -wy / 2, wy / 2
    goal = np.array([lx, d.u([-wy / 4, wy / 4])])
    open_back, open_end = d.chance("open_back"), d.chance("open_end")
    h = WALL / 2
    walls = [_segment([x0, y0 - h], [x1, y0 - h], WALL, "south wall", d.surface(), extend=h),
             _segment([x0, y1 + h], [x1, y1 + h], WALL, "north wall", d.surface(), extend=h)]
    if not open_back:
        walls.append(_segment([x0 - h, y0], [x0 - h, y1], WALL, "back wall", d.surface(), extend=h))
    if not open_end:
        walls.append(_segment([x1 + h, y0], [x1 + h, y1], WALL, "end wall", d.surface(), extend=h))

    def spot() -> np.ndarray:
        return np.array([d.u([AHEAD + 0.1, lx - 0.05]), d.u([y0 + 0.05, y1 - 0.05])])

    features: list[dict[str, Any]] = []
    for j in range(d.count("pieces")):
        c, what = spot(), int(rng.integers(3))
        height = _r(d.u([0.15, 0.4]))
        if what == 0:
            features.append({"type": "box", "center": _r(c), "size": _r([d.u([0.15, 0.5]),
                             d.u([0.1, 0.4])]), "yaw": _r(d.u([0.0, math.pi])), "height": height,
                             "label": f"block {j + 1}", "surface": d.surface()})
        elif what == 1:
            features.append({"type": "circle", "center": _r(c), "radius": _r(d.u([0.05, 0.15])),
                             "height": height, "label": f"cylinder {j + 1}", "surface": d.surface()})
        else:
            features.append({"type": "polygon", "points": _crate(rng, c), "height": height,
                             "label": f"crate {j + 1}", "surface": d.surface()})
    for j in range(d.count("poles")):
        features.append({"type": "circle", "center": _r(spot()), "radius": _r(d.u([0.008, 0.025])),
                         "label": f"pole {j + 1}", "surface": d.surface()})
    for j in range(d.count("thin_walls")):
        a = spot()
        b = a + d.u([0.2, 0.5]) * _unit(d.u([0.0, math.pi]))
        features.append(_segment(a, b, 0.005, f"thin wall {j + 1}", d.surface()))
    for j in range(d.count("low_boxes")):
        features.append(_low_box(d, spot(), j))
    drawn = {"area": _r([lx + END_ROOM + back, wy]), "open_back": open_back, "open_end": open_end}
    notes = [f"a {x1 - x0:.1f} × {wy:.1f} m walled area", "goal "
             f"{lx:.2f} m ahead", ("open back" if open_back else "closed back") + ", "
             + ("open end" if open_end else "closed end")]
    return Plan(walls=walls, features=features, goal=_r(goal), drawn=drawn,
                title=f"Generated rubble (seed {d.seed}, generator v{d.version})", notes=notes)
