"""Mode selection (eq. 6): the batched solver against the plain per-mode loop."""

import numpy as np
import pytest

from controller.modes import full_modes, reduced_modes
from controller.obstacles import ObstacleIndex
from controller.params import ControllerParams
from controller.robot import RobotParams
from controller.selection import (
    JOINT_LIMIT,
    SINGULAR,
    UNSTABLE_SWITCH,
    select_mode,
    select_mode_reference,
)
from controller.status import Status
from controller.step import Controller

ROBOT = RobotParams()
Q0 = np.array([0.0, 0.0, np.pi, 0.4, 0.34, -0.3, -0.4, -0.11, 0.37, 0.26, -0.26])


def compare(q, cmd, current, modes, obstacles, params=None):
    params = params or ControllerParams()
    fast = select_mode(q, cmd, current, modes, obstacles, ROBOT, params)
    ref = select_mode_reference(q, cmd, current, modes, obstacles, ROBOT, params)
    assert fast.reasons == ref.reasons
    ok = ~np.isnan(ref.costs)
    assert np.array_equal(ok, ~np.isnan(fast.costs))
    np.testing.assert_allclose(fast.costs[ok], ref.costs[ok], rtol=1e-6)
    assert fast.index == ref.index and fast.status == ref.status
    return fast


@pytest.mark.parametrize("seed", range(4))
def test_batched_equals_reference_reduced(seed):
    rng = np.random.default_rng(seed)
    q = Q0 + np.concatenate([rng.normal(0, 0.1, 3), rng.normal(0, 0.15, 8)])
    pts = rng.uniform(-1.2, 1.2, (3000, 2))
    sel = compare(q, (0.05, rng.uniform(-0.2, 0.2)), frozenset(), reduced_modes(9),
                  ObstacleIndex(pts))
    assert sel.lifted == reduced_modes(9)[sel.index]


def test_batched_equals_reference_full():
    rng = np.random.default_rng(11)
    pts = rng.uniform(-1.2, 1.2, (2000, 2))
    sel = compare(Q0, (0.05, 0.1), frozenset({4, 5}), full_modes(9), ObstacleIndex(pts))
    assert sel.status is Status.OK
    # From mode {4, 5} the lift window holds only the wheels common to both modes: this scene
    # exercises (7) over the window, rank loss in it and the joint limit, and leaves many
    # modes feasible; from the all-grounded mode nothing is lost during the lift.
    assert {UNSTABLE_SWITCH, SINGULAR, JOINT_LIMIT, None} == set(sel.reasons)
    assert sel.reasons.count(None) > 80
    sel = compare(Q0, (0.05, 0.1), frozenset(), full_modes(9), ObstacleIndex(pts))
    assert SINGULAR not in sel.reasons and sel.reasons.count(None) > 140


def test_lift_window_holds_the_common_wheels():
    """A switch {4, 5} → {6, 7}: during the lift (about 0.2 s, two Euler samples) the
    prediction holds only the wheels grounded in both modes, so its cost differs from a
    prediction that switches at once; stay-in-mode has no window."""
    from controller.selection import lift_windows
    robot, params = ROBOT, ControllerParams()
    modes = [frozenset({4, 5}), frozenset({6, 7})]
    w = lift_windows(frozenset({4, 5}), tuple(modes), robot)
    assert w[0] == 0 and 0.1 < w[1] < 0.5
    rng = np.random.default_rng(3)
    obstacles = ObstacleIndex(rng.uniform(-1.2, 1.2, (500, 2)))
    with_window = select_mode(Q0, (0.05, 0.1), frozenset({4, 5}), modes, obstacles, robot, params)
    no_window = select_mode(Q0, (0.05, 0.1), frozenset({6, 7}), modes, obstacles, robot, params)
    assert with_window.costs[1] != pytest.approx(no_window.costs[1], rel=1e-9)
    # staying in {4, 5} has no lift: its cost is that of the same prediction with {4, 5}
    # listed alone
    alone = select_mode(Q0, (0.05, 0.1), frozenset({4, 5}), modes[:1], obstacles, robot, params)
    assert with_window.costs[0] == pytest.approx(alone.costs[0], rel=1e-12)


def test_selection_avoids_the_obstacle_side():
    """An obstacle beside links 4–5: the chosen mode's predicted cost is the minimum."""
    from controller.kinematics import link_centers
    p = link_centers(Q0, ROBOT.l)
    pts = p[3:5] + np.array([0.0, 0.12])
    modes = reduced_modes(9)
    sel = compare(Q0, (0.05, 0.0), frozenset(), modes, ObstacleIndex(pts))
    assert sel.costs[sel.index] == np.nanmin(sel.costs)


def test_straight_body_rejects_every_candidate_as_singular():
    q = np.concatenate([[0.0, 0.0, np.pi], np.zeros(8)])
    sel = compare(q, (0.05, 0.0), frozenset({9}), reduced_modes(9), ObstacleIndex(None))
    assert sel.status is Status.NO_FEASIBLE_MODE
    assert all(r == SINGULAR for r in sel.reasons)
    assert sel.lifted == frozenset({9})  # the current mode stays


def test_ties_break_to_the_lower_index():
    modes = [frozenset({9}), frozenset({9})]
    sel = select_mode(Q0, (0.05, 0.0), frozenset(), modes, ObstacleIndex(None), ROBOT,
                      ControllerParams())
    assert sel.index == 0 and sel.costs[0] == sel.costs[1]


def test_controller_switches_every_dT():
    ctrl = Controller(ROBOT, ControllerParams(dT=0.5))
    obstacles = ObstacleIndex(None)
    switch_times = []
    q = Q0.copy()
    for k in range(120):
        t = k * 0.01
        res, sel = ctrl.step(t, q, (0.05, 0.0), obstacles, 0.01)
        if sel is not None:
            switch_times.append(round(t, 6))
        q = q + 0.01 * np.concatenate([[0.05, 0.0, 0.0], res.u])
    assert switch_times == [0.0, 0.5, 1.0]
    assert ctrl.lifted in ctrl.modes


def test_controller_rejects_too_short_robots():
    with pytest.raises(ValueError, match="n ≥ 4"):
        Controller(RobotParams(n=3))


# rubble-107 (a generated field, seed 0, goal drive) at 50 s: joint 8 at its limit −π/2, links
# 7 and 8 lifted, the head asked for 0.042 m/s turning left (docs/body.md, "A joint at its limit").
Q_AT_LIMIT = np.array([-0.5255, 0.209, 7.5069, -0.2086, -0.1841, -0.2056, -0.1657, -0.1197,
                       1.3729, -0.0675, -np.pi / 2])
CMD_AT_LIMIT = (0.042, 0.099)
OBSTACLE_AT_LIMIT = np.array([[-0.107, 0.823], [-0.082, 0.823]])  # beside link 9, the map's


def test_a_joint_at_its_limit_is_predicted_held_as_the_law_holds_it():
    """The prediction holds a joint the law would move past its limit, as the executed law
    does: a mode whose other joints carry the head stays feasible. Rejecting every mode whose
    pure law passes the limit left all seven rejected here, and the controller kept a mode in
    which the head could not move."""
    modes = reduced_modes(9)
    obstacles = ObstacleIndex(OBSTACLE_AT_LIMIT)
    sel = compare(Q_AT_LIMIT, CMD_AT_LIMIT, frozenset({7, 8}), modes, obstacles)
    assert sel.status is Status.OK and JOINT_LIMIT in sel.reasons
    from controller.step import joint_step
    res = joint_step(Q_AT_LIMIT, sel.lifted, CMD_AT_LIMIT, obstacles, ROBOT,
                     ControllerParams(), 0.01)
    assert res.scale == pytest.approx(1.0)  # the head's command is carried in full
    assert res.u[7] >= 0.0  # and joint 8 does not pass −π/2


def test_the_controller_drives_the_head_out_of_a_joint_at_its_limit():
    """Closed loop from the stuck state (ẇ = s·ẇ_d with the executed scale s): over 3 s the
    head is carried at full speed, and no joint passes its limit."""
    from controller.kinematics import head_velocity_desired
    ctrl = Controller(ROBOT, ControllerParams())
    ctrl.lifted = frozenset({7, 8})
    q, scales, obstacles = Q_AT_LIMIT.copy(), [], ObstacleIndex(OBSTACLE_AT_LIMIT)
    for k in range(300):
        res, _ = ctrl.step(k * 0.01, q, CMD_AT_LIMIT, obstacles, 0.01)
        scales.append(res.scale)
        w = res.scale * head_velocity_desired(q[2], *CMD_AT_LIMIT)
        q = q + 0.01 * np.concatenate([w, res.u])
        assert np.all(np.abs(q[3:]) <= ROBOT.yaw_limit + 1e-9)
    assert np.mean(scales) > 0.95, np.mean(scales)
