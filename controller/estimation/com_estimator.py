"""CoM position and velocity in the ground frame: a steady-state Kalman filter
on the linear inverted pendulum (eq. 23).

Per horizontal axis, state [c, c'] with c'' = omega^2 (c - p): predicted with
the measured ZMP p, corrected with the kinematic CoM (forward kinematics of
the encoders and the estimated pelvis attitude, relative to the support
foot). The gain is the steady-state Kalman gain of that model.

liptrack's addition (off with ``dist_std = 0``): a third state d, the CoM
acceleration the pendulum does not explain (a push, a hand on the robot, the
model's own error), so c'' = omega^2 (c - p) + d with d a random walk. With
``imu_std > 0`` the pelvis accelerometer (its specific force turned into the
ground frame, gravity taken off) measures omega^2 (c - p) + d as well. The
kinematic CoM alone sees a push only once it has moved the body; the
accelerometer sees it as it starts, and the pendulum reading the measured ZMP
even takes it the wrong way at first (the feet's load shifts towards the
push, which the model reads as an acceleration away from it).
docs/equations.md, "The CoM estimate under a push".
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm, solve_discrete_are


@dataclass(frozen=True)
class ComEstimatorParams:
    z_c: float = 0.87
    g: float = 9.81
    dt: float = 0.005
    meas_std_m: float = 0.002
    """Kinematic CoM measurement noise, m."""
    accel_std: float = 1.5
    """Unmodelled CoM acceleration (process noise), m/s^2."""
    dist_std: float = 0.0
    """Random-walk rate of the unexplained acceleration d, m/s^2 per sqrt(s);
    0: no d (the two-state filter)."""
    imu_std: float = 0.0
    """Noise of the pelvis accelerometer taken as the CoM's acceleration,
    m/s^2; 0: not used. Used only with ``dist_std > 0``."""


class ComEstimator:
    """Discrete model matrices and gain; the state is passed in and out as a
    (3, 2) array: rows [position, velocity, unexplained acceleration d],
    columns (x, y); m, m/s, m/s^2."""

    def __init__(self, params: ComEstimatorParams) -> None:
        self.params = params
        w2 = params.g / params.z_c
        self._w2 = w2
        dt = params.dt
        n = 3 if params.dist_std > 0.0 else 2
        self.n = n
        Ac = np.zeros((n, n))
        Ac[0, 1], Ac[1, 0] = 1.0, w2
        if n == 3:
            Ac[1, 2] = 1.0
        Bc = np.zeros((n, 1))
        Bc[1, 0] = -w2
        M = np.zeros((n + 1, n + 1))
        M[:n, :n] = Ac
        M[:n, n:] = Bc
        E = expm(M * dt)
        Ad, Bd = E[:n, :n], E[:n, n]
        G_ = np.zeros((n, 1))
        G_[0, 0], G_[1, 0] = 0.5 * dt * dt, dt
        Q = G_ @ G_.T * params.accel_std**2
        self.use_imu = n == 3 and params.imu_std > 0.0
        if n == 3:
            Q[2, 2] = params.dist_std**2 * dt
        if self.use_imu:
            C = np.array([[1.0, 0.0, 0.0], [w2, 0.0, 1.0]])
            R = np.diag([params.meas_std_m**2, params.imu_std**2])
        else:
            C = np.zeros((1, n))
            C[0, 0] = 1.0
            R = np.array([[params.meas_std_m**2]])
        P = solve_discrete_are(Ad.T, C.T, Q, R)
        L = P @ C.T @ np.linalg.inv(C @ P @ C.T + R)  # (n, 1 or 2)
        # as plain floats: the per-tick step is scalar arithmetic
        self._Ad = tuple(tuple(r) for r in Ad.tolist())
        self._Bd = tuple(Bd.tolist())
        self._Lmat = L
        self._L = tuple(L[:, 0].tolist())
        self._L2 = tuple(L[:, 1].tolist()) if self.use_imu else None

    @property
    def Ad(self) -> np.ndarray:
        """Discrete state matrix (n, n) over one ``dt``."""
        return np.array(self._Ad)

    @property
    def Bd(self) -> np.ndarray:
        """Discrete input (ZMP) vector (n,) over one ``dt``."""
        return np.array(self._Bd)

    @property
    def L(self) -> np.ndarray:
        """Steady-state Kalman gain (n, m): columns the kinematic CoM position
        and (with the accelerometer) its acceleration reading."""
        return self._Lmat.copy()

    def step(
        self,
        state: np.ndarray,
        c_meas: np.ndarray,
        p_meas: np.ndarray | None,
        ticks: int = 1,
        acc_meas: tuple[float, float] | None = None,
    ) -> np.ndarray:
        """One tick. ``state``: (3, 2) array (a (2, 2) one is taken with d = 0),
        rows [position, velocity, d], columns (x, y), m, m/s and m/s^2.
        ``c_meas``: kinematic CoM (x, y); ``p_meas``: measured ZMP (x, y) or
        None (no contact: ballistic, use c as the ZMP). ``acc_meas``: the
        pelvis' horizontal acceleration in the ground frame (x, y), m/s^2, or
        None; used with ``imu_std > 0`` and a measured ZMP.
        ``ticks``: how many ``dt`` have passed since the last step (the model
        predicts over all of them, the ZMP held; then one correction).
        Returns a new (3, 2) state."""
        # scalar arithmetic: small matrix products in numpy cost more in call
        # overhead than their arithmetic
        rows = state.tolist()
        (x0, y0), (x1, y1) = rows[0], rows[1]
        x2, y2 = rows[2] if len(rows) > 2 else (0.0, 0.0)
        px, py = (x0, y0) if p_meas is None else (float(p_meas[0]), float(p_meas[1]))
        ex, ey = float(c_meas[0]), float(c_meas[1])
        if self.n == 2:
            (a00, a01), (a10, a11) = self._Ad
            b0, b1 = self._Bd
            for _ in range(max(1, ticks)):
                x0, x1 = a00 * x0 + a01 * x1 + b0 * px, a10 * x0 + a11 * x1 + b1 * px
                y0, y1 = a00 * y0 + a01 * y1 + b0 * py, a10 * y0 + a11 * y1 + b1 * py
            ex, ey = ex - x0, ey - y0
            l0, l1 = self._L
            return np.array([[x0 + l0 * ex, y0 + l0 * ey], [x1 + l1 * ex, y1 + l1 * ey], [0.0, 0.0]])
        (a00, a01, a02), (a10, a11, a12), (_a20, _a21, a22) = self._Ad
        b0, b1, _b2 = self._Bd
        for _ in range(max(1, ticks)):
            x0, x1, x2 = a00 * x0 + a01 * x1 + a02 * x2 + b0 * px, a10 * x0 + a11 * x1 + a12 * x2 + b1 * px, a22 * x2
            y0, y1, y2 = a00 * y0 + a01 * y1 + a02 * y2 + b0 * py, a10 * y0 + a11 * y1 + a12 * y2 + b1 * py, a22 * y2
        ex, ey = ex - x0, ey - y0
        l0, l1, l2 = self._L
        x0, x1, x2 = x0 + l0 * ex, x1 + l1 * ex, x2 + l2 * ex
        y0, y1, y2 = y0 + l0 * ey, y1 + l1 * ey, y2 + l2 * ey
        if self._L2 is not None and acc_meas is not None and p_meas is not None:
            w2 = self._w2
            m0, m1, m2 = self._L2
            # innovations of both readings from the prior (one joint update)
            ax = float(acc_meas[0]) - (w2 * (x0 - l0 * ex - px) + x2 - l2 * ex)
            ay = float(acc_meas[1]) - (w2 * (y0 - l0 * ey - py) + y2 - l2 * ey)
            x0, x1, x2 = x0 + m0 * ax, x1 + m1 * ax, x2 + m2 * ax
            y0, y1, y2 = y0 + m0 * ay, y1 + m1 * ay, y2 + m2 * ay
        return np.array([[x0, y0], [x1, y1], [x2, y2]])

    @staticmethod
    def init(c_meas: np.ndarray) -> np.ndarray:
        """A state at ``c_meas`` (x, y), at rest, d = 0: (3, 2)."""
        s = np.zeros((3, 2))
        s[0] = np.asarray(c_meas, dtype=float)[:2]
        return s


def reframe(state: np.ndarray, origin_new_in_old: np.ndarray, yaw_new_in_old: float) -> np.ndarray:
    """Express a [position; velocity; ...] state (rows, columns (x, y)) given in
    an old ground frame in a new one placed at ``origin_new_in_old`` turned by
    ``yaw_new_in_old``: the position is moved and turned, every later row (a
    velocity, an acceleration) turned."""
    c, s = math.cos(yaw_new_in_old), math.sin(yaw_new_in_old)
    Rt = np.array([[c, s], [-s, c]])
    out = np.empty_like(state)
    out[0] = Rt @ (state[0] - np.asarray(origin_new_in_old)[:2])
    for i in range(1, state.shape[0]):
        out[i] = Rt @ state[i]
    return out
