"""The body in the vertical plane (controller/body.py, docs/body.md): hand-worked cases,
finite differences, every mode's clearance for several n, and the old rule's failure."""

import math
from dataclasses import replace

import numpy as np
import pytest

from controller.body import (
    G,
    contact,
    head_rotation,
    lift_duration,
    lift_path,
    mode_clearances,
    pitch_reference,
    psi_for_clearances,
    rest,
    rest_reference,
    statics,
)
from controller.mode_check import check_mode, check_modes
from controller.modes import feasible_modes, full_modes, mode_set, reduced_modes
from controller.robot import RobotParams

ROBOT = RobotParams()
R, L, C = ROBOT.wheel_radius, ROBOT.l, ROBOT.lift_clearance
M = ROBOT.link_mass


def _old_rule(lifted, n, delta=0.1):
    """The rule this model replaced: ψ_{a−1} = +δ, ψ_b = −δ (b < n) for each run a..b."""
    psi, runs = np.zeros(n - 1), []
    for i in sorted(lifted):
        if runs and runs[-1][1] == i - 1:
            runs[-1][1] = i
        else:
            runs.append([i, i])
    for a, b in runs:
        psi[a - 2] = delta
        if b < n:
            psi[b - 1] = -delta
    return psi


# ---- hand-worked cases ----------------------------------------------------------------------
def test_flat_body_rests_on_every_wheel_and_the_caster():
    pose = rest(np.zeros(8), ROBOT)
    assert pose.contact.all() and pose.caster and not pose.belly
    np.testing.assert_allclose(pose.z, [ROBOT.caster_height] + [R] * 8, atol=1e-12)
    np.testing.assert_allclose(pose.attitude, 0.0, atol=1e-12)
    np.testing.assert_allclose(pose.u, 2 * L * np.arange(9), atol=1e-12)
    assert pose.underside_clearance == pytest.approx(R - ROBOT.body_height / 2)
    # equal masses: every contact carries its own link; each joint holds the rear half of
    # its link, m/2 at l/2: τ = −m g l / 4
    st = statics(np.zeros(8), ROBOT)
    np.testing.assert_allclose(st.wheel_force, M * G, rtol=1e-9)
    assert st.caster_force == pytest.approx(M * G)
    np.testing.assert_allclose(st.torque, -M * G * L / 4, rtol=1e-9)


def test_single_interior_lift_is_an_inverted_v():
    """Mode {5}: link 5's axle rises by c, the segments either side tilt by β = asin(c/2l)."""
    beta = math.asin(C / (2 * L))
    psi = pitch_reference(frozenset({5}), ROBOT)
    np.testing.assert_allclose(psi, [0, 0, beta, -2 * beta, beta, 0, 0, 0], atol=1e-12)
    pose = rest(psi, ROBOT)
    np.testing.assert_allclose(pose.z[4], R + C, atol=1e-12)
    np.testing.assert_allclose(np.delete(pose.z, [0, 4]), R, atol=1e-12)
    np.testing.assert_allclose(pose.attitude[3:5], [beta, -beta], atol=1e-12)
    assert pose.contact.tolist() == [True, True, True, False, True, True, True, True]


def test_lifting_link_2_tilts_the_head_nose_down():
    beta = math.asin(C / (2 * L))
    pose = rest(pitch_reference(frozenset({2, 3}), ROBOT), ROBOT)
    assert pose.head_pitch == pytest.approx(beta)  # S_0 pivots on the caster
    assert pose.caster and not pose.contact[:2].any() and pose.contact[2:].all()
    # the nose (l in front of the caster) drops by l sin β, its underside stays clear
    assert pose.underside_clearance == pytest.approx(R - ROBOT.body_height / 2 - L * C / (2 * L)
                                                     , abs=2e-4)
    R3 = head_rotation(math.pi, beta)  # θ_1 = π: the head faces +x
    np.testing.assert_allclose(R3 @ [1, 0, 0], [math.cos(beta), 0, -math.sin(beta)], atol=1e-12)


def test_tail_cantilever_torque_by_hand_and_by_finite_differences():
    """Mode {9}: nothing behind joint 7 touches the floor, so its torque is the moment of the
    rear masses, and equals −∂U/∂ψ_7 (U the potential energy) with the front at rest."""
    beta = math.asin(C / (2 * L))
    psi = pitch_reference(frozenset({9}), ROBOT)
    np.testing.assert_allclose(psi[-2:], [beta, -beta], atol=1e-12)  # tail half kept level
    st = statics(psi, ROBOT)
    hand = -G * M / 2 * (0.5 * L * math.cos(beta) + 1.5 * L * math.cos(beta)
                         + 2 * L * math.cos(beta) + 0.5 * L)
    assert st.torque[6] == pytest.approx(hand, rel=1e-9)
    weight = G * M * ROBOT.n
    for mode in (frozenset({9}), frozenset({8, 9}), frozenset({7, 8, 9})):
        psi = pitch_reference(mode, ROBOT)
        st = statics(psi, ROBOT)
        first = min(mode) - 2  # joint at the last grounded axle: everything behind is in the air
        for k in range(first, ROBOT.n - 1):
            h = 1e-6
            dp = np.zeros(8)
            dp[k] = h
            du = (rest(psi + dp, ROBOT).cog[1] - rest(psi - dp, ROBOT).cog[1]) / (2 * h) * weight
            assert st.torque[k] == pytest.approx(-du, rel=1e-5, abs=1e-7), (sorted(mode), k)


def test_longer_cantilevers_need_more_torque():
    peak = [check_mode(frozenset(range(10 - k, 10)), ROBOT).peak_torque for k in (1, 2, 3)]
    assert peak[0] < peak[1] < peak[2]
    # the paper's pairs in the middle need less than the pair at the tail (a cantilever)
    assert check_mode(frozenset({5, 6}), ROBOT).peak_torque < check_mode(frozenset({8, 9}),
                                                                         ROBOT).peak_torque


def test_statics_balance_gravity():
    rng = np.random.default_rng(0)
    for mode in rng.choice(len(full_modes(9)), 20, replace=False):
        st = statics(pitch_reference(full_modes(9)[mode], ROBOT), ROBOT)
        if not np.all(np.isfinite(st.wheel_force)):
            continue
        assert st.caster_force + st.wheel_force.sum() == pytest.approx(G * M * 9, rel=1e-9)
        assert np.all(st.wheel_force >= 0) and st.caster_force >= 0
        assert np.all(st.wheel_force[~st.pose.contact] == 0)


# ---- the rest against the naive loop; batch shapes -----------------------------------------
def test_rest_matches_the_naive_loop_on_random_pitch():
    rng = np.random.default_rng(1)
    psi = rng.normal(0.0, 0.08, (40, 8))
    pose = rest(psi, ROBOT)
    for k in range(len(psi)):
        tilt, heights = rest_reference(psi[k], ROBOT)
        assert pose.tilt[k] == pytest.approx(tilt, abs=1e-9)
        np.testing.assert_allclose(pose.wheel_clearance[k], heights[1:9], atol=1e-9)
        assert pose.caster_clearance[k] == pytest.approx(heights[0], abs=1e-9)
        assert pose.underside_clearance[k] == pytest.approx(heights[9:].min(), abs=1e-9)
    assert contact(psi, ROBOT).shape == (40, 8) and contact(psi[0], ROBOT).shape == (8,)


def test_a_steep_head_rests_on_its_nose():
    """Link 2 raised 25 mm: the head pitches by asin(0.025 / 2l) = 0.25 rad about its caster
    and its nose, l in front, drops 12.6 mm, more than the 10 mm under the body."""
    h = np.zeros(8)
    h[0] = 0.025
    pose = rest(psi_for_clearances(h, ROBOT), ROBOT)
    assert pose.belly and pose.underside_clearance <= ROBOT.contact_tolerance
    h[0] = 0.015  # 7.5 mm: clear
    assert not rest(psi_for_clearances(h, ROBOT), ROBOT).belly


# ---- every mode, several n ------------------------------------------------------------------
@pytest.mark.parametrize("n", [9, 6, 12])
def test_every_feasible_mode_lifts_exactly_its_links(n):
    robot = replace(ROBOT, n=n)
    modes = full_modes(n)
    checks = check_modes(tuple(modes), robot)
    psi = np.stack([pitch_reference(m, robot) for m in modes])
    pose = rest(psi, robot)  # all modes at once
    for k, (mode, chk) in enumerate(zip(modes, checks, strict=True)):
        want = mode_clearances(mode, robot) > 0
        if chk.feasible:
            assert pose.caster[k] and not pose.belly[k], sorted(mode)
            assert (~pose.contact[k]).tolist() == want.tolist(), sorted(mode)
            assert np.all(pose.wheel_clearance[k][want] >= robot.lift_clearance - 1e-9)
            np.testing.assert_allclose(pose.wheel_clearance[k][~want], 0.0, atol=1e-9)
            assert chk.peak_torque <= robot.pitch_stall_torque
        else:
            assert chk.reason
    # the reduced set of the paper is realisable for every n
    assert feasible_modes(reduced_modes(n), robot) == reduced_modes(n)


def test_the_modes_dropped_for_n9_are_those_whose_centre_of_gravity_is_not_supported():
    """Equal masses put the centre of gravity at link 5's centre; lifting 6..9 leaves it
    over (or behind) the last grounded wheel: those five modes tip, nothing else is lost."""
    checks = check_modes(tuple(full_modes(9)), ROBOT)
    dropped = {c.lifted for c in checks if not c.feasible}
    assert dropped == {m for m in full_modes(9) if {6, 7, 8, 9} <= m}
    assert all("tip" in c.reason for c in checks if not c.feasible)
    assert len(mode_set("full", 9, robot=ROBOT)) == 219 - len(dropped)


def test_a_heavy_robot_with_weak_servos_loses_modes_to_torque():
    heavy = replace(ROBOT, link_mass=1.0)
    middle, tail = (check_mode(frozenset(m), heavy).peak_torque for m in ({5, 6}, {8, 9}))
    robot = replace(heavy, pitch_stall_torque=(middle + tail) / 2)
    checks = check_modes(tuple(full_modes(9)), robot)
    torque = [c for c in checks if c.realizable and not c.torque_ok]
    assert torque and all("stall torque" in c.reason for c in torque)
    assert frozenset({8, 9}) in {c.lifted for c in torque}  # the cantilever
    assert frozenset({5, 6}) not in {c.lifted for c in torque}


def test_a_config_mode_that_cannot_be_held_is_an_error():
    robot = replace(ROBOT, modes=(frozenset({6, 7, 8, 9}),))
    with pytest.raises(ValueError, match=r"\[6, 7, 8, 9\].*tip"):
        mode_set("config", 9, robot.modes, robot)


# ---- the old rule's failure -----------------------------------------------------------------
def test_mode_3_4_leaves_links_5_to_9_on_the_floor():
    """The old rule lifted an interior run with ψ_{a−1} = +δ and ψ_b = −δ, which levels link
    b+1 but leaves it (and everything behind) raised. The model's references put links 5..9
    on the floor for mode {3, 4}, and the model shows the old rule does not lift {3, 4}."""
    pose = rest(pitch_reference(frozenset({3, 4}), ROBOT), ROBOT)
    np.testing.assert_allclose(pose.z[4:], R, atol=1e-12)  # links 5..9
    assert pose.contact[3:].all() and pose.caster and pose.contact[0]
    np.testing.assert_allclose(pose.wheel_clearance[1:3], C, atol=1e-12)
    for mode in reduced_modes(9):  # the old rule lifts none of the paper's modes as meant
        old = rest(_old_rule(mode, 9), ROBOT)
        lifted = {int(i) + 2 for i in np.flatnonzero(~old.contact)}
        assert lifted != set(mode) or not old.caster, sorted(mode)


# ---- lifts between modes --------------------------------------------------------------------
def test_lift_path_keeps_the_common_wheels_down_and_respects_the_pitch_speed():
    h0, h1 = mode_clearances(frozenset({3, 4}), ROBOT), mode_clearances(frozenset({5, 6}), ROBOT)
    T = float(lift_duration(h0, h1, ROBOT))
    lam = np.linspace(0, 1, 201)
    path = psi_for_clearances(np.stack([lift_path(h0, h1, x) for x in lam]), ROBOT)
    rate = np.abs(np.diff(path, axis=0)).max() / (T / 200)
    assert rate <= ROBOT.pitch_speed
    assert 0.15 < T < 0.5
    pose = rest(path, ROBOT)
    common = (h0 == 0) & (h1 == 0)
    assert pose.contact[:, common].all() and pose.caster.all()
    # the wheels being lowered or lifted move monotonically
    moving = np.diff(pose.wheel_clearance[:, ~common], axis=0)
    assert np.all((moving >= -1e-12).all(axis=0) | (moving <= 1e-12).all(axis=0))
