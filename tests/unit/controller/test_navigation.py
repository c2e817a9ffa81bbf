"""The head's planner, local check and exploration on hand-made grids (docs/autonomy.md).

Grids are drawn as text: ``#`` an occupied cell, ``.`` a free one, ``?`` one the map never
saw. Row 0 of the text is the top (largest y), as on paper; the map image is in ROS order.
"""

from __future__ import annotations

import numpy as np
import pytest

from controller.navigation.grid import UNKNOWN_VALUE, plan_grid
from controller.navigation.local_check import BLOCKED, CLEAR, STEERED, arcs, local_check, rect_distance
from controller.navigation.navigator import Navigator
from controller.navigation.params import NavParams
from controller.navigation.paths import path_blocked
from controller.navigation.planner import (
    cell_costs,
    plan_to_frontier,
    plan_to_goal,
    search_reference,
)
from controller.navigation.planning import MapInput, plan_job
from controller.robot import ConfigError

RES = 0.05
FREE_V, OCC_V = 51, 255  # occupancy 0.2 and 1.0 (× 255)


def image(text: str) -> np.ndarray:
    rows = [r.strip() for r in text.strip().splitlines()]
    lut = {"#": OCC_V, ".": FREE_V, "?": UNKNOWN_VALUE}
    return np.array([[lut[ch] for ch in r] for r in rows[::-1]], np.uint8)


def centre(img: np.ndarray, r: int, c: int) -> np.ndarray:
    """Map point (m) of the centre of text cell (r from the top, c)."""
    return np.array([(c + 0.5) * RES, (img.shape[0] - 1 - r + 0.5) * RES])


def occupied_squares(img: np.ndarray) -> np.ndarray:
    """(K, 2) lower-left corners (m) of the occupied cells."""
    rows, cols = np.nonzero(img > 0.75 * 255)
    return np.stack([cols, rows], axis=1) * RES


def distance_to_squares(pts: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """Exact distance (m) from points (P, 2) to the nearest of the RES squares."""
    lo, hi = corners[None], corners[None] + RES
    d = np.maximum(np.maximum(lo - pts[:, None], pts[:, None] - hi), 0.0)
    return np.min(np.hypot(d[..., 0], d[..., 1]), axis=1)


def densify(path: np.ndarray, step: float = 0.005) -> np.ndarray:
    out = [path[:1]]
    for a, b in zip(path[:-1], path[1:], strict=True):
        n = max(2, int(np.ceil(np.linalg.norm(b - a) / step)) + 1)
        out.append(a + np.linspace(0, 1, n)[1:, None] * (b - a))
    return np.concatenate(out)


def grid_of(img, radius=0.075, unknown="free", plan_res=RES):
    return plan_grid(img, (0.0, 0.0), RES, radius, plan_res, unknown=unknown)


OPEN = "\n".join(["." * 30] * 12)
WALL_WITH_GAP = """
..............................
..............................
..............................
..............................
..............#...............
..............#...............
..............#...............
..............#...............
..............#...............
..............#...............
..............#...............
..............................
..............................
"""


def test_open_grid_gives_the_straight_line():
    img = image(OPEN)
    g = grid_of(img, radius=0.05)
    a, b = centre(img, 6, 3), centre(img, 6, 26)
    plan = plan_to_goal(g, a, b, 0.1, clearance_soft=0.0, clearance_weight=0.0)
    assert plan.ok
    assert len(plan.path) == 2  # smoothed to one segment
    assert plan.length == pytest.approx(np.linalg.norm(b - a), abs=1e-9)


def test_search_is_the_shortest_path_of_the_grid_graph():
    """The fast search's grid cost equals a plain Python A* over the same graph, on random
    hand grids with and without the clearance cost."""
    rng = np.random.default_rng(3)
    for k in range(12):
        img = np.full((24, 30), FREE_V, np.uint8)
        for _ in range(10):
            r, c = rng.integers(0, 24), rng.integers(0, 30)
            img[r:r + rng.integers(1, 6), c:c + rng.integers(1, 6)] = OCC_V
        g = grid_of(img, radius=0.04)
        free = np.argwhere(g.traversable)
        s, t = free[rng.integers(len(free))], free[rng.integers(len(free))]
        weight = 0.0 if k % 2 else 3.0
        costs = cell_costs(g, 0.3, weight)
        ref, cells = search_reference(g, costs, s, t)
        plan = plan_to_goal(g, g.center_of(s), g.center_of(t), 0.01, 0.3, weight, snap=0.01)
        if not np.isfinite(ref):
            assert plan.status == "no_path"
            continue
        assert plan.ok, plan.message
        assert plan.cost == pytest.approx(ref, rel=1e-9, abs=1e-12)


@pytest.mark.parametrize("weight", [0.0, 2.0])  # 0: the shortest path hugs the inflated corner
def test_path_goes_through_the_gap_and_keeps_the_inflation_margin(weight):
    img = image(WALL_WITH_GAP)
    radius = 0.05 + 0.03  # half-width 0.05 m + margin 0.03 m
    g = grid_of(img, radius=radius)
    a, b = centre(img, 7, 4), centre(img, 7, 25)
    plan = plan_to_goal(g, a, b, 0.1, clearance_soft=0.3, clearance_weight=weight)
    assert plan.ok, plan.message
    pts = densify(plan.path)
    d = distance_to_squares(pts, occupied_squares(img))
    assert d.min() >= radius - 1e-9, d.min()
    if weight == 0.0:  # and it does come close to the margin: the inflation is what holds it
        assert d.min() < radius + RES, d.min()
    # it went around the wall's end (the gap at the top or the bottom)
    wall_x = 14 * RES
    crossing = pts[np.argmin(np.abs(pts[:, 0] - (wall_x + RES / 2)))]
    assert crossing[1] > centre(img, 4, 0)[1] or crossing[1] < centre(img, 10, 0)[1]
    # and the path is not much longer than the shortest way round the wall's end
    top = np.array([wall_x + RES / 2, centre(img, 4, 0)[1] + RES / 2 + radius])
    shortest = np.linalg.norm(top - a) + np.linalg.norm(b - top)
    assert plan.length < 1.35 * shortest


def test_smoothing_never_trades_away_the_clearance_of_the_grid_path():
    """A grid path that keeps well away from a block (here drawn by hand, as the clearance
    cost would) is shortened only by segments at least as far from the block, up to c_soft:
    a line of sight alone would cut close past the block's corner."""
    from controller.navigation.planner import smooth

    img = np.full((40, 40), FREE_V, np.uint8)
    img[18:22, 18:22] = OCC_V  # a 0.2 m block in the middle
    g = grid_of(img, radius=0.05)
    way = [(20, 2), (36, 2), (36, 37), (20, 37)]  # up, across, down: ≥ 0.4 m from the block
    cells = []
    for (r0, c0), (r1, c1) in zip(way[:-1], way[1:], strict=True):
        n = max(abs(r1 - r0), abs(c1 - c0))
        cells += [(r0 + (r1 - r0) * k // n, c0 + (c1 - c0) * k // n) for k in range(n)]
    cells.append(way[-1])
    flat = np.array([r * g.shape[1] + c for r, c in cells])
    c_soft = 0.3
    assert np.minimum(g.clearance.ravel()[flat], c_soft).min() == pytest.approx(c_soft)
    keep = smooth(g, flat, c_soft)
    assert len(keep) < len(flat) / 4  # it did shorten the path
    path = g.center_of(np.stack(np.divmod(flat[keep], g.shape[1]), axis=1))
    d = distance_to_squares(densify(path), occupied_squares(img))
    assert d.min() >= c_soft - RES, d.min()  # within the half-cell sampling of the check


def test_no_path_is_reported_with_its_reason():
    closed = WALL_WITH_GAP.replace("..............................",
                                   "..............#...............")
    img = image(closed)
    g = grid_of(img)
    plan = plan_to_goal(g, centre(img, 7, 4), centre(img, 7, 25), 0.1, 0.3, 2.0)
    assert plan.status == "no_path" and "cannot be reached" in plan.message
    # a goal inside the wall
    plan = plan_to_goal(g, centre(img, 7, 4), centre(img, 7, 14), 0.05, 0.3, 2.0)
    assert plan.status == "no_path" and "inside an obstacle" in plan.message


def test_a_gap_narrower_than_the_inflated_head_is_no_path():
    text = """
    ###############
    ...............
    ...............
    #######.#######
    ...............
    ...............
    ###############
    """
    img = image(text)
    a, b = centre(img, 1, 7), centre(img, 5, 7)
    # the gap is one 0.05 m cell: the 0.1 m wide head cannot pass it
    assert plan_to_goal(grid_of(img, radius=0.05), a, b, 0.05, 0.0, 0.0).status == "no_path"
    wide = text.replace("#######.#######", "######...######")
    img = image(wide)  # 0.15 m: passes with a 0.06 m inflation radius, not with 0.08 m
    assert plan_to_goal(grid_of(img, radius=0.06), a, b, 0.05, 0.0, 0.0).ok
    assert plan_to_goal(grid_of(img, radius=0.08), a, b, 0.05, 0.0, 0.0).status == "no_path"


def test_unknown_cells_are_treated_as_configured():
    text = """
    ..........................
    ..........................
    ..........????????........
    ..........????????........
    ##########????????########
    ..........????????........
    ..........????????........
    """
    img = image(text)
    a, b = centre(img, 0, 2), centre(img, 6, 2)
    free = plan_to_goal(grid_of(img, unknown="free"), a, b, 0.05, 0.0, 0.0)
    assert free.ok  # straight through the unknown block
    assert plan_to_goal(grid_of(img, unknown="occupied"), a, b, 0.05, 0.0, 0.0).status == "no_path"


def test_exploration_goes_to_the_nearest_frontier_and_ends_when_none_is_left():
    text = """
    ##########################
    #........................#
    #........................#
    #.......................??
    #.......................??
    #........................#
    ##########################
    """
    img = image(text)
    g = grid_of(img, radius=0.05, unknown="untraversable")
    plan = plan_to_frontier(g, centre(img, 3, 3), 0.05, 0.0, 0.0)
    assert plan.ok and plan.reachable == 1
    assert plan.target[0] > centre(img, 0, 22)[0]  # at the open end on the right
    closed = image(text.replace("??", "##"))
    plan = plan_to_frontier(grid_of(closed, radius=0.05, unknown="untraversable"),
                            centre(closed, 3, 3), 0.05, 0.0, 0.0)
    assert plan.status == "no_path" and plan.frontiers == 0


def two_rooms(gap_rows: range) -> np.ndarray:
    """A left room and a right one whose far side is open (unknown), joined by a gap."""
    rows = []
    for r in range(10):
        if r in (0, 9):
            rows.append("#" * 30)
            continue
        door = "." if r in gap_rows else "#"
        end = "???" if 3 <= r <= 6 else "###"
        rows.append("#" + "." * 12 + door + "." * 13 + end)
    return image("\n".join(rows))


def test_a_frontier_behind_a_gap_too_narrow_is_not_reachable():
    img = two_rooms(range(4, 5))  # one cell: the 0.1 m wide head cannot pass
    g = grid_of(img, radius=0.05, unknown="untraversable")
    plan = plan_to_frontier(g, centre(img, 4, 5), 0.05, 0.0, 0.0)
    assert plan.status == "no_path" and plan.frontiers == 1 and plan.reachable == 0
    img = two_rooms(range(3, 6))  # three cells: it can
    plan = plan_to_frontier(grid_of(img, radius=0.05, unknown="untraversable"),
                            centre(img, 4, 5), 0.05, 0.0, 0.0)
    assert plan.ok and plan.target[0] > centre(img, 0, 20)[0]


# -- the local check ------------------------------------------------------------------------
L, HW = 0.05, 0.05  # the head: 0.1 m long, 0.1 m wide


def pole(center, r=0.015, n=24):
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.asarray(center) + r * np.stack([np.cos(a), np.sin(a)], axis=1)


def arc_clearance(w, cmd, pts, horizon=2.0, v_max=0.05):
    """True clearance (m) of the head along the command's arc, finely sampled."""
    span = v_max * horizon / cmd[0] if cmd[0] > 0 else horizon
    poses = arcs(np.asarray(w, float), np.array([cmd], float), np.linspace(0, span, 400))[0]
    return rect_distance(poses, pts, L, HW).min()


def test_nothing_near_lets_the_command_through():
    w = np.array([0.0, 0.0, np.pi])
    r = local_check(w, (0.05, 0.1), pole([2.0, 2.0]), L, HW, 0.05, 0.4)
    assert r.verdict == CLEAR and (r.v_t, r.v_r) == (0.05, 0.1)


@pytest.mark.parametrize("ahead", [0.12, 0.14, 0.16])  # within the 0.1 m checked ahead
def test_a_pole_on_the_path_is_steered_around_or_stops_the_head(ahead):
    w = np.array([0.0, 0.0, np.pi])  # facing +x: the pole straight ahead
    pts = pole([ahead, 0.0])
    r = local_check(w, (0.05, 0.0), pts, L, HW, 0.05, 0.4, margin=0.02)
    assert r.verdict in (STEERED, BLOCKED)
    assert arc_clearance(w, (0.05, 0.0), pts) == 0.0  # the command asked for hits it
    if r.verdict == STEERED:
        assert arc_clearance(w, (r.v_t, r.v_r), pts) >= 0.02 - 1e-3
    else:
        assert (r.v_t, r.v_r) == (0.0, 0.0)


def test_the_check_never_lets_the_head_drive_into_a_seen_point():
    """Random clutter and random commands: whatever is chosen keeps the margin (or does not
    approach a point already within it)."""
    rng = np.random.default_rng(7)
    w = np.array([0.0, 0.0, np.pi])
    for _ in range(40):
        pts = rng.uniform([-0.1, -0.3], [0.4, 0.3], size=(rng.integers(1, 30), 2))
        pts = pts[rect_distance(w[None], pts, L, HW)[0] > 0.03]
        if len(pts) == 0:
            continue
        want = (rng.uniform(0, 0.05), rng.uniform(-0.4, 0.4))
        r = local_check(w, want, pts, L, HW, 0.05, 0.4, margin=0.02, samples=20)
        if (r.v_t, r.v_r) != (0.0, 0.0):
            # sampled at 20 poses in the check, 400 here: allow what lies between samples
            assert arc_clearance(w, (r.v_t, r.v_r), pts) > 0.02 - 0.006, (want, r)


def test_a_point_behind_the_head_does_not_block_driving_away():
    w = np.array([0.0, 0.0, np.pi])  # facing +x; link 2 trails toward −x
    own = np.array([[-0.06, 0.0], [-0.055, 0.03]])  # within the margin, behind the head
    r = local_check(w, (0.05, 0.0), own, L, HW, 0.05, 0.4, margin=0.02)
    assert r.verdict == CLEAR


# -- the navigator and its parameters -------------------------------------------------------
def corridor_map(blocked: bool = False) -> MapInput:
    img = np.full((40, 120), FREE_V, np.uint8)
    img[:2], img[-2:] = OCC_V, OCC_V
    if blocked:
        img[10:30, 60:62] = OCC_V
    return MapInput(img, np.zeros(2), RES, 2 if blocked else 1)


def test_navigator_replans_when_the_map_changes_along_its_path():
    nav = Navigator(L, HW, NavParams(plan_resolution=RES))
    nav.start_goal((5.5, 1.0))
    w = np.array([0.5, 1.0, np.pi])
    cmd = nav.update(0.0, w, np.zeros((0, 2)), corridor_map())
    assert nav.report.state == "driving" and cmd[0] > 0
    first = nav.report.plan.copy()
    assert np.ptp(first[:, 1]) < 1e-6  # straight down the corridor
    nav.update(0.05, w, np.zeros((0, 2)), corridor_map(blocked=True))
    assert nav.report.replans == 1 and nav.report.plan_version == 2
    assert not path_blocked(corridor_map(blocked=True), nav.report.plan, nav.radius, 0.75)
    assert np.ptp(nav.report.plan[:, 1]) > 0.3  # around the new obstacle


def test_navigator_replans_when_the_head_leaves_its_path_and_stops_at_the_goal():
    nav = Navigator(L, HW, NavParams(plan_resolution=RES))
    nav.start_goal((5.5, 1.0))
    m = corridor_map()
    nav.update(0.0, np.array([0.5, 1.0, np.pi]), np.zeros((0, 2)), m)
    nav.update(0.05, np.array([2.0, 1.6, np.pi]), np.zeros((0, 2)), m)  # pushed aside
    assert nav.report.replans == 1 and np.allclose(nav.report.plan[0], [2.0, 1.6])
    assert nav.update(0.1, np.array([5.45, 1.0, np.pi]), np.zeros((0, 2)), m) == (0.0, 0.0)
    assert nav.report.state == "stopped" and nav.report.reason == "goal_reached"


def test_plan_job_reports_no_path_for_a_walled_off_goal():
    m = corridor_map(blocked=True)
    img = m.image.copy()
    img[:, 60:62] = OCC_V
    plan = plan_job("goal", MapInput(img, m.origin, RES, 3), np.array([0.5, 1.0]),
                    np.array([5.5, 1.0]), 0.1, 0.1, NavParams(unknown="occupied"))
    assert plan.status == "no_path"


def test_nav_params_validate_and_refuse_unknown_keys():
    assert NavParams().validate().margin == NavParams().check_margin == 0.02
    with pytest.raises(ConfigError, match="margin"):
        NavParams(margin=-0.1).validate()
    with pytest.raises(ConfigError, match="unknown"):
        NavParams(unknown="maybe").validate()
    from controller.navigation.params import nav_params_from_dict
    with pytest.raises(ConfigError, match="navigation.marign"):
        nav_params_from_dict({"marign": 0.1})


def test_fast_check_matches_the_plain_python_reference():
    from controller.navigation.local_check import local_check_reference
    rng = np.random.default_rng(11)
    for _ in range(25):
        w = np.array([rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-np.pi, np.pi)])
        pts = w[:2] + rng.uniform(-0.25, 0.25, size=(rng.integers(1, 40), 2))
        want = (rng.uniform(0, 0.05), rng.uniform(-0.4, 0.4))
        fast = local_check(w, want, pts, L, HW, 0.05, 0.4)
        ref = local_check_reference(w, want, pts, L, HW, 0.05, 0.4)
        assert (fast.verdict, fast.admissible) == (ref.verdict, ref.admissible)
        assert (fast.v_t, fast.v_r) == pytest.approx((ref.v_t, ref.v_r), abs=1e-12)


def test_the_head_cannot_plan_back_through_its_own_body():
    """A corridor 0.4 m wide, closed to the east: the head faces east with its body trailing
    west. A goal to the west is reachable for a point, not for a head that drives only
    forward with its body behind it."""
    from controller.navigation.planning import body_points

    img = np.full((8, 60), FREE_V, np.uint8)  # 3 m × 0.4 m
    img[0], img[-1], img[:, -1] = OCC_V, OCC_V, OCC_V
    m = MapInput(img, np.zeros(2), RES, 1)
    q = np.concatenate([[2.0, 0.2, np.pi], [0.3, -0.3, -0.3, 0.3, 0.3, -0.3, -0.3, 0.3]])
    goal = np.array([0.3, 0.2])
    p = NavParams(plan_resolution=RES, margin=0.02)
    assert plan_job("goal", m, q[:2], goal, 0.1, 0.07, p).ok  # as a point: straight back
    body = body_points(q, 0.05)
    assert np.allclose(body[0], [1.95, 0.2])  # link 2 starts at the head's rear end (−x)
    plan = plan_job("goal", m, q[:2], goal, 0.1, 0.07, p, body=body, body_radius=0.05)
    assert plan.status == "no_path"


@pytest.mark.parametrize("bend", [0.0, 0.5])  # link 2 straight behind the head, or bent
def test_the_body_is_no_obstacle_ahead_of_the_head(bend):
    """A goal 0.2-0.25 m ahead of the head (or ahead and aside) is reachable: link 2's band
    (half-width + body_clearance = 0.25 m) is not drawn in front of the head's rear end. It
    was, and a head that came within 0.3 m of its goal and planned again found no path (the
    generated field corridor-102, docs/autonomy.md §8.3). Behind the head it still blocks."""
    from controller.navigation.grid import plan_grid
    from controller.navigation.planning import body_points

    img = np.full((12, 60), FREE_V, np.uint8)  # 3 m × 0.6 m
    img[0], img[-1], img[:, 0], img[:, -1] = OCC_V, OCC_V, OCC_V, OCC_V
    m = MapInput(img, np.zeros(2), RES, 1)
    q = np.concatenate([[1.5, 0.3, np.pi], [bend, -bend, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]])
    body = body_points(q, 0.05)
    p = NavParams(plan_resolution=RES)
    nav = Navigator(0.05, 0.05, p)
    for goal in ([1.7, 0.3], [1.72, 0.38]):
        plan = plan_job("goal", m, q[:2], np.array(goal), 0.05, nav.radius, p, body=body,
                        body_radius=nav.body_radius, snap=nav.snap)
        assert plan.ok, (goal, plan.message)
        assert np.linalg.norm(plan.path[-1] - goal) < 0.05
        # the band drawn all round link 2, as before: the goal is inside it
        g = plan_grid(img, np.zeros(2), RES, nav.radius, RES, body=body,
                      body_radius=nav.body_radius)
        assert not g.traversable[tuple(g.cell_of(np.array(goal)))]
    behind = plan_job("goal", m, q[:2], np.array([0.4, 0.3]), 0.05, nav.radius, p, body=body,
                      body_radius=nav.body_radius, snap=nav.snap)
    assert behind.status == "no_path"


def test_the_shipped_config_spells_out_every_navigation_default():
    import tomllib
    from dataclasses import fields
    from pathlib import Path

    from controller.navigation.params import load_navigation
    path = Path(__file__).resolve().parents[3] / "configs" / "robot.toml"
    table = tomllib.loads(path.read_text())["navigation"]
    assert set(table) == {f.name for f in fields(NavParams)}
    assert load_navigation(path) == NavParams()


@pytest.mark.parametrize("f", [2, 3])
def test_a_coarse_cell_has_the_clearance_of_its_own_centre(f):
    """A plan cell of f × f map cells has the clearance of its centre (the distance to the
    nearest obstacle cell's centre less half a map cell), not the smallest of its map cells'
    (which made 0.05 m cells up to half a map cell more cautious and closed passages the head
    passes, docs/autonomy.md §8.2)."""
    from controller.navigation.grid import _clearance

    rng = np.random.default_rng(f)
    res = 0.025
    for _ in range(5):
        obstacle = rng.uniform(size=(23, 31)) < 0.03
        got = _clearance(obstacle, res, f)
        H, W = got.shape
        occ = np.argwhere(obstacle)
        for R in range(H):
            for C in range(W):
                if (R + 1) * f > obstacle.shape[0] or (C + 1) * f > obstacle.shape[1]:
                    assert got[R, C] == 0.0  # reaches past the map's edge
                    continue
                centre_rc = np.array([R * f + (f - 1) / 2, C * f + (f - 1) / 2])
                exact = max(np.min(np.linalg.norm(occ - centre_rc, axis=1)) * res - res / 2, 0.0)
                # the nearest obstacle of one of its own map cells: at most a map cell off
                assert exact - 1e-9 <= got[R, C] <= exact + res, (R, C, got[R, C], exact)
        fine = _clearance(obstacle, res, 1)
        h, w = obstacle.shape[0] // f, obstacle.shape[1] // f
        coarse_min = fine[:h * f, :w * f].reshape(h, f, w, f).min(axis=(1, 3))
        assert np.all(got[:h, :w] >= coarse_min - 1e-9)  # never more cautious


def test_the_plan_passes_where_the_generator_guarantees_the_head_room():
    """The generator guarantees the head's centre half-width + its ``margin`` (0.03 m) from
    every obstacle along some path; the plan's hard inflation is half-width + ``margin``
    (0.02 m). On the true geometry of the narrowest generated fields (pipes with 0.09 m of
    head-centre clearance, a rubble field whose free band for the head's centre is narrower
    than a 0.05 m plan cell) the plan must exist. With the old 0.05 m margin, or with the
    search on the map's own cells when the coarse one finds nothing, these had none (the
    coarse cells' clearance is the test above's)."""
    from bench.nav_truth import plan_on_truth
    from controller.world.field import field_from_dict
    from controller.world.generate import generate, parameters

    assert parameters("pipe")["margin"] >= NavParams().margin
    for kind, seed in [("pipe", 102), ("pipe", 105), ("rubble", 105)]:
        fld = field_from_dict(generate(kind, seed))
        plan = plan_on_truth(fld)
        assert plan.ok, (kind, seed, plan.message)
        assert np.linalg.norm(plan.path[-1] - fld.goal_center) <= NavParams().goal_tolerance


def low_box_points(x0=1.5, x1=1.8, y0=0.8, y1=1.2, step=0.01) -> np.ndarray:
    """The outline of a box (m) as the link sensors would see it: points on its sides."""
    xs, ys = np.arange(x0, x1 + 1e-9, step), np.arange(y0, y1 + 1e-9, step)
    return np.concatenate([np.stack([xs, np.full_like(xs, y0)], 1),
                           np.stack([xs, np.full_like(xs, y1)], 1),
                           np.stack([np.full_like(ys, x0), ys], 1),
                           np.stack([np.full_like(ys, x1), ys], 1)])


def test_a_low_box_the_link_sensors_see_is_avoided_by_the_plan():
    """A box below the laser plane is free space on the map: the plan alone drives through
    it. Its link-sensor points join the navigator's low layer, the plan is made again, and
    the new one keeps the inflation radius from the box. Points on a mapped wall stay the
    map's (the layer takes only what the laser does not explain)."""
    nav = Navigator(L, HW, NavParams(plan_resolution=RES))
    nav.start_goal((5.5, 1.0))
    w = np.array([0.5, 1.0, np.pi])
    m = corridor_map()
    nav.update(0.0, w, np.zeros((0, 2)), m)
    box = low_box_points()
    first = nav.report.plan.copy()
    assert distance_to_box(densify(first), box) < 0.01  # straight through the box
    wall = np.array([[3.0, 0.11], [3.2, 0.1], [4.0, 1.9]])  # on / beside the mapped walls
    nav.update(0.05, w, box, m, sensed=np.concatenate([box, wall]))
    assert len(nav.low) > 0 and nav.report.replans == 1
    assert np.min(np.linalg.norm(nav.low.points[:, None] - wall[None], axis=2)) > 0.05
    path = densify(nav.report.plan)
    assert distance_to_box(path, box) >= nav.radius - RES / 2, distance_to_box(path, box)
    assert np.linalg.norm(nav.report.plan[-1] - [5.5, 1.0]) < 0.05
    nav.update(0.1, w, box, m, sensed=box)  # seen again: nothing new, no replan
    assert nav.report.replans == 1


def distance_to_box(path: np.ndarray, box: np.ndarray) -> float:
    return float(np.min(np.linalg.norm(path[:, None] - box[None], axis=2)))


def test_a_cone_that_reads_past_a_low_point_clears_it():
    """A cone sensor's point lies on its axis, up to range × sin(half-angle) beside the
    obstacle: the smeared point is cleared by a later reading whose cone holds it nearer than
    that reading's range; a point behind the range, or outside the cone, stays."""
    from controller.navigation.low_layer import LowObstacles, Reading

    img = np.full((40, 40), FREE_V, np.uint8)
    low = LowObstacles()
    pts = np.array([[1.0, 1.0], [1.0, 1.3], [1.5, 1.0]])
    assert len(low.add(pts, img, np.zeros(2), RES)) == 3
    half = np.radians(12.5)
    reading = Reading(origins=np.array([[0.5, 1.0], [0.5, 1.0]]),
                      directions=np.array([[1.0, 0.0], [0.0, 1.0]]),
                      ranges=np.array([0.8, np.nan]), half_angle=half, slack=np.full(2, 0.03))
    assert low.clear_seen_free(reading) == 1  # (1.0, 1.0): inside, 0.5 m < 0.8 − 0.03 m
    left = {tuple(p) for p in low.points}
    assert left == {(1.0, 1.3), (1.5, 1.0)}  # outside the cone (31°); beyond the range
    assert len(low.add(pts, img, np.zeros(2), RES)) == 1  # seen again: it comes back


@pytest.mark.parametrize("yaw", [0.0, 0.3, 0.8, 2.0])
def test_a_straight_body_leaves_nothing_ahead_of_the_head(yaw):
    """With links 2..n straight behind the head, every cell of their band lies behind the
    head's rear end or within the cleared half-disc: nothing of it is left in front. The
    half-disc was cleared to 0.25 m + one cell while the stamp reaches half a cell past a
    point's cell; the specks left at its rim, inflated by r, closed pipe-103's 0.3 m pipe in
    front of the head (no path)."""
    from controller.navigation.grid import OCCUPIED, plan_grid
    from controller.navigation.planning import body_points

    res = 0.025
    img = np.full((80, 80), FREE_V, np.uint8)
    q = np.concatenate([[1.0, 1.0, yaw + np.pi], np.zeros(8)])
    body = body_points(q, 0.05)
    nav = Navigator(0.05, 0.05, NavParams())
    g = plan_grid(img, np.zeros(2), res, nav.radius, res, body=body,
                  body_radius=nav.body_radius, head=q[:2])
    rows, cols = np.nonzero(g.cls == OCCUPIED)
    rel = g.center_of(np.stack([rows, cols], 1)) - body[0]
    forward = np.array([np.cos(yaw), np.sin(yaw)])
    assert len(rows) and np.all(rel @ forward <= 1e-9), np.max(rel @ forward)


def test_a_head_that_may_only_turn_on_the_spot_plans_again():
    """A point right in front of the head (a glass wall the map shows as unknown): every
    forward arc is refused and the check only lets the head turn on the spot, which it did
    for the whole 200 s of corridor-105 ("steered", never "blocked", so never a new plan).
    Now that asks for a new plan at once and again every ``blocked_timeout`` while it lasts;
    it does not end the task (moving-102 waited for a box that stood in the way, then went
    on)."""
    nav = Navigator(L, HW, NavParams(plan_resolution=RES))
    nav.start_goal((5.5, 1.0))
    w = np.array([0.5, 1.0, np.pi])
    m = corridor_map()
    pts = np.array([[0.58, 1.0 + dy] for dy in np.linspace(-0.06, 0.06, 13)])
    v_t, v_r = nav.update(0.0, w, pts, m)
    assert v_t == 0.0 and v_r != 0.0 and nav.report.check.verdict == STEERED
    assert nav.report.replans == 1
    t = 0.0
    while t < 11.0:
        t += 0.05
        nav.update(t, w, pts, m)
    assert nav.report.state == "driving" and nav.report.replans == 3, nav.report
    nav.update(t + 0.05, w, np.zeros((0, 2)), m)  # the way is free again: it drives
    assert nav.report.check.verdict == CLEAR and nav.report.check.v_t > 0


def test_points_read_from_near_are_obstacles_far_ones_a_cost():
    """A cone's point lies up to range × sin(half-angle) beside what it saw: read from
    within margin / sin(12.5°) = 0.09 m it is an obstacle for the plan, from farther a cost.
    A wall of such points across the corridor: no path when they were read from near, a
    path through it (the only way) when from far."""
    from controller.navigation.low_layer import LowObstacles

    m = corridor_map()
    wall = np.stack([np.full(40, 3.0), np.linspace(0.1, 1.9, 40)], axis=1)
    p = NavParams(plan_resolution=RES)
    nav = Navigator(L, HW, p)
    for spread, ok in [(0.08 * np.sin(np.radians(12.5)), False), (0.4 * np.sin(np.radians(12.5)), True)]:
        low = LowObstacles()
        low.add(wall, m.image, m.origin, m.resolution, np.full(len(wall), spread))
        assert len(low.hard(p.margin)) == (0 if ok else len(low))
        plan = plan_job("goal", m, np.array([0.5, 1.0]), np.array([5.5, 1.0]), 0.1,
                        nav.radius, p, low=low.points, low_hard=low.hard(p.margin))
        assert plan.ok == ok, (spread, plan.message)


def test_the_start_does_not_snap_through_the_wall_the_head_stands_at():
    """A head nearer than r to obstacles starts its path at the nearest traversable cell,
    but not one behind a wall: corridor-105's head, stopped 0.03 m from a glass wall with its
    body behind it, planned from a cell on the far side of the wall and drove at it again."""
    from controller.navigation.grid import OCCUPIED
    from controller.navigation.planner import _nearest_traversable

    text = """
    ..............
    ..............
    ..............
    ##############
    ..............
    ..###.........
    ..............
    ..............
    """
    img = image(text)
    g = grid_of(img, radius=0.06)
    head = centre(img, 4, 3)

    def through_wall(rc) -> bool:
        seg = head + np.linspace(0, 1, 50)[:, None] * (g.center_of(rc) - head)
        cells = g.cell_of(seg)
        return bool(np.any(g.cls[cells[:, 0], cells[:, 1]] == OCCUPIED))

    blind = _nearest_traversable(g, head, 0.3)
    seen = _nearest_traversable(g, head, 0.3, sight=True)
    assert blind is not None and through_wall(blind)
    assert seen is not None and not through_wall(seen)


def test_the_start_snaps_to_a_cell_the_goal_is_reached_from():
    """The head stands where no cell is traversable (its own body's band, a low point read
    from near). The nearest traversable cell in its sight lies in a pocket the inflation
    closes; a cell a little farther opens to the goal. The path starts there: field C's head,
    beside the newspaper with its body behind it, snapped into the pocket between the two and
    stopped with no_path though the way round the newspaper was open."""
    from controller.navigation.planner import _nearest_traversable

    text = """
    ....................
    ....................
    ....................
    ....................
    ######.#############
    ######.#############
    ....#...#...........
    ....#...#...........
    ....#...#...........
    ....#####...........
    ....................
    """
    img = image(text)
    g = grid_of(img, radius=0.03)  # a cell beside a wall cell is not traversable
    head = centre(img, 5, 6)  # in the slot through the wall: nothing traversable there
    nearest = g.center_of(_nearest_traversable(g, head, 0.3, sight=True))
    assert nearest[1] < head[1]  # the nearest cell is the one below, in the closed pocket
    plan = plan_to_goal(g, head, centre(img, 1, 18), 0.1, 0.3, 2.0, snap=0.3)
    assert plan.ok, plan.message
    assert plan.path[1][1] > head[1]  # it leaves upwards, out through the slot
    closed = plan_to_goal(g, head, centre(img, 10, 18), 0.1, 0.3, 2.0, snap=0.3)
    assert not closed.ok and "cannot be reached" in closed.message  # below: walled off


def test_far_low_points_are_obstacles_while_a_way_round_them_is_left():
    """Every low-layer point is an obstacle for the plan's first try (inflated by r like an
    occupied map cell), so a way round a far-read cluster keeps r from it even when the low
    cost alone would let the path cross it; only when the points close the way does the plan
    cross the far ones (the near ones stay obstacles)."""
    from controller.navigation.low_layer import LowObstacles

    m = corridor_map()
    p = NavParams(plan_resolution=RES, low_cost=0.1)  # a cost too small to make a detour
    nav = Navigator(L, HW, p)
    cluster = np.stack([np.full(9, 3.0), np.linspace(0.8, 1.2, 9)], axis=1)  # in the middle
    far = 0.4 * np.sin(np.radians(12.5))
    low = LowObstacles()
    low.add(cluster, m.image, m.origin, m.resolution, np.full(len(cluster), far))
    assert len(low.hard(p.margin)) == 0
    start, goal = np.array([0.5, 1.0]), np.array([5.5, 1.0])
    plan = plan_job("goal", m, start, goal, 0.1, nav.radius, p, low=low.points,
                    low_hard=low.hard(p.margin))
    assert plan.ok
    assert distance_to_box(densify(plan.path), cluster) >= nav.radius - RES / 2
    cost_only = plan_to_goal(plan_grid(m.image, m.origin, RES, nav.radius, RES, low=low.points),
                             start, goal, 0.1, p.clearance_soft, p.clearance_weight,
                             low_cost=p.low_cost)
    assert distance_to_box(densify(cost_only.path), cluster) < nav.radius - RES  # straight
    wall = np.stack([np.full(40, 3.0), np.linspace(0.1, 1.9, 40)], axis=1)
    low.add(wall, m.image, m.origin, m.resolution, np.full(len(wall), far))
    across = plan_job("goal", m, start, goal, 0.1, nav.radius, p, low=low.points,
                      low_hard=low.hard(p.margin))
    assert across.ok, across.message  # the second try: through the far points


def test_the_check_keeps_the_low_points_read_from_near():
    """A point read from near (within margin / sin 12.5°) lies where its obstacle is: the
    local check keeps it after the cone has turned away, so the head does not drive into a
    low obstacle its sensors saw a moment ago (field C's head touched the newspaper with its
    side, which no cone looked at any more)."""
    from controller.navigation.low_layer import LowObstacles

    m = corridor_map()
    p = NavParams(plan_resolution=RES)
    nav = Navigator(L, HW, p)
    nav.start_goal((5.5, 1.0))
    w = np.array([0.5, 1.0, np.pi])  # heading +x (θ_1 − π)
    near = 0.05 * np.sin(np.radians(12.5))
    ahead = pole((0.62, 1.0))
    nav.low = LowObstacles()
    v_t, _ = nav.update(0.0, w, np.zeros((0, 2)), m)
    assert v_t > 0 and nav.report.check.verdict == CLEAR
    nav.low.add(ahead, m.image, m.origin, m.resolution, np.full(len(ahead), near))
    nav.update(0.05, w, np.zeros((0, 2)), m)  # the cone has turned away: no points now
    assert nav.report.check.verdict != CLEAR
    clr = arc_clearance(w, (nav.report.check.v_t, nav.report.check.v_r), ahead)
    assert clr >= p.check_margin - 1e-9



def test_a_head_that_does_not_follow_stops_the_task_as_stuck():
    """The check lets the head drive, but its estimate does not move (on rubble-107 the
    controller held the head still for 160 s at a joint limit while the autonomy kept driving):
    after ``stuck_timeout`` of forward commands with under ``stuck_distance`` of motion the
    task stops with the reason ``stuck``. A head that moves as asked never trips it, and a
    head that waits in between starts the watch again."""
    m = corridor_map()
    p = NavParams(plan_resolution=RES, stuck_timeout=10.0, stuck_distance=0.05)
    nav = Navigator(L, HW, p)
    nav.start_goal((5.5, 1.0))
    w, t = np.array([0.5, 1.0, np.pi]), 0.0
    while nav.report.state != "stopped" and t < 20.0:
        nav.update(t, w, np.zeros((0, 2)), m)
        t += 0.05
    assert nav.report.reason == "stuck", nav.report
    assert 10.0 <= t <= 10.2 and "moved 0.000 m" in nav.report.message, (t, nav.report.message)

    nav = Navigator(L, HW, p)  # the same 20 s, the head following at 80 % of the command
    nav.start_goal((5.5, 1.0))
    w, t = np.array([0.5, 1.0, np.pi]), 0.0
    while t < 20.0:
        v_t, _ = nav.update(t, w, np.zeros((0, 2)), m)
        w = w + np.array([0.8 * v_t * 0.05, 0.0, 0.0])
        t += 0.05
    assert nav.report.state == "driving", nav.report

    nav = Navigator(L, HW, NavParams(plan_resolution=RES, stuck_timeout=0.0))  # off
    nav.start_goal((5.5, 1.0))
    for k in range(400):
        nav.update(0.05 * k, np.array([0.5, 1.0, np.pi]), np.zeros((0, 2)), m)
    assert nav.report.state == "driving"
