"""The body guard (controller/navigation/body_guard.py, docs/autonomy.md §2.1): the head slows
while a trailing link closes on an obstacle, and only then."""

from __future__ import annotations

import numpy as np
import pytest

from controller.navigation.body_guard import BodyGuard, link_clearances
from controller.navigation.navigator import Navigator
from controller.navigation.params import NavParams

L, W = 0.05, 0.05  # a link's half-length and half-width (m)
MARGIN, REACH = 0.02, 0.1  # the guard here keeps the check margin (0.02 m)


def _train(x_head: float, n: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """A straight snake along the x axis, head at x_head pointing −x (θ_1 = π): the head's
    pose and its trailing links' poses (the links run +x behind it)."""
    w = np.array([x_head, 0.0, np.pi])
    xs = x_head + 2 * L * np.arange(1, n + 1)
    return w, np.column_stack([xs, np.zeros(n), np.full(n, np.pi)])


def _drifting(s: float, drift: float = 0.2) -> tuple[np.ndarray, np.ndarray]:
    """The snake after driving s m along −x while its whole body drifted +y by ``drift`` per
    metre (a turning body, seen from its links)."""
    w, links = _train(-s)
    w[1] += drift * s
    links[:, 1] += drift * s
    return w, links


WALL_Y = W + 0.08  # a wall 0.08 m beside the straight body's side …
WALL = np.column_stack([np.linspace(0.3, 3.0, 541), np.full(541, WALL_Y)])
"""… behind the head's reach (x ≥ 0.3 m while the head stays at x ≤ 0): only links see it."""


def test_link_clearance_is_the_rectangle_distance():
    _, links = _train(0.0, 2)
    c = link_clearances(links, np.array([[0.1, 0.08], [0.2, -0.2]]), L, W, 0.2)
    assert c[0] == pytest.approx(0.03)                 # beside link 2: 0.08 − half-width
    assert c[1] == pytest.approx(np.hypot(0.05, 0.03))  # link 3: the same point, off its end
    assert np.isinf(link_clearances(links, np.zeros((0, 2)), L, W, 0.2)).all()


def test_a_link_closing_on_a_wall_slows_the_head_to_a_stop_at_the_margin():
    """The body drifts toward a wall at 0.2 m per metre of the head's travel: the scale
    falls as the room (c − margin) / k falls below the reach, and is 0 at the margin."""
    guard = BodyGuard(L, W, MARGIN, REACH)
    scales, clear = [], []
    for k in range(400):
        g = guard.update(*_drifting(0.0025 * k), WALL)
        scales.append(g.scale), clear.append(g.clearance)
        if g.scale == 0.0:
            break
    assert scales[0] == 1.0
    assert g.scale == 0.0 and 2 <= g.link <= 9
    assert g.closing == pytest.approx(0.2 / np.hypot(1.0, 0.2), rel=0.05)  # per metre of path
    assert g.clearance <= MARGIN + 1e-3
    slowed = [s for s in scales if 0 < s < 1]
    assert len(slowed) > 10 and np.all(np.diff(slowed) <= 1e-9)  # steadily, not by a jump
    # slowing starts where the room is the reach: c = margin + k · reach
    first = next(i for i, s in enumerate(scales) if s < 1)
    assert clear[first] == pytest.approx(MARGIN + 0.2 / np.hypot(1.0, 0.2) * REACH, abs=2e-3)


def test_a_link_running_along_a_wall_at_a_steady_clearance_does_not_slow_the_head():
    guard = BodyGuard(L, W, MARGIN, REACH)
    wall = WALL - [0.0, 0.08 - 0.015]  # 0.015 m beside the links, inside the margin
    for k in range(100):
        g = guard.update(*_drifting(0.0025 * k, drift=0.0), wall)
    assert g.scale == 1.0 and g.link is None
    assert g.clearance == pytest.approx(0.015)


def test_a_link_the_redundancy_moves_off_while_the_head_stands_lets_it_drive_again():
    guard = BodyGuard(L, W, MARGIN, REACH)
    k = 0
    while guard.update(*_drifting(0.0025 * k), WALL).scale > 0.0:
        k += 1
    w, links = _drifting(0.0025 * k)
    assert guard.update(w, links, WALL).scale == 0.0  # standing: it stays held
    links[:, 1] -= 0.01  # the body pushed 1 cm off the wall, the head where it was
    g = guard.update(w, links, WALL)
    assert g.scale == 1.0 and g.link is None


def test_the_navigator_drives_the_checked_command_at_the_guards_scale_and_says_why():
    """A path task where only the links see the wall: the command is the check's (clear)
    times the guard's scale, the report names the link, and ``body_guard = "off"`` drives the
    check's command."""
    path = np.array([[0.0, 0.0], [-2.0, 0.0]])

    def drive(params):
        nav = Navigator(L, W, params)
        nav.start_path(path, np.array([-2.0, 0.0]), 0.2)
        out = []
        for k in range(200):
            w, links = _drifting(0.0025 * k)
            v_t, _ = nav.update(0.05 * k, w, WALL, None, links=links)
            out.append((v_t, nav.report.check, nav.report.guard, nav.report.message))
        return out

    seen = drive(NavParams(body_guard="on"))
    assert all(c.verdict == "clear" for _, c, _, _ in seen)
    assert seen[0][0] == pytest.approx(seen[0][1].v_t) and seen[0][2].scale == 1.0
    slowed = [s for s in seen if s[2].scale < 1.0]
    assert slowed, "the guard never acted"
    v_t, check, guard, message = slowed[-1]
    assert v_t == pytest.approx(check.v_t * guard.scale)
    assert f"link {guard.link}" in message and "closing" in message
    for v_t, check, guard, _ in drive(NavParams(body_guard="off")):
        assert guard is None and v_t == pytest.approx(check.v_t)


def test_a_guard_that_held_the_head_blocked_timeout_stands_aside_for_the_reach():
    """The body does not open: the guard holds the head for ``hold`` s, then lets it drive
    ``reach`` m at the check's command (the navigator says so), then guards again."""
    guard = BodyGuard(L, W, MARGIN, REACH, hold=5.0)
    t, k = 0.0, 0
    while guard.update(*_drifting(0.0025 * k), WALL, t=t).scale > 0.0:
        t, k = t + 0.05, k + 1
    w, links = _drifting(0.0025 * k)
    t_held = t
    while t < t_held + 4.9:
        t += 0.05
        assert guard.update(w, links, WALL, t=t).scale == 0.0
    t += 0.2
    g = guard.update(w, links, WALL, t=t)
    assert g.yielding and g.scale == 1.0 and 2 <= g.link <= 9
    for j in range(1, 60):  # 0.09 m of travel: still aside
        g = guard.update(*_drifting(0.0025 * k + 0.0015 * j), WALL, t=t + 0.05 * j)
        assert g.yielding and g.scale == 1.0
    g = guard.update(*_drifting(0.0025 * k + 0.0015 * 80), WALL, t=t + 4.0)
    assert not g.yielding and g.scale == 0.0  # past the reach, and closer: held again

    nav = Navigator(L, W, NavParams(body_guard="on"))
    nav.start_path(np.array([[0.0, 0.0], [-2.0, 0.0]]), np.array([-2.0, 0.0]), 0.2)
    t, k = 0.0, 0
    while nav.report.guard is None or nav.report.guard.scale > 0.0:
        w, links = _drifting(0.0025 * k)
        nav.update(t, w, WALL, None, links=links)
        t, k = t + 0.05, k + 1
        assert k < 400, "the guard never held the head"
    w, links = _drifting(0.0025 * k)
    held = 0.0
    while nav.update(t, w, WALL, None, links=links)[0] == 0.0:
        held += 0.05
        t += 0.05
        assert held < 6.0, "it never stood aside"
    assert held == pytest.approx(NavParams().blocked_timeout, abs=0.11)
    assert "stands aside" in nav.report.message and f"link {nav.report.guard.link}" in nav.report.message
