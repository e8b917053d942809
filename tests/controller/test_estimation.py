"""Attitude Kalman filter, ground frame (Fig. 8), ZMP measurement, CoM estimator."""

import math

import numpy as np
import pytest

from controller.estimation.attitude_kf import (
    AttitudeParams,
    attitude_init,
    attitude_step,
    kinematic_body_rate,
)
from controller.estimation.com_estimator import ComEstimator, ComEstimatorParams, reframe
from controller.estimation.ground_frame import GroundFrame, GroundTrack, ground_frame, relative
from controller.estimation.zmp_measure import FootSensorGeometry, foot_cop, sole_wrench, zmp_of_wrenches
from liptrack.maths.rotations import exp_so3, log_so3, rot_z, rpy, rpy_of

DT = 0.005
G = 9.81


def imu_reading(R, w_body, lin_acc_world=(0.0, 0.0, 0.0)):
    accel = R.T @ (np.array([0, 0, G]) + np.asarray(lin_acc_world))
    return np.asarray(w_body, float), accel


def test_kf_converges_from_wrong_initial_attitude():
    """Standing still (at rest: the accelerometer is trusted), a wrong start and
    a gyro bias are both corrected."""
    rng = np.random.default_rng(1)
    R_true = rpy(0.08, -0.12, 0.3)
    p = AttitudeParams()
    s = attitude_init(np.array([0, 0, G]), p)  # believes it is level
    bias = np.array([0.01, -0.008, 0.004])
    for _ in range(int(20 / DT)):
        gyro, acc = imu_reading(R_true, np.zeros(3))
        s = attitude_step(s, gyro + bias + rng.normal(0, 0.005, 3), acc + rng.normal(0, 0.05, 3), DT, p, at_rest=True)
    r, pch, _ = rpy_of(s.rot)
    assert r == pytest.approx(0.08, abs=0.005) and pch == pytest.approx(-0.12, abs=0.005)
    assert s.bias[:2] == pytest.approx(bias[:2], abs=0.003)


@pytest.mark.parametrize("hint", [False, True])
def test_kf_tracks_a_tilting_body_with_horizontal_accelerations(hint):
    """A body rocking in roll and pitch (0.1 rad at 1 Hz, 0.06 rad at 0.7 Hz) and
    turning, while its pelvis accelerates horizontally as in walking (0.8 m/s^2
    peaks, which tilt the accelerometer's "up" by up to 0.08 rad), with a gyro
    bias. Error after 4 s: a fraction of that tilt without help, and tiny when
    the expected acceleration is given (the controller gives the LIPM's).
    As in the controller, 2 s at rest first calibrate the filter."""
    rng = np.random.default_rng(2)
    p = AttitudeParams()
    R = np.eye(3)
    s = attitude_init(np.array([0, 0, G]), p)
    bias = np.array([0.002, -0.001, 0.0015])
    errs = []
    for _ in range(int(2 / DT)):
        gyro, acc = imu_reading(R, np.zeros(3))
        s = attitude_step(s, gyro + bias + rng.normal(0, 0.005, 3), acc + rng.normal(0, 0.05, 3), DT, p, at_rest=True)
    for k in range(int(12 / DT)):
        t = k * DT
        roll = 0.1 * math.sin(2 * math.pi * 1.0 * t)
        pitch = 0.06 * math.sin(2 * math.pi * 0.7 * t + 0.5)
        R_next = rpy(roll, pitch, 0.2 * t)
        w = log_so3(R.T @ R_next) / DT
        acc_world = np.array([0.8 * math.sin(2 * math.pi * 0.9 * t), 0.5 * math.sin(2 * math.pi * 0.45 * t), 0.0])
        gyro, acc = imu_reading(R_next, w, acc_world)
        s = attitude_step(
            s, gyro + bias + rng.normal(0, 0.005, 3), acc + rng.normal(0, 0.05, 3), DT, p, acc_world if hint else None
        )
        R = R_next
        if t > 4:
            er, ep, _ = rpy_of(s.rot)
            errs.append(max(abs(er - roll), abs(ep - pitch)))
    if hint:
        assert max(errs) < 0.004
    else:
        assert max(errs) < 0.025
        assert np.mean(errs) < 0.01


def test_exp_log_roundtrip():
    w = np.array([0.3, -0.2, 0.1])
    assert np.allclose(log_so3(exp_so3(w)), w)


def test_ground_frame_single_and_double_support():
    pr, pl = np.array([0.1, -0.08, 0.0]), np.array([0.3, 0.1, 0.02])
    Rr, Rl = rot_z(0.2), rot_z(-0.4)
    g = ground_frame("right", pr, Rr, pl, Rl)
    assert np.allclose(g.origin, pr) and g.yaw == pytest.approx(0.2)
    g = ground_frame("left", pr, Rr, pl, Rl)
    assert np.allclose(g.origin, pl) and g.yaw == pytest.approx(-0.4)
    g = ground_frame("double", pr, Rr, pl, Rl)
    assert np.allclose(g.origin, 0.5 * (pr + pl)) and g.yaw == pytest.approx(-0.1)
    # average heading across +-pi
    g = ground_frame("double", pr, rot_z(3.1), pl, rot_z(-3.1))
    assert abs(abs(g.yaw) - math.pi) < 1e-9
    # a tilted foot: heading of its x axis
    g = ground_frame("right", pr, rot_z(0.5) @ rpy(0.1, 0.2, 0), pl, Rl)
    assert g.yaw == pytest.approx(0.5, abs=1e-9)


def test_ground_frame_conversions_and_jumps():
    g = GroundFrame(np.array([1.0, 2.0, 0.0]), math.pi / 2)
    p = np.array([1.0, 3.0, 0.5])
    q = g.to_local(p)
    assert np.allclose(q, [1.0, 0.0, 0.5])
    assert np.allclose(g.to_parent(q), p)
    assert np.allclose(g.vec_to_local(np.array([0.0, 1.0, 0.0])), [1, 0, 0])
    # a walk: frames of successive footholds; the track maps each local point back
    frames = [GroundFrame(np.array([0.2 * k, (-1) ** k * 0.08, 0.0]), 0.1 * k) for k in range(6)]
    track = GroundTrack()
    for a, b in zip(frames, frames[1:]):
        track.jump(a, b)
        pt = np.array([0.05, 0.01, 0.0])
        assert np.allclose(track.to_track(pt), frames[0].to_local(b.to_parent(pt)))
    assert track.jumps == 5
    rel = relative(frames[0], frames[1])
    assert np.allclose(frames[0].to_parent(rel.origin), frames[1].origin)


def test_sole_wrench_removes_sole_weight_and_moves_to_foot_point():
    geom = FootSensorGeometry(sole_mass=0.5, sole_com=(0.02, 0.0, -0.03), sole_point=(0.0, 0.0, -0.04))
    # ground reaction of 200 N at a CoP 3 cm ahead, 1 cm left of the foot point
    fz, cop = 200.0, np.array([0.03, 0.01, -0.04])
    f_g = np.array([0, 0, fz])
    w = np.array([0, 0, -0.5 * G])
    f_s = f_g + w  # on the ankle: ground reaction minus the sole's weight
    t_s = np.cross(cop, f_g) + np.cross(np.array(geom.sole_com), w)  # about the sensor origin
    f, t = sole_wrench(np.concatenate([f_s, t_s]), np.eye(3), geom)
    assert np.allclose(f, f_g)
    assert np.allclose(foot_cop(f, t), cop[:2])


def test_zmp_of_two_feet():
    pr, pl = np.array([0.0, -0.08, 0.0]), np.array([0.0, 0.08, 0.0])
    fr, fl = np.array([0, 0, 300.0]), np.array([0, 0, 100.0])
    z, fz = zmp_of_wrenches([pr, pl], [fr, fl], [np.zeros(3), np.zeros(3)])
    assert fz == 400 and np.allclose(z, [0.0, (-0.08 * 300 + 0.08 * 100) / 400])
    assert zmp_of_wrenches([pr], [np.array([0, 0, 3.0])], [np.zeros(3)])[0] is None


def test_com_estimator_recovers_velocity_of_a_pendulum():
    p = ComEstimatorParams()
    est = ComEstimator(p)
    w2 = p.g / p.z_c
    rng = np.random.default_rng(0)
    c, v, zmp = np.array([0.0, 0.0]), np.array([0.1, -0.05]), np.array([0.02, -0.01])
    s = ComEstimator.init(c + rng.normal(0, 0.002, 2))
    errs = []
    for k in range(300):
        a = w2 * (c - zmp)
        c, v = c + v * DT + 0.5 * a * DT**2, v + a * DT
        s = est.step(s, c + rng.normal(0, 0.002, 2), zmp + rng.normal(0, 0.003, 2))
        if k > 100:
            errs.append(np.abs(s[1] - v).max())
    assert np.mean(errs) < 0.02


def test_com_estimator_spans_missed_ticks():
    """Sensors every third tick (two missed): with ``ticks=3`` the observer
    predicts over the whole 15 ms, so it follows the pendulum as it does at
    every tick; stepping as if 5 ms had passed, its velocity lags far behind."""
    p = ComEstimatorParams()
    est = ComEstimator(p)
    w2 = p.g / p.z_c
    zmp = np.array([0.02, -0.01])
    c, v = np.array([0.0, 0.0]), np.array([0.1, -0.05])
    s_span, s_one = ComEstimator.init(c), ComEstimator.init(c)
    s_span[1] = s_one[1] = v
    for _ in range(60):  # 0.9 s, sampled every 3 ticks
        for _ in range(3):
            a = w2 * (c - zmp)
            c, v = c + v * DT + 0.5 * a * DT**2, v + a * DT
        s_span = est.step(s_span, c, zmp, ticks=3)
        s_one = est.step(s_one, c, zmp)
    assert np.abs(s_span[1] - v).max() < 0.02 * np.abs(v).max()
    assert np.abs(s_one[1] - v).max() > 0.2 * np.abs(v).max()


def _pushed_pendulum(est: ComEstimator, seed: int, push_acc: float, t_push: tuple[float, float], n: int):
    """A pendulum on a fixed ZMP with an external acceleration ``push_acc``
    (m/s^2, along x) during ``t_push`` (s); noisy kinematic CoM (2 mm), ZMP
    (3 mm) and accelerometer (0.3 m/s^2). Returns per tick (true velocity,
    estimated velocity, estimated d), x axis."""
    p = est.params
    w2 = p.g / p.z_c
    rng = np.random.default_rng(seed)
    zmp = np.array([0.0, 0.0])
    c, v = np.array([0.0, 0.0]), np.array([0.0, 0.0])
    s = ComEstimator.init(c)
    out = []
    for k in range(n):
        ext = np.array([push_acc if t_push[0] <= k * DT < t_push[1] else 0.0, 0.0])
        a = w2 * (c - zmp) + ext
        c, v = c + v * DT + 0.5 * a * DT**2, v + a * DT
        acc = tuple(w2 * (c - zmp) + ext + rng.normal(0, 0.3, 2))
        s = est.step(s, c + rng.normal(0, 0.002, 2), zmp + rng.normal(0, 0.003, 2), acc_meas=acc)
        out.append((v[0], s[1, 0], s[2, 0]))
    return np.array(out)


def test_com_estimator_sees_a_push_sooner_with_the_accelerometer():
    """A 0.1 s push of 2.5 m/s^2 (100 N on 40 kg): at its end the two-state
    filter's velocity lags the truth by about half the push's 0.25 m/s (more
    than 0.1 m/s);
    the accelerometer's reading of the unexplained acceleration brings that
    under a fifth of the two-state filter's lag, and the d state alone
    (kinematics only) does not come close to it."""
    two = ComEstimator(ComEstimatorParams())
    kin = ComEstimator(ComEstimatorParams(dist_std=20.0))
    imu = ComEstimator(ComEstimatorParams(dist_std=20.0, imu_std=1.0))
    k_end = int(round(0.3 / DT)) - 1  # the push: 0.2-0.3 s
    lag = {}
    for name, est in (("two", two), ("kin", kin), ("imu", imu)):
        errs = [
            abs(r[k_end, 0] - r[k_end, 1])
            for r in (_pushed_pendulum(est, seed, 2.5, (0.2, 0.3), 80) for seed in range(5))
        ]
        lag[name] = float(np.mean(errs))
    assert lag["two"] > 0.1
    assert lag["imu"] < 0.2 * lag["two"]
    assert lag["kin"] > 2.0 * lag["imu"]


def test_com_estimator_learns_a_steady_external_acceleration():
    """A constant 0.5 m/s^2 pull (a hand on the robot): the d state settles on
    it and the velocity estimate has no steady bias, with or without the
    accelerometer; the two-state filter, which has no place for it, keeps a
    velocity bias."""
    for params in (ComEstimatorParams(dist_std=20.0), ComEstimatorParams(dist_std=20.0, imu_std=1.0)):
        r = _pushed_pendulum(ComEstimator(params), 1, 0.5, (0.0, 10.0), 200)
        tail = r[100:]
        assert abs(float(np.mean(tail[:, 2])) - 0.5) < 0.05
        assert abs(float(np.mean(tail[:, 1] - tail[:, 0]))) < 0.005
    r = _pushed_pendulum(ComEstimator(ComEstimatorParams()), 1, 0.5, (0.0, 10.0), 200)
    assert np.all(r[:, 2] == 0.0)
    assert abs(float(np.mean(r[100:, 1] - r[100:, 0]))) > 0.01


def test_com_estimator_with_d_spans_missed_ticks():
    """As test_com_estimator_spans_missed_ticks, for the three-state filter
    with the accelerometer: with ``ticks=3`` it follows the pendulum."""
    est = ComEstimator(ComEstimatorParams(dist_std=20.0, imu_std=1.0))
    w2 = est.params.g / est.params.z_c
    zmp = np.array([0.02, -0.01])
    c, v = np.array([0.0, 0.0]), np.array([0.1, -0.05])
    s = ComEstimator.init(c)
    s[1] = v
    for _ in range(60):
        for _ in range(3):
            a = w2 * (c - zmp)
            c, v = c + v * DT + 0.5 * a * DT**2, v + a * DT
        s = est.step(s, c, zmp, ticks=3, acc_meas=tuple(w2 * (c - zmp)))
    assert np.abs(s[1] - v).max() < 0.02 * np.abs(v).max()
    assert np.abs(s[2]).max() < 0.05


def test_reframe_state_turns_every_row_after_the_position():
    s = np.array([[0.3, 0.1], [0.2, 0.0], [0.0, 0.5]])
    out = reframe(s, np.array([0.3, 0.0]), math.pi / 2)
    assert np.allclose(out[0], [0.1, 0.0]) and np.allclose(out[1], [0.0, -0.2]) and np.allclose(out[2], [0.5, 0.0])


def test_reframe_state():
    s = np.array([[0.3, 0.1], [0.2, 0.0]])
    out = reframe(s, np.array([0.3, 0.0]), math.pi / 2)
    assert np.allclose(out[0], [0.1, 0.0]) and np.allclose(out[1], [0.0, -0.2])


def test_kinematic_body_rate_of_a_known_turn():
    """The pelvis turned by 2 mrad in pitch and 1 mrad in roll (its own axes)
    relative to the sole over 0.5 s: 4 and 2 mrad/s."""
    R0 = rpy(0.01, -0.02, 0.3)
    R1 = R0 @ exp_so3(np.array([0.001, 0.002, 0.0]))
    assert kinematic_body_rate(R0, R1, 0.5) == pytest.approx([0.002, 0.004, 0.0], abs=1e-9)


def test_calibration_takes_the_pelvis_settling_out_of_the_gyro_bias():
    """Both ankles pitch by 1 mrad over 0.67 s while the robot holds its
    posture (the legs above them turn with them, and so does the pelvis: a
    1.5 mrad/s sag the gyro sees). The calibration's bias is the gyro's own,
    not bias + sag."""
    from controller.motion.kinematics import Kinematics
    from controller.motion.pattern import default_stand_joints
    from controller.stabilizer import Stabilizer
    from liptrack import wire

    kin = Kinematics()
    stab = Stabilizer(kin, dt=DT)
    q0 = default_stand_joints(kin)
    q1 = q0.copy()
    for name in ("r_ankle_pitch", "l_ankle_pitch"):
        q1[wire.JOINT_NAMES.index(name)] += 0.001
    bias = np.array([0.002, -0.001, 0.0015])
    sag = stab.kinematic_rate(q0, q1, 0.67)
    assert abs(sag[1]) == pytest.approx(0.001 / 0.67, rel=0.02)
    got = stab.calibrate(bias + sag, np.array([0.0, 0.0, G]), q0, q1, 0.67)
    assert got == pytest.approx(bias, abs=1e-6)
    assert stab.state.attitude.bias == pytest.approx(bias, abs=1e-6)


def test_body_still_ignores_a_slow_offset_but_sees_an_acceleration():
    """The attitude filter's "at rest" test: a constant offset between the CoM
    estimate and the measured ZMP (what an attitude error of 5 mrad puts
    there) passes once its 1 s low-pass has caught up; a 2 cm step of the ZMP
    (Fig. 9's step response: 0.23 m/s^2 of CoM acceleration) does not."""
    from controller.motion.kinematics import Kinematics
    from controller.stabilizer import Stabilizer

    stab = Stabilizer(Kinematics(), dt=DT)
    st = stab.state
    st.com = np.array([[0.87 * 0.005, 0.0], [0.0, 0.0]])  # 5 mrad of tilt error, as a CoM offset
    st.last_zmp = np.zeros(2)
    still = [stab._body_still(True) for _ in range(int(4.0 / DT))]
    assert all(still[-100:])
    st.last_zmp = np.array([-0.02, 0.0])
    assert not stab._body_still(True)
