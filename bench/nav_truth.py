"""The planner on the fields' true geometry: ``python -m bench.nav_truth DIR_OR_FIELDS...``
(docs/autonomy.md §8.2).

For each field, a perfect map (every obstacle at least as tall as the laser plane, 0.08 m,
rasterised at 0.025 m: a cell is occupied when an obstacle comes within half a cell of its
centre), the start's body stamped as the navigator stamps it, the default navigation
parameters, and one plan from the start to the field's goal. It says how many goals the
planner can reach at all before any sensing, SLAM or control error: an upper bound for
``snake-console goals`` on the same fields. One line per field (name, plan status, the
generator's ``head_path_clearance`` when the field has one, the reason), then the count.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from controller.navigation.navigator import Navigator
from controller.navigation.params import NavParams
from controller.navigation.planning import MapInput, body_points, plan_job
from controller.world.field import Field, load_field

RES = 0.025
LASER_HEIGHT = 0.08


def true_map(fld: Field, res: float = RES, height: float = LASER_HEIGHT) -> MapInput:
    """The field's obstacles at t = 0 that are at least ``height`` tall as a map image."""
    x0, y0, x1, y1 = fld.bounds
    xs, ys = np.arange(x0, x1, res) + res / 2, np.arange(y0, y1, res) + res / 2
    X, Y = np.meshgrid(xs, ys)
    tall = np.array([o.height >= height for o in fld.world.obstacles])
    img = np.full(X.shape, 51, np.uint8)  # free: occupancy 0.2
    if tall.any():
        d = fld.world.at(0.0).point_distances(np.stack([X.ravel(), Y.ravel()], axis=1))
        img[(d[:, tall].min(axis=1) <= res / 2).reshape(X.shape)] = 255
    return MapInput(img, np.array([x0, y0], float), res, 1)


def plan_on_truth(fld: Field, params: NavParams | None = None, half_length: float = 0.05,
                  half_width: float = 0.05):
    """The navigator's first plan on :func:`true_map` from the field's start to its goal."""
    nav = Navigator(half_length, half_width, params or NavParams())
    q = fld.q0
    return plan_job("goal", true_map(fld), q[:2], np.asarray(fld.goal_center, float),
                    nav.params.goal_tolerance, nav.radius, nav.params, None,
                    body_points(q, half_length), nav.body_radius, nav.snap)


def main(paths: list[str]) -> int:
    files = [f for p in map(Path, paths) for f in (sorted(p.glob("*.json")) if p.is_dir() else [p])]
    ok = 0
    for f in files:
        fld = load_field(f)
        plan = plan_on_truth(fld)
        ok += plan.ok
        clearance = ((fld.raw.get("generator") or {}).get("check") or {}).get("head_path_clearance")
        print(f"{fld.name:16s} {plan.status:8s} head_path_clearance={clearance} {plan.message}")
    print(f"{ok} of {len(files)} goals have a plan on the true geometry")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:] or ["controller/world/fields"]))
