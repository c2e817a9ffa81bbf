"""Autonomy benchmark (docs/autonomy.md §6): plan time on a 10 m × 10 m map at 0.025 m
(budget ≤ 50 ms) and the head's local check per step, each beside its naive baseline.

Map: 400 × 400 cells of 0.025 m, as the SLAM hands it out (free cells p = 0.4, occupied
p = 0.9): an outer wall, three inner walls with doors that make the path wind, and 40
seeded boxes. The plan goes from one corner to the opposite one (29.3 m of path: the doors
make it wind).

* ``plan_ms``: the whole plan as the navigator runs it (``plan_job``: classification,
  inflation by a distance transform, the search on 0.05 m cells, post-smoothing);
  ``plan_fine_ms`` the same with the search on the map's own 0.025 m cells;
* ``search_fine_ms`` / ``search_fine_ref_ms``: the search alone on the 0.025 m grid, in C
  (scipy's Dijkstra) and as a plain Python A* with an octile heuristic on the same graph
  (``search_reference``); both give the same cost (the tests hold them to it);
* ``check_ms`` / ``check_ref_ms``: one local-check step (56 candidates × 10 poses) in a
  corridor with the map's cells and a second of link-sensor points around the head,
  vectorised with a k-d tree, and the same check in plain Python loops
  (``local_check_reference``).

Times are wall-clock medians; ``plan_cpu_ms``, ``plan_fine_cpu_ms`` and ``check_cpu_ms`` are
the same calls' median process CPU time, which a machine shared with other runs inflates far
less than the wall clock (the plan is single-threaded: on an idle core the two agree).
"""

from __future__ import annotations

import time

import numpy as np

from bench.timing import median_ms
from controller.navigation.grid import plan_grid
from controller.navigation.local_check import local_check, local_check_reference
from controller.navigation.params import NavParams
from controller.navigation.planner import _nearest_traversable, cell_costs, plan_to_goal, search_reference
from controller.navigation.planning import MapInput, plan_job

RES, N = 0.025, 400
FREE, OCC = 102, 229  # p = 0.4 and 0.9, as the SLAM's first free and hit updates leave them


def bench_map(seed: int = 0) -> np.ndarray:
    """(400, 400) uint8 map image of a 10 m × 10 m field (see the module docstring)."""
    rng = np.random.default_rng(seed)
    img = np.full((N, N), FREE, np.uint8)
    img[:4], img[-4:], img[:, :4], img[:, -4:] = OCC, OCC, OCC, OCC
    for k, x in enumerate((100, 200, 300)):  # inner walls, doors alternately low and high
        img[:, x:x + 3] = OCC
        door = slice(20, 60) if k % 2 == 0 else slice(340, 380)
        img[door, x:x + 3] = FREE
    for _ in range(40):
        r, c = rng.integers(10, N - 30, size=2)
        h, w = rng.integers(6, 24, size=2)
        img[r:r + h, c:c + w] = OCC
    img[8:30, 8:30] = FREE  # keep the start and the goal clear
    img[-30:-8, -30:-8] = FREE
    return img


def corridor_points(rng) -> tuple[np.ndarray, np.ndarray]:
    """Head pose and points around it: two walls of map cells 0.25 m either side and one
    second of link-sensor points (19 sensors at 30 Hz) scattered along them."""
    w = np.array([0.0, 0.0, np.pi])
    xs = np.arange(-1.5, 1.5, RES)
    walls = np.concatenate([np.stack([xs, np.full_like(xs, s * 0.25)], axis=1)
                            for s in (-1, 1)])
    sensed = np.stack([rng.uniform(-1.0, 0.3, 570), rng.choice([-0.25, 0.25], 570)
                       + rng.normal(0, 0.005, 570)], axis=1)
    pole = np.array([[0.16, 0.02]])
    return w, np.concatenate([walls, sensed, pole])


def bench_nav(quick: bool = False) -> dict:
    rep = 3 if quick else 15
    img = bench_map()
    m = MapInput(img, np.zeros(2), RES, 1)
    start, goal = np.array([0.45, 0.45]), np.array([9.55, 9.55])
    p = NavParams()
    radius = 0.05 + p.margin
    out = {}
    plan = plan_job("goal", m, start, goal, 0.1, radius, p)
    assert plan.ok, plan.message
    out["plan_length_m"] = round(plan.length, 2)
    out["plan_ms"] = round(median_ms(lambda: plan_job("goal", m, start, goal, 0.1, radius, p),
                                     rep), 2)
    out["plan_cpu_ms"] = round(median_ms(
        lambda: plan_job("goal", m, start, goal, 0.1, radius, p), rep, clock=time.process_time), 2)
    fine = p.updated(plan_resolution=RES)
    out["plan_fine_ms"] = round(median_ms(
        lambda: plan_job("goal", m, start, goal, 0.1, radius, fine), rep), 2)
    out["plan_fine_cpu_ms"] = round(median_ms(
        lambda: plan_job("goal", m, start, goal, 0.1, radius, fine), rep, clock=time.process_time), 2)
    g = plan_grid(img, (0.0, 0.0), RES, radius, RES, unknown="free")
    costs = cell_costs(g, p.clearance_soft, p.clearance_weight)
    s_rc = _nearest_traversable(g, start, 0.3, sight=True)  # the start plan_to_goal takes
    g_rc = _nearest_traversable(g, goal, 0.1)
    fast = plan_to_goal(g, start, goal, 0.1, p.clearance_soft, p.clearance_weight)
    ref_cost, _ = search_reference(g, costs, s_rc, g_rc)
    out["search_same_cost"] = bool(np.isclose(fast.cost, ref_cost, rtol=1e-9))
    out["search_fine_ms"] = round(median_ms(
        lambda: plan_to_goal(g, start, goal, 0.1, p.clearance_soft, p.clearance_weight), rep), 2)
    out["search_fine_ref_ms"] = round(median_ms(
        lambda: search_reference(g, costs, s_rc, g_rc), 1 if quick else 3, warmup=0), 1)
    rng = np.random.default_rng(1)
    w, pts = corridor_points(rng)
    args = (w, (0.05, 0.0), pts, 0.05, 0.05, p.speed, p.v_r_max, p.horizon, p.samples,
            p.check_margin, p.n_v, p.n_w)
    res = local_check(*args)
    out["check_points"] = int(len(pts))
    out["check_verdict"] = res.verdict
    out["check_ms"] = round(median_ms(lambda: local_check(*args), 20 if quick else 200), 3)
    out["check_cpu_ms"] = round(median_ms(lambda: local_check(*args), 20 if quick else 200,
                                          clock=time.process_time), 3)
    out["check_ref_ms"] = round(median_ms(lambda: local_check_reference(*args), 1 if quick
                                          else 3, warmup=0), 1)
    return out


if __name__ == "__main__":
    for k, v in bench_nav().items():
        print(f"{k:24s} {v}")
