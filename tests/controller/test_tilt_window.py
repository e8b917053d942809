"""The walking-time "up" window (controller/estimation/tilt_window.py) and its
attitude correction (attitude_kf.attitude_update_mean), on a synthetic body:
a pelvis that sways, bobs, turns and speeds up above a sole that stands
still, read by an ideal accelerometer and gyro."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.estimation.attitude_kf import (
    AttitudeParams,
    AttitudeState,
    attitude_predict,
    attitude_update,
    attitude_update_mean,
)
from controller.estimation.tilt_window import TiltWindowParams, TiltWindowState, tilt_window_step
from liptrack.maths.rotations import exp_so3, log_so3, rpy

G = 9.81
DT = 0.005
WEIGHT = 400.0
SOLE_IN_WORLD = np.array([0.05, -0.08, 0.0])


def pelvis_pos(t: float) -> np.ndarray:
    """A walk-like pelvis path: speeding up forward, a 50 mm lateral sway at
    0.42 Hz, a 10 mm bob at 0.83 Hz (m, world)."""
    return np.array(
        [0.05 * t * t + 0.02 * math.sin(2 * math.pi * 0.4 * t), 0.05 * math.sin(2 * math.pi * 0.42 * t), 0.8]
    ) + np.array([0.0, 0.0, 0.01 * math.sin(2 * math.pi * 0.83 * t)])


def pelvis_acc(t: float) -> np.ndarray:
    w1, w2, w3 = 2 * math.pi * 0.4, 2 * math.pi * 0.42, 2 * math.pi * 0.83
    ax = 0.1 - 0.02 * w1 * w1 * math.sin(w1 * t)
    return np.array([ax, -0.05 * w2 * w2 * math.sin(w2 * t), -0.01 * w3 * w3 * math.sin(w3 * t)])


def pelvis_rot(t: float) -> np.ndarray:
    """The pelvis' rotation in truth: rolling and pitching by 20 / 10 mrad, turning at 0.1 rad/s."""
    return rpy(0.02 * math.sin(2 * math.pi * 0.42 * t), 0.01 * math.sin(2 * math.pi * 0.83 * t), 0.1 * t)


def readings(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Ideal accelerometer (pelvis frame), gyro over the tick ending at t
    (pelvis frame), the sole point in the pelvis frame, the true rotation."""
    R = pelvis_rot(t)
    accel = R.T.dot(pelvis_acc(t) + np.array([0.0, 0.0, G]))
    gyro = log_so3(pelvis_rot(t - DT).T.dot(R)) / DT
    sole = R.T.dot(SOLE_IN_WORLD - pelvis_pos(t))
    return accel, gyro, sole, R


NO_BIAS = np.zeros(3)
"""The window is given the gyro less this bias: the synthetic gyro's rate is its own."""


def from_pelvis(rot_est: np.ndarray, sole_in_pelvis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The sole relative to the pelvis in the estimated world's axes (as the
    kinematics gives it under the estimate), for both feet."""
    p = rot_est.dot(sole_in_pelvis)
    return p, p


def run_window(err_world: np.ndarray, params: TiltWindowParams, fz: float = WEIGHT, t_start: float = 1.0):
    """Feed one window of ticks, the estimate off by ``err_world`` (a world-frame
    rotation vector: R_est = exp(-[err]x) R_true); return what it measured."""
    E = exp_so3(-err_world)
    st = TiltWindowState()
    out = None
    k = 0
    while out is None and k < 2000:
        t = t_start + k * DT
        accel, gyro, sole, R = readings(t)
        out = tilt_window_step(
            st, E.dot(R), accel, gyro, NO_BIAS, *from_pelvis(E.dot(R), sole), fz, 0.0, WEIGHT, DT, True, params
        )
        k += 1
    return out, k


def test_window_measures_up_through_the_gaits_accelerations():
    """The window's "up" in the estimated world is exp(-[err]x) e_z (to first
    order e_z + e_z x err), the estimate's tilt error, to 0.01 mrad, though the body accelerates by up to
    3.5 m/s^2 (a mean of the readings alone is off by the window's change of
    velocity: several mrad)."""
    params = TiltWindowParams(window_s=1.2)
    for err in (np.zeros(3), np.array([0.004, -0.003, 0.0]), np.array([-0.01, 0.006, 0.02])):
        meas, ticks = run_window(err, params)
        assert meas is not None and ticks == 241  # the first tick only reads the sole
        expected = exp_so3(-err).dot([0.0, 0.0, 1.0])
        assert np.abs(meas.up_in_world[:2] - expected[:2]).max() < 1e-5, (meas.up_in_world, expected)
    # the plain mean of the readings, for scale
    mean_f = np.mean([pelvis_acc(1.0 + k * DT) for k in range(240)], axis=0) / G
    assert np.abs(mean_f[:2]).max() > 5e-3


def test_window_is_dropped_without_a_loaded_foot_or_at_rest():
    params = TiltWindowParams(window_s=0.2)
    meas, ticks = run_window(np.zeros(3), params, fz=0.1 * WEIGHT)
    assert meas is None and ticks == 2000
    st = TiltWindowState()
    for k in range(100):
        accel, gyro, sole, R = readings(1.0 + k * DT)
        assert (
            tilt_window_step(st, R, accel, gyro, NO_BIAS, *from_pelvis(R, sole), WEIGHT, 0.0, WEIGHT, DT, False, params)
            is None
        )
    assert st.t == 0.0
    off = TiltWindowParams(window_s=0.0)
    meas, _ = run_window(np.zeros(3), off)
    assert meas is None


def walk_filter(window: bool, seconds: float = 30.0) -> tuple[float, np.ndarray]:
    """The attitude filter on the synthetic walk, its gyro biased by (2, -1.5)
    mrad/s and its bias estimate starting at zero (what a short calibration
    leaves): the per-tick update as while walking, with the window or
    without. Returns the final tilt error (rad) and bias error (rad/s)."""
    p = AttitudeParams()
    bias = np.array([2e-3, -1.5e-3, 0.0])
    cov = np.diag([1e-6, 1e-6, 1e-8, 3e-3**2, 3e-3**2, 3e-3**2])
    att = AttitudeState(pelvis_rot(0.0), np.zeros(3), cov)
    tw = TiltWindowParams(window_s=1.2 if window else 0.0)
    st = TiltWindowState()
    for k in range(1, int(seconds / DT)):
        t = k * DT
        accel, gyro, sole, R = readings(t)
        att = attitude_predict(att, gyro + bias, DT, p)
        att = attitude_update(att, accel, p)
        meas = tilt_window_step(
            st, att.rot, accel, gyro, NO_BIAS, *from_pelvis(att.rot, sole), WEIGHT, 0.0, WEIGHT, DT, True, tw
        )
        if meas is not None:
            att = attitude_update_mean(att, meas.up_in_world, meas.rot_mid, meas.length_s, meas.noise)
    up_est, up_true = att.rot[2], R[2]
    tilt = math.acos(min(1.0, float(np.dot(up_est, up_true))))
    return tilt, att.bias - bias


def test_window_pins_the_tilt_and_the_gyro_bias_while_walking():
    tilt_on, bias_err_on = walk_filter(True)
    tilt_off, bias_err_off = walk_filter(False)
    assert tilt_on < 1.5e-3, tilt_on
    assert np.abs(bias_err_on[:2]).max() < 3e-4, bias_err_on
    # per tick alone, the walk's accelerations pass into the tilt, and the bias is learnt slower
    assert tilt_off > 4 * tilt_on, (tilt_off, tilt_on)
    assert np.abs(bias_err_off[:2]).max() > 3 * np.abs(bias_err_on[:2]).max(), (bias_err_off, bias_err_on)


def test_window_spans_missed_ticks():
    """Realtime may miss sensor ticks: a cycle then spans two ticks (dt 10 ms),
    the gyro's turn and the sole's move over both. One tick in seven missed
    leaves the measured "up" within 0.02 mrad."""
    err = np.array([0.004, -0.003, 0.0])
    E = exp_so3(-err)
    st, params = TiltWindowState(), TiltWindowParams(window_s=1.2)
    t, last, out, cycles = 1.0, 1.0, None, 0
    while out is None:
        k = round((t - 1.0) / DT)
        t_next = t + (2 * DT if k % 7 == 3 else DT)
        accel, _, sole, R = readings(t)
        dt = max(t - last, DT)
        gyro = log_so3(pelvis_rot(last).T.dot(R)) / dt
        out = tilt_window_step(
            st, E.dot(R), accel, gyro, NO_BIAS, *from_pelvis(E.dot(R), sole), WEIGHT, 0.0, WEIGHT, dt, True, params
        )
        last, t, cycles = t, t_next, cycles + 1
    assert cycles < 241
    expected = E.dot([0.0, 0.0, 1.0])
    assert np.abs(out.up_in_world[:2] - expected[:2]).max() < 2e-5, (out.up_in_world, expected)


def test_missed_ticks_widen_the_window_and_an_outlier_is_dropped():
    """A window that missed ticks says so in its std (sqrt(noise^2 + n
    missed_noise^2)); a window "up" far beyond its std (a foot that slid, a
    stumble) leaves the estimate as it was, one within it corrects it."""
    params = TiltWindowParams(window_s=0.2)
    st = TiltWindowState()
    out, k = None, 0
    while out is None:
        accel, gyro, sole, R = readings(1.0 + k * DT)
        out = tilt_window_step(
            st, R, accel, gyro, NO_BIAS, *from_pelvis(R, sole), WEIGHT, 0.0, WEIGHT, DT, True, params, ticks=2
        )
        k += 1
    missed = k - 1  # every cycle but the first (which only reads the sole) spans one missed tick
    assert out.noise == pytest.approx(math.sqrt(params.noise**2 + missed * params.missed_noise**2))
    cov = np.diag([1e-6, 1e-6, 1e-8, 1e-6, 1e-6, 1e-6])
    att = AttitudeState(np.eye(3), np.zeros(3), cov)
    sigma = 0.005
    s_tilt = math.sqrt(1e-6 + sigma**2)  # the innovation's std along x (the bias term adds a little)
    far = np.array([3.0 * params.gate * s_tilt, 0.0, 1.0])
    near = np.array([0.5 * s_tilt, 0.0, 1.0])
    kept = attitude_update_mean(att, far / np.linalg.norm(far), np.eye(3), 0.2, sigma, params.gate)
    assert kept is att
    moved = attitude_update_mean(att, near / np.linalg.norm(near), np.eye(3), 0.2, sigma, params.gate)
    assert moved is not att and abs(moved.rot[0, 2]) > 0.0
