"""Joint law (eq. 3), its properties (eqs. 4, 5) and the joint limits."""

import numpy as np
import pytest

from controller.cost import evaluate
from controller.joint_law import apply_limits, joint_velocity, joint_velocity_pinv
from controller.kinematics import head_velocity_desired, link_angles
from controller.model import constraint_rows, grounded_mask, head_velocity_from_joints
from controller.modes import full_modes
from controller.obstacles import ObstacleIndex
from controller.params import ControllerParams
from controller.robot import RobotParams
from controller.status import Status
from controller.step import joint_step

ROBOT = RobotParams()
PARAMS = ControllerParams()


def setup(seed):
    rng = np.random.default_rng(seed)
    q = np.concatenate([rng.uniform(-1, 1, 2), [rng.uniform(-3, 3)], rng.uniform(-0.9, 0.9, 8)])
    modes = full_modes(ROBOT.n)
    lifted = modes[rng.integers(len(modes))]
    g = grounded_mask([lifted], ROBOT.n)[0]
    obstacles = ObstacleIndex(rng.uniform(-1.5, 1.5, (500, 2)))
    terms = evaluate(q, g, obstacles, PARAMS, ROBOT.l)
    A, B = constraint_rows(link_angles(q), ROBOT.l)
    w_d = head_velocity_desired(q[2], 0.05, rng.uniform(-0.3, 0.3))
    return q, lifted, g, A, B, w_d, terms


@pytest.mark.parametrize("seed", range(10))
def test_closed_loop_tracks_head_velocity(seed):
    q, lifted, g, A, B, w_d, terms = setup(seed)
    u = joint_velocity(A, B, g, w_d, terms.eta, PARAMS.alpha)
    np.testing.assert_allclose(u, joint_velocity_pinv(A[g], B[g], w_d, terms.eta, PARAMS.alpha),
                               atol=1e-9)
    w_dot, slip = head_velocity_from_joints(A, B, g, u)
    # eq. (4): Ã(ẇ − ẇ_d) = 0, and ẇ = ẇ_d since Ã has full column rank here
    np.testing.assert_allclose(A[g] @ (w_dot - w_d), 0, atol=1e-10)
    assert np.linalg.matrix_rank(A[g]) == 3
    np.testing.assert_allclose(w_dot, w_d, atol=1e-10)
    assert np.max(np.abs(slip)) < 1e-10


@pytest.mark.parametrize("seed", range(10))
def test_redundancy_term_does_not_move_the_head_and_decreases_V(seed):
    q, lifted, g, A, B, w_d, terms = setup(seed)
    Bg = B[g]
    N = np.eye(ROBOT.n - 1) - np.linalg.pinv(Bg) @ Bg
    u_r = N @ (PARAMS.alpha * terms.eta)
    np.testing.assert_allclose(Bg @ u_r, 0, atol=1e-10)  # leaves ẇ unchanged
    third = PARAMS.alpha * terms.eta @ N @ terms.eta  # third term of eq. (5)
    assert third <= 1e-12
    if lifted:
        assert third < 0  # with a lifted link there is redundancy to use


def test_head_velocity_desired_is_along_minus_e1():
    w = head_velocity_desired(np.pi, 0.1, 0.2)
    np.testing.assert_allclose(w, [0.1, 0.0, 0.2], atol=1e-15)


def test_speed_limit_scales_the_whole_command():
    u = np.array([0.5, -4.0, 1.0])
    out, status, joints = apply_limits(u, np.zeros(3), 0.01, np.pi / 2, 2.0)
    assert status is Status.JOINT_SPEED_LIMIT and joints == [2]
    np.testing.assert_allclose(out, u * 0.5)


def test_angle_limit_stops_before_the_limit():
    u = np.array([0.5, 1.0, -0.2])
    phi = np.array([0.0, np.pi / 2 - 0.005, 0.0])
    out, status, joints = apply_limits(u, phi, 0.01, np.pi / 2, 2.0)
    assert status is Status.JOINT_ANGLE_LIMIT and joints == [2]
    assert phi[1] + out[1] * 0.01 == pytest.approx(np.pi / 2)
    np.testing.assert_allclose(out / np.linalg.norm(out), u / np.linalg.norm(u))  # same direction
    out, status, _ = apply_limits(u, np.zeros(3), 0.01, np.pi / 2, 2.0)
    assert status is Status.OK and np.array_equal(out, u)


def test_nan_command_halts():
    out, status, _ = apply_limits(np.array([np.nan, 0.0]), np.zeros(2), 0.01, 1.0, 2.0)
    assert status is Status.BAD_INPUT and np.all(out == 0)


def test_joint_step_reports_bad_input_and_singular():
    obstacles = ObstacleIndex(None)
    q = np.array([0.0, 0.0, np.pi, 0.4, 0.34, -0.3, -0.4, -0.11, 0.37, 0.26, np.nan])
    res = joint_step(q, frozenset(), (0.05, 0.0), obstacles, ROBOT, PARAMS, 0.01)
    assert res.status is Status.BAD_INPUT and np.all(res.u == 0)
    straight = np.concatenate([[0.0, 0.0, np.pi], np.zeros(8)])
    res = joint_step(straight, frozenset(), (0.05, 0.0), obstacles, ROBOT, PARAMS, 0.01)
    assert res.status is Status.SINGULAR and res.terms.det < PARAMS.det_min
    assert np.max(np.abs(res.u)) <= ROBOT.yaw_speed_limit + 1e-12  # still limited


@pytest.mark.parametrize("seed", range(6))
def test_held_joint_stays_and_the_others_carry_the_head(seed):
    from controller.joint_law import joint_velocity_held
    q, lifted, g, A, B, w_d, terms = setup(seed)
    held = np.zeros(ROBOT.n - 1, dtype=bool)
    held[ROBOT.n - 3] = True  # a rear joint (7): its row and the ones after keep other columns
    u = joint_velocity_held(A, B, g, w_d, terms.eta, PARAMS.alpha, held)
    assert u is not None and u[ROBOT.n - 3] == 0.0
    w_dot, slip = head_velocity_from_joints(A, B, g, u)
    np.testing.assert_allclose(w_dot, w_d, atol=1e-9)  # the head still does what was asked
    assert np.max(np.abs(slip)) < 1e-9  # and no grounded wheel slips


def test_a_joint_nobody_else_can_replace_is_not_held():
    from controller.joint_law import joint_velocity_held
    q, lifted, g, A, B, w_d, terms = setup(0)
    g = np.ones(ROBOT.n - 1, dtype=bool)  # every wheel on the floor: no redundancy at all
    held = np.zeros(ROBOT.n - 1, dtype=bool)
    held[3] = True
    assert joint_velocity_held(A, B, g, w_d, terms.eta, PARAMS.alpha, held) is None
    g = grounded_mask([frozenset({5, 6})], ROBOT.n)[0]
    held = np.zeros(ROBOT.n - 1, dtype=bool)
    held[0] = True  # joint 1 alone moves wheel 2 sideways: holding it leaves that row empty
    assert joint_velocity_held(A, B, g, w_d, terms.eta, PARAMS.alpha, held) is None


def test_joint_at_its_limit_is_held_instead_of_stopping_the_robot():
    # Field B, case 1 (issue 11's check): η pushed φ_7 against −π/2 and the common scale of
    # the limits stopped the whole robot for 100 s. Here η pushes joint 7 outward at its limit.
    from controller.model import geometry
    from controller.step import _hold_at_limits
    q, lifted, g, A, B, w_d, terms = setup(1)
    q = q.copy()
    q[3 + 6] = -ROBOT.yaw_limit + 1e-4
    geom = geometry(q, ROBOT.l, gradients=True)
    eta = np.zeros(ROBOT.n - 1)
    eta[6] = 5.0  # α = −1: u = αη pushes φ_7 further negative
    u_law = joint_velocity(geom.A, geom.B, g, w_d, eta, PARAMS.alpha)
    assert u_law[6] < 0
    scaled, _, _ = apply_limits(u_law, q[3:], 0.01, ROBOT.yaw_limit, ROBOT.yaw_speed_limit)
    assert np.max(np.abs(scaled)) < 0.05 * np.max(np.abs(u_law))  # the old rule: near stop
    law, u, status, joints = _hold_at_limits(u_law, q[3:], geom, g, w_d, eta, ROBOT, PARAMS, 0.01)
    assert status is Status.JOINT_ANGLE_LIMIT and 7 in joints
    assert q[9] + u[6] * 0.01 >= -ROBOT.yaw_limit - 1e-12  # it stays inside its range
    w_dot, slip = head_velocity_from_joints(geom.A, geom.B, g, u)
    scale = np.linalg.norm(w_dot) / np.linalg.norm(w_d)
    assert scale > 0.5, scale  # the head keeps moving
    assert np.max(np.abs(slip)) < 1e-9
