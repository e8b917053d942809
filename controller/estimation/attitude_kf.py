"""Pelvis attitude estimation from the IMU: an error-state Kalman filter.

The servo layer of the paper (Section II-C) estimates the body posture from
rate gyros and G-sensors with a Kalman filter. This one estimates the
rotation pelvis-to-world R and the gyro bias b:

* predict with the gyro: R <- R exp([w - b]x dt);
* correct with the accelerometer's direction, which at rest is the "up"
  vector in the pelvis frame, R^T e_z. At rest (the caller knows: the
  walking pattern is standing still) it is trusted (``accel_dir_noise_rest``),
  which also calibrates the gyro bias; in motion the body's own accelerations
  make it a poor "up" and it is trusted little (``accel_dir_noise``), more so
  when | |a| - g | is large; an expected linear acceleration (world frame) can
  be given and is subtracted.

While walking, a window's mean "up" (the accelerometer's mean less the
body's change of velocity over the window, from the encoders:
controller/estimation/tilt_window.py) corrects the tilt and the bias once
per window (:func:`attitude_update_mean`).

Roll and pitch are observable; yaw is not (it follows the gyro and drifts
with the z bias), which the controller tolerates: it only uses yaw relative to
the feet, through the kinematics.

Error state: [dtheta (pelvis frame, rad), db (rad/s)], R_true = R exp([dtheta]x).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from liptrack.maths.rotations import exp_so3, inv3, log_so3, rodrigues_ab, rpy, rpy_of

G = 9.81


@dataclass(frozen=True)
class AttitudeParams:
    gyro_noise: float = 1e-3
    """Gyro angle random walk, rad/sqrt(s) (noise density of the rate)."""
    bias_walk: float = 2e-4
    """Gyro bias random walk, rad/s per sqrt(s): the gyro's own in-run drift
    (docs/robot-interface.md: 2e-4, the realistic plant's
    `gyro_bias_walk_rad_s`; it was 2e-5, from before the plant's bias
    drifted). It mattered little while walking, where the accelerometer's
    0.3 rad per tick left the bias barely observable (report seed 302: true
    x-bias 2.9 to 0.5 mrad/s over 18 s of flat walking, estimate 3.2 to 2.4 at
    2e-5 and 2.3 at 2e-4), before the walking-time window
    (:func:`attitude_update_mean`) made it observable."""
    accel_dir_noise: float = 0.3
    """Std of the accelerometer's direction in motion, rad (walking
    accelerations count as noise here, less the expected one the caller
    gives). At 1.0 the walk was gyro-only, and a residual bias error of
    ~2 mrad/s drifted the pitch by 10-20 mrad over a walk."""
    accel_dir_noise_rest: float = 0.02
    """Std of the accelerometer's direction at rest, rad. Small enough that
    the 2 s of standing before a walk pin the gyro bias down (at 0.1 they
    could not: the bias std after 2 s would be ~9 mrad/s)."""
    accel_dyn_gain: float = 4.0
    """Extra direction std per unit of | |a|/g - 1 |, rad."""
    rest_acc_max: float = 0.03
    """While the pattern stands still, the body counts as at rest only while
    its CoM acceleration (the LIPM's omega^2 (x - p), less its 1 s low-pass)
    is below this, m/s^2 (a 3 mrad tilt of "up"). Trusted during Fig. 9's step
    response, the accelerometer fed the body's acceleration into the attitude
    and the chest loop (the ZMP lag fell from 33 to 20 ms,
    tests/controller/test_zmp_loop.py)."""
    rest_baseline_s: float = 1.0
    """Time constant of that low-pass, s."""
    init_angle_std: float = 0.05
    init_bias_std: float = 0.01
    calib_bias_std: float = 3e-3
    """Std of the gyro bias after calibration, rad/s. The calibration takes the
    mean gyro rate of a stretch the robot is meant to hold still, but a
    position-servoed robot that starts by holding its measured posture sags
    into it for a second or two (1-2 mrad/s of pitch, in truth): pinning the
    bias to that mean (5e-4) kept a 2 mrad/s error for the whole session,
    which is why this is wide and the standing time refines it."""


@dataclass(frozen=True)
class AttitudeState:
    rot: np.ndarray
    """Pelvis-to-world rotation estimate (3x3)."""
    bias: np.ndarray
    """Gyro bias estimate (3,), rad/s."""
    cov: np.ndarray
    """Error covariance (6x6)."""

    def rpy(self) -> tuple[float, float, float]:
        return rpy_of(self.rot)


def attitude_init(accel: np.ndarray, params: AttitudeParams, yaw: float = 0.0) -> AttitudeState:
    """Initial estimate from one accelerometer reading (roll, pitch from gravity)."""
    a = np.asarray(accel, dtype=float)
    n = np.linalg.norm(a)
    if not 0.7 * G < n < 1.3 * G:
        roll = pitch = 0.0  # not at rest (e.g. free fall): start level, the filter converges
    else:
        roll = math.atan2(a[1], a[2])
        pitch = math.atan2(-a[0], math.hypot(a[1], a[2]))
    # yaw is a free choice here: give it no uncertainty to absorb corrections
    P = np.diag([params.init_angle_std**2] * 2 + [1e-8] + [params.init_bias_std**2] * 3)
    return AttitudeState(rpy(roll, pitch, yaw), np.zeros(3), P)


def attitude_calibrated(gyro_mean: np.ndarray, accel_mean: np.ndarray, params: AttitudeParams) -> AttitudeState:
    """The filter's start after a stretch of standing still: roll and pitch
    from the mean accelerometer reading, the mean gyro rate as the bias, with
    the bias std ``calib_bias_std`` (the stretch may not have been still)."""
    att = attitude_init(np.asarray(accel_mean, dtype=float), params)
    cov = att.cov.copy()
    cov[3:, 3:] = np.eye(3) * params.calib_bias_std**2
    return AttitudeState(att.rot, np.asarray(gyro_mean, dtype=float).copy(), cov)


def kinematic_body_rate(rot_pelvis_in_sole_0: np.ndarray, rot_pelvis_in_sole_1: np.ndarray, dt_s: float) -> np.ndarray:
    """Mean angular rate (rad/s, pelvis frame) of the pelvis relative to a sole
    over ``dt_s`` s, from the pelvis' rotation in the sole frame at both ends
    (encoder kinematics). With the sole flat on the floor it is the pelvis'
    rotation in the world: what a gyro measures, besides its bias."""
    return log_so3(rot_pelvis_in_sole_0.T @ rot_pelvis_in_sole_1) / dt_s


def attitude_predict(state: AttitudeState, gyro: np.ndarray, dt: float, params: AttitudeParams) -> AttitudeState:
    """Propagate over ``dt`` s with the gyro reading (rad/s, pelvis frame).

    F = [[dR^T, -I dt], [0, I]], P <- F P F^T + Q (two 6x6 products cost
    less than the eight 3x3 ones of the blocks).
    """
    w = np.asarray(gyro, dtype=float) - state.bias
    dR = exp_so3(w * dt)
    R = state.rot.dot(dR)
    F0, Q = _transition(dt, params)
    F = F0.copy()
    F[:3, :3] = dR.T
    Pn = F.dot(state.cov).dot(F.T)
    Pn[_DIAG6] += Q
    return AttitudeState(R, state.bias, Pn)


_DIAG6 = (np.arange(6), np.arange(6))
_TRANSITIONS: dict[tuple[float, float, float], tuple[np.ndarray, np.ndarray]] = {}


def _transition(dt: float, params: AttitudeParams) -> tuple[np.ndarray, np.ndarray]:
    """F of :func:`attitude_predict` but its rotation block (zero there), and
    the diagonal of Q, for ``dt`` s: cached, since dt takes few values."""
    key = (dt, params.gyro_noise, params.bias_walk)
    got = _TRANSITIONS.get(key)
    if got is None:
        F = np.zeros((6, 6))
        F[0, 3] = F[1, 4] = F[2, 5] = -dt
        F[3, 3] = F[4, 4] = F[5, 5] = 1.0
        qa = params.gyro_noise**2 * dt
        qb = params.bias_walk**2 * dt
        got = (F, np.array([qa, qa, qa, qb, qb, qb]))
        if len(_TRANSITIONS) > 64:
            _TRANSITIONS.clear()
        _TRANSITIONS[key] = got
    return got


def floats3(v: np.ndarray | list[float] | tuple[float, ...]) -> list[float]:
    """A 3-vector as three Python floats (an array's ``tolist`` is the cheap way)."""
    return v.tolist() if isinstance(v, np.ndarray) else [float(x) for x in v]


def accel_informative(norm_m_s2: float) -> bool:
    """Whether an accelerometer reading of this norm (m/s^2) says anything of
    "up": not in free fall, not in a hard impact."""
    return 0.2 * G <= norm_m_s2 <= 3.0 * G


def attitude_update(
    state: AttitudeState,
    accel: np.ndarray,
    params: AttitudeParams,
    lin_acc_world: np.ndarray | None = None,
    at_rest: bool = False,
) -> AttitudeState:
    """Correct with the accelerometer (specific force, m/s^2, pelvis frame).

    ``lin_acc_world``: the pelvis' expected linear acceleration (m/s^2) if known;
    ``at_rest``: the body is known to be still (trust the accelerometer).
    H = [[h]x, 0] with h = R^T up, the predicted direction of the reading.
    """
    a0, a1, a2 = floats3(accel)
    na = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
    if not accel_informative(na):
        return state  # free fall or a hard impact: no information on "up"
    ux, uy, uz = 0.0, 0.0, G
    if lin_acc_world is not None:
        lx, ly, lz = floats3(lin_acc_world)
        ux += lx
        uy += ly
        uz += lz
    nu = math.sqrt(ux * ux + uy * uy + uz * uz)
    ux, uy, uz = ux / nu, uy / nu, uz / nu
    rows = state.rot.tolist()
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = rows
    h0, h1, h2 = r00 * ux + r10 * uy + r20 * uz, r01 * ux + r11 * uy + r21 * uz, r02 * ux + r12 * uy + r22 * uz
    # h = R^T up, the predicted reading's direction; y - h its innovation
    innov = np.array([a0 / na - h0, a1 / na - h1, a2 / na - h2])
    Sk = np.array([[0.0, -h2, h1], [h2, 0.0, -h0], [-h1, h0, 0.0]])  # [h]x
    base = params.accel_dir_noise_rest if at_rest else params.accel_dir_noise
    sigma = base + params.accel_dyn_gain * abs(na / G - 1.0)
    P = state.cov
    PHt = P[:, :3].dot(Sk.T)  # (6, 3) = P H^T
    S = Sk.dot(PHt[:3])
    s2 = sigma * sigma
    S[0, 0] += s2
    S[1, 1] += s2
    S[2, 2] += s2
    K = PHt.dot(inv3(S))
    dx = K.dot(innov)
    R_new = _turned_orthonormal(rows, dx[:3].tolist())
    Pn = P - K.dot(PHt.T)  # (I - K H) P
    Pn += Pn.T  # symmetric again
    Pn *= 0.5
    return AttitudeState(R_new, state.bias + dx[3:], Pn)


def attitude_update_mean(
    state: AttitudeState,
    up_in_world: np.ndarray,
    rot_mid: np.ndarray,
    length_s: float,
    sigma: float,
    gate: float = math.inf,
) -> AttitudeState:
    """Correct with a window's mean "up" (controller/estimation/tilt_window.py):
    ``up_in_world``, the measured up in the estimated world, ``rot_mid`` the
    estimate at the window's middle, ``length_s`` its length, ``sigma`` the
    std of the measured direction (rad).

    With R_true = R exp([dtheta]x), the world-frame error e = R dtheta grows
    by -dt R db through the window, so the window saw its mean,
    e_end + (T/2) R_mid db, and measured up = e_z + e_z x that: the horizontal
    components are (-e_y, e_x). Both the tilt and the bias are corrected.
    A measurement whose innovation lies more than ``gate`` stds away
    (Mahalanobis distance) is dropped: the state is returned unchanged.
    """
    u = np.asarray(up_in_world, dtype=float)
    y = np.array([u[0], u[1]])
    A = state.rot
    B = (0.5 * length_s) * np.asarray(rot_mid, dtype=float)
    H = np.empty((2, 6))
    H[0, :3], H[0, 3:] = -A[1], -B[1]
    H[1, :3], H[1, 3:] = A[0], B[0]
    P = state.cov
    PHt = P.dot(H.T)
    S = H.dot(PHt)
    S[0, 0] += sigma * sigma
    S[1, 1] += sigma * sigma
    S_inv = np.linalg.inv(S)
    if float(y.dot(S_inv).dot(y)) > gate * gate:
        return state
    K = PHt.dot(S_inv)
    dx = K.dot(y)
    R_new = _turned_orthonormal(state.rot.tolist(), dx[:3].tolist())
    Pn = P - K.dot(PHt.T)
    Pn += Pn.T
    Pn *= 0.5
    return AttitudeState(R_new, state.bias + dx[3:], Pn)


def _turned_orthonormal(R: list[list[float]], w: list[float]) -> np.ndarray:
    """The rotation nearest to R exp([w]x) (one Gram-Schmidt pass), in scalar
    arithmetic: R's rows as lists, w a rotation vector (rad). Gram-Schmidt
    needs only the product's first two columns."""
    x, y, z = w
    sa, sb = rodrigues_ab(x, y, z)
    # exp([w]x)'s first two columns (Rodrigues, as exp_so3)
    e00, e10, e20 = 1.0 - sb * (y * y + z * z), sb * x * y + sa * z, sb * x * z - sa * y
    e01, e11, e21 = sb * x * y - sa * z, 1.0 - sb * (x * x + z * z), sb * y * z + sa * x
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R
    a0, a1, a2 = r00 * e00 + r01 * e10 + r02 * e20, r10 * e00 + r11 * e10 + r12 * e20, r20 * e00 + r21 * e10 + r22 * e20
    b0, b1, b2 = r00 * e01 + r01 * e11 + r02 * e21, r10 * e01 + r11 * e11 + r12 * e21, r20 * e01 + r21 * e11 + r22 * e21
    n = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
    x0, x1, x2 = a0 / n, a1 / n, a2 / n
    d = x0 * b0 + x1 * b1 + x2 * b2
    y0, y1, y2 = b0 - d * x0, b1 - d * x1, b2 - d * x2
    n = math.sqrt(y0 * y0 + y1 * y1 + y2 * y2)
    y0, y1, y2 = y0 / n, y1 / n, y2 / n
    return np.array(
        [
            [x0, y0, x1 * y2 - x2 * y1],
            [x1, y1, x2 * y0 - x0 * y2],
            [x2, y2, x0 * y1 - x1 * y0],
        ]
    )


def attitude_step(
    state: AttitudeState,
    gyro: np.ndarray,
    accel: np.ndarray,
    dt: float,
    params: AttitudeParams,
    lin_acc_world: np.ndarray | None = None,
    at_rest: bool = False,
) -> AttitudeState:
    """Predict then correct: one control tick."""
    return attitude_update(attitude_predict(state, gyro, dt, params), accel, params, lin_acc_world, at_rest)
