"""Damping control (14), chest posture (1)-(3), foot torque (15)-(17), force difference (18)-(21)."""

import math

import numpy as np
import pytest

from controller.posture_force.chest_posture import ChestParams, ChestState, chest_posture_step, modified_chest_rotation
from controller.posture_force.damping import damping_step, damping_step_scalar
from controller.posture_force.foot_torque import (
    FootTorqueParams,
    FootTorqueState,
    foot_p_term,
    foot_tilt,
    foot_torque_step,
    hand_over,
    modified_foot_rotation,
)
from controller.posture_force.force_difference import (
    ForceDiffParams,
    ankle_heights,
    force_difference_step,
    modified_pelvis_rotation,
    pelvis_roll,
)
from liptrack.maths.rotations import rpy, rpy_of

DT = 0.005


def test_damping_step_response_time_constant():
    """Constant error e: delta -> T e / D with time constant T (eq. 14)."""
    D, T, e = 50.0, 0.2, 3.0
    d = 0.0
    trace = []
    for _ in range(1000):
        d = damping_step_scalar(d, e, 0.0, D, T, DT)
        trace.append(d)
    final = T * e / D
    assert d == pytest.approx(final, rel=1e-9)
    n_T = round(T / DT)  # after one time constant: 63.2 %
    assert trace[n_T - 1] == pytest.approx((1 - math.exp(-1)) * final, rel=1e-9)
    assert trace[3 * n_T - 1] == pytest.approx((1 - math.exp(-3)) * final, rel=1e-9)


def test_damping_returns_to_neutral_with_T():
    d = damping_step_scalar(0.1, 0.0, 0.0, 10.0, 0.1, 0.1)
    assert d == pytest.approx(0.1 * math.exp(-1))


def test_damping_vectorised_matches_scalar():
    v = damping_step(
        np.array([0.1, -0.2]), np.array([1.0, 2.0]), np.array([0.5, 0.0]), np.array([10, 20]), np.array([0.1, 0.3]), DT
    )
    assert v[0] == pytest.approx(damping_step_scalar(0.1, 1.0, 0.5, 10, 0.1, DT))
    assert v[1] == pytest.approx(damping_step_scalar(-0.2, 2.0, 0.0, 20, 0.3, DT))


def test_chest_posture_corrects_a_forward_lean():
    p = ChestParams(k_c=2.0, t_c=0.5)
    s = ChestState()
    for _ in range(1000):  # chest stuck 0.05 rad pitched forward of its reference
        s = chest_posture_step(s, 0.0, 0.0, 0.01, 0.05, p, DT)
    # steady state of eqs. (1)-(2): k_C T_C (ref - meas)
    assert s.dpitch == pytest.approx(-0.05 * 2.0 * 0.5, rel=1e-3)
    assert s.droll == pytest.approx(-0.01, rel=1e-3)
    R = modified_chest_rotation(np.eye(3), s)  # eq. (3)
    roll, pitch, yaw = rpy_of(R)
    assert pitch == pytest.approx(s.dpitch) and roll == pytest.approx(s.droll) and yaw == pytest.approx(0)


def test_chest_closed_loop_follows_reference():
    """On a chest that tilts as commanded, the loop removes a disturbance offset."""
    p = ChestParams(k_c=5.0, t_c=10.0)
    s = ChestState()
    offset = 0.04  # e.g. a compliance tilting the chest
    for _ in range(2000):
        pitch = s.dpitch + offset
        s = chest_posture_step(s, 0.0, 0.0, 0.0, pitch, p, DT)
    assert abs(s.dpitch + offset) < 0.04 * 0.1


def test_foot_torque_sign_and_steady_state():
    """A foot whose reaction torque is below its target tilts so as to raise it.

    Turning a foot by -dphi about x loads its +y edge, which raises the reaction
    torque about x; the controller therefore goes negative for a positive
    torque error, and positive dtheta for a positive pitch torque error.
    """
    p = FootTorqueParams(d_r=(100.0, 200.0), t_r=(0.2, 0.2), d_l=(100.0, 100.0), t_l=(0.1, 0.1))
    s = FootTorqueState()
    for _ in range(400):
        s = foot_torque_step(s, np.array([2.0, 4.0]), np.zeros(2), np.zeros(2), np.zeros(2), p, DT)
    assert s.r[0] == pytest.approx(-0.2 * 2.0 / 100.0, rel=1e-4)
    assert s.r[1] == pytest.approx(-0.2 * 4.0 / 200.0, rel=1e-4)
    assert s.l == (0.0, 0.0)
    R = modified_foot_rotation(np.eye(3), *s.r)
    assert np.allclose(R, rpy(s.r[0], s.r[1], 0))


def test_foot_torque_on_a_compliant_foot_converges_to_the_target():
    """Plant: reaction torque = -k (foot tilt) (a springy contact); the loop drives it to the target."""
    p = FootTorqueParams(d_r=(20.0, 20.0), t_r=(100.0, 100.0), d_l=(20.0, 20.0), t_l=(100.0, 100.0))
    k = 2000.0
    s = FootTorqueState()
    target = np.array([5.0, -3.0])
    for _ in range(2000):
        meas = -k * np.array(s.r)
        s = foot_torque_step(s, target, meas, np.zeros(2), np.zeros(2), p, DT)
    assert np.allclose(-k * np.array(s.r), target, rtol=0.02)


def test_foot_torque_clamped():
    p = FootTorqueParams(limit_rad=0.1)
    s = FootTorqueState()
    for _ in range(1000):
        s = foot_torque_step(s, np.array([1e4, 1e4]), np.zeros(2), np.zeros(2), np.zeros(2), p, DT)
    assert max(abs(v) for v in s.r) <= 0.1


def test_force_difference_and_realisations():
    p = ForceDiffParams(d=5000.0, t=0.2)
    z = 0.0
    # target: more on the left (f_L^d - f_R^d = 100 N), measured equal
    for _ in range(400):
        z = force_difference_step(z, 160.0, 260.0, 210.0, 210.0, p, DT)
    assert z == pytest.approx(0.2 * 100.0 / 5000.0, rel=1e-3)  # z_ctrl > 0: lengthen the left leg
    zr, zl = ankle_heights(0.0, 0.0, z)  # eqs. (19)-(20)
    assert zr == pytest.approx(z / 2) and zl == pytest.approx(-z / 2)
    phi = pelvis_roll(z, 0.16)  # eq. (21)
    assert phi == pytest.approx(z / 0.16)
    R = modified_pelvis_rotation(np.eye(3), phi)
    left_hip = R @ np.array([0, 0.08, 0])
    right_hip = R @ np.array([0, -0.08, 0])
    assert left_hip[2] - right_hip[2] == pytest.approx(0.16 * math.sin(phi))  # left hip up: left leg longer
    # single support: decays to neutral
    for _ in range(400):
        z = force_difference_step(z, 0.0, 421.0, 0.0, 421.0, p, DT, double_support=False)
    assert abs(z) < 1e-5


def test_foot_on_ground_uses_its_own_time_constant():
    """A foot in the air returns to neutral with T; standing on the ground with t_standing."""
    from controller.posture_force.foot_torque import FootTorqueParams, FootTorqueState, foot_torque_step

    p = FootTorqueParams(d_r=(150.0, 150.0), t_r=(0.5, 0.5), d_l=(150.0, 150.0), t_l=(0.5, 0.5), t_standing=5.0)
    st = FootTorqueState(r=(0.1, -0.1), l=(0.1, -0.1))
    z = np.zeros(3)
    for _ in range(200):  # 1 s, zero torque error
        st = foot_torque_step(st, z, z, z, z, p, 0.005, standing=(True, False))
    np.testing.assert_allclose(st.r, (0.1 * np.exp(-1 / 5.0), -0.1 * np.exp(-1 / 5.0)), rtol=1e-9)
    np.testing.assert_allclose(st.l, (0.1 * np.exp(-1 / 0.5), -0.1 * np.exp(-1 / 0.5)), rtol=1e-9)


def test_foot_on_the_ground_while_walking_uses_the_contact_time_constant():
    """foot_t_contact: a foot on the ground while walking leaks with it; in the
    air with its own T; standing still overrides both; 0/None keeps its own T."""
    from controller.posture_force.foot_torque import FootTorqueParams, FootTorqueState, foot_torque_step

    z = np.zeros(3)
    for t_contact, expect in ((2.0, 2.0), (None, 0.5)):
        p = FootTorqueParams(
            d_r=(150.0, 150.0), t_r=(0.5, 0.5), d_l=(150.0, 150.0), t_l=(0.5, 0.5), t_standing=5.0, t_contact=t_contact
        )
        st = FootTorqueState(r=(0.1, -0.1), l=(0.1, -0.1))
        for _ in range(200):  # 1 s, zero torque error; right on the ground walking, left in the air
            st = foot_torque_step(st, z, z, z, z, p, 0.005, standing=(False, False), contact=(True, False))
        np.testing.assert_allclose(st.r[0], 0.1 * np.exp(-1 / expect), rtol=1e-9)
        np.testing.assert_allclose(st.l[0], 0.1 * np.exp(-1 / 0.5), rtol=1e-9)
        st = FootTorqueState(r=(0.1, -0.1), l=(0.1, -0.1))
        for _ in range(200):  # standing still wins over contact
            st = foot_torque_step(st, z, z, z, z, p, 0.005, standing=(True, False), contact=(True, False))
        np.testing.assert_allclose(st.r[0], 0.1 * np.exp(-1 / 5.0), rtol=1e-9)


def test_a_foot_on_an_edge_uses_the_edge_damping():
    """foot_d_edge: a foot standing on an edge of its sole turns D / d_edge times
    as fast for the same torque error (eq. 14), both axes; a flat foot keeps
    its own D; with d_edge unset the edge flag changes nothing."""
    from controller.estimation.ground_slope import on_edge
    from controller.posture_force.foot_torque import FootTorqueParams, FootTorqueState, foot_torque_step

    err = np.array([-3.0, 2.0, 0.0])  # reaction-torque target minus measurement, N m
    z = np.zeros(3)
    steps = {}
    for d_edge in (60.0, None):
        p = FootTorqueParams(d_r=(150.0, 150.0), t_r=(0.5, 0.5), d_l=(150.0, 150.0), t_l=(0.5, 0.5), d_edge=d_edge)
        st = foot_torque_step(FootTorqueState(), err, z, err, z, p, 0.005, edge=(True, False))
        steps[d_edge] = st
    on, off = steps[60.0], steps[None]
    np.testing.assert_allclose(np.array(on.r) / np.array(on.l), [150.0 / 60.0] * 2, rtol=1e-9)
    np.testing.assert_allclose(off.r, off.l, rtol=1e-12)
    np.testing.assert_allclose(on.l, off.l, rtol=1e-12)
    # which feet stand on an edge: the CoP within 1 cm of the sole's boundary (or beyond)
    sx, sy = (-0.09, 0.13), (-0.055, 0.055)
    assert not on_edge(300.0, np.array([0.02, 0.0]), 40.0, sx, sy)
    assert on_edge(300.0, np.array([0.125, 0.0]), 40.0, sx, sy)  # toe
    assert on_edge(300.0, np.array([-0.085, 0.01]), 40.0, sx, sy)  # heel
    assert on_edge(300.0, np.array([0.0, -0.05]), 40.0, sx, sy)  # outer side of a right foot
    assert on_edge(300.0, np.array([0.2, 0.0]), 40.0, sx, sy)  # beyond: measurement noise
    assert not on_edge(20.0, np.array([0.125, 0.0]), 40.0, sx, sy)  # not in contact
    assert not on_edge(300.0, None, 40.0, sx, sy)


def test_foot_tilt_adds_a_proportional_term_in_eq_14s_direction():
    """foot_p_double: the tilt is eq. (14)'s state plus k_p times the torque
    error, in the direction eq. (14) itself integrates that error; k_p = 0 is
    the state alone; the sum is clamped like the state."""
    ref, meas = np.array([1.0, -2.0]), np.array([3.0, 1.0])  # reaction torques, N m
    assert foot_tilt((0.01, -0.02), foot_p_term(ref, meas, 0.0), 0.25) == (0.01, -0.02)
    got = foot_tilt((0.01, -0.02), foot_p_term(ref, meas, 1e-3), 0.25)
    assert got == pytest.approx((0.01 + 1e-3 * 2.0, -0.02 + 1e-3 * 3.0), abs=1e-15)
    # one tick of eq. (14) from zero on the same error moves the same way
    p = FootTorqueParams(d_r=(100.0, 100.0), t_r=(1.0, 1.0), d_l=(100.0, 100.0), t_l=(1.0, 1.0))
    st = foot_torque_step(FootTorqueState(), ref, meas, ref, meas, p, DT)
    assert np.sign(st.r) == pytest.approx(np.sign(np.array(got) - (0.01, -0.02)))
    assert foot_tilt((0.2, -0.2), foot_p_term(ref, meas, 0.1), 0.25) == pytest.approx((0.25, 0.1), abs=1e-15)


def test_a_change_of_the_proportional_gain_hands_its_step_to_eq_14s_state():
    """Bumpless transfer (foot_p_double acts in double support only): across a
    change of gain the tilt is continuous, the step goes into eq. (14)'s state
    (which its T then returns to neutral), and the clamp still holds."""
    ref, meas = np.array([1.0, -2.0]), np.array([3.0, 1.0])  # reaction torques, N m
    state = (0.01, -0.02)
    p_before = foot_p_term(ref, meas, 2.5e-4)  # double support
    tilt_before = foot_tilt(state, p_before, 0.25)
    for k_p_after in (0.0, 1e-3):  # lift-off; a live retune
        p_after = foot_p_term(ref, meas, k_p_after)
        handed = hand_over(state, p_before, p_after, 0.25)
        assert foot_tilt(handed, p_after, 0.25) == pytest.approx(tilt_before, abs=1e-15)
        assert handed != state
    # and back at touchdown: from zero to the double-support gain
    p_dbl = foot_p_term(ref, meas, 2.5e-4)
    handed = hand_over(state, (0.0, 0.0), p_dbl, 0.25)
    assert foot_tilt(handed, p_dbl, 0.25) == pytest.approx(state, abs=1e-15)
    assert hand_over((0.24, -0.24), (0.0, 0.0), (-0.1, 0.1), 0.25) == (0.25, -0.25)
