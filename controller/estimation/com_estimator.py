"""CoM position and velocity in the ground frame: a steady-state Kalman filter
on the linear inverted pendulum (eq. 23).

Per horizontal axis, state [c, c'] with c'' = omega^2 (c - p): predicted with
the measured ZMP p, corrected with the kinematic CoM (forward kinematics of
the encoders and the estimated pelvis attitude, relative to the support
foot). The gain is the steady-state Kalman gain of that model.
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


class ComEstimator:
    """Discrete model matrices and gain; the state is passed in and out."""

    def __init__(self, params: ComEstimatorParams) -> None:
        self.params = params
        w2 = params.g / params.z_c
        dt = params.dt
        Ac = np.array([[0.0, 1.0], [w2, 0.0]])
        Bc = np.array([[0.0], [-w2]])
        M = np.zeros((3, 3))
        M[:2, :2] = Ac
        M[:2, 2:] = Bc
        E = expm(M * dt)
        Ad, Bd = E[:2, :2], E[:2, 2]
        C = np.array([[1.0, 0.0]])
        G_ = np.array([[0.5 * dt * dt], [dt]])
        Q = G_ @ G_.T * params.accel_std**2
        R = np.array([[params.meas_std_m**2]])
        P = solve_discrete_are(Ad.T, C.T, Q, R)
        L = (P @ C.T @ np.linalg.inv(C @ P @ C.T + R)).reshape(2)
        # as plain floats: the per-tick step is scalar arithmetic
        self._Ad = tuple(tuple(r) for r in Ad.tolist())
        self._Bd = tuple(Bd.tolist())
        self._L = tuple(L.tolist())

    @property
    def Ad(self) -> np.ndarray:
        """Discrete state matrix (2, 2) over one ``dt``."""
        return np.array(self._Ad)

    @property
    def Bd(self) -> np.ndarray:
        """Discrete input (ZMP) vector (2,) over one ``dt``."""
        return np.array(self._Bd)

    @property
    def L(self) -> np.ndarray:
        """Steady-state Kalman gain (2,) on the kinematic CoM position."""
        return np.array(self._L)

    def step(self, state: np.ndarray, c_meas: np.ndarray, p_meas: np.ndarray | None, ticks: int = 1) -> np.ndarray:
        """One tick. ``state``: (2, 2) array, rows [position, velocity], columns
        (x, y), m and m/s. ``c_meas``: kinematic CoM (x, y); ``p_meas``: measured
        ZMP (x, y) or None (no contact: ballistic, use c as the ZMP).
        ``ticks``: how many ``dt`` have passed since the last step (the model
        predicts over all of them, the ZMP held; then one correction)."""
        # scalar arithmetic: three 2x2 products in numpy cost more in call
        # overhead than their arithmetic
        (x0, y0), (x1, y1) = state.tolist()
        px, py = (x0, y0) if p_meas is None else (float(p_meas[0]), float(p_meas[1]))
        (a00, a01), (a10, a11) = self._Ad
        b0, b1 = self._Bd
        for _ in range(max(1, ticks)):
            x0, x1 = a00 * x0 + a01 * x1 + b0 * px, a10 * x0 + a11 * x1 + b1 * px
            y0, y1 = a00 * y0 + a01 * y1 + b0 * py, a10 * y0 + a11 * y1 + b1 * py
        ex, ey = float(c_meas[0]) - x0, float(c_meas[1]) - y0
        l0, l1 = self._L
        return np.array([[x0 + l0 * ex, y0 + l0 * ey], [x1 + l1 * ex, y1 + l1 * ey]])

    @staticmethod
    def init(c_meas: np.ndarray) -> np.ndarray:
        s = np.zeros((2, 2))
        s[0] = np.asarray(c_meas, dtype=float)[:2]
        return s


def reframe(state: np.ndarray, origin_new_in_old: np.ndarray, yaw_new_in_old: float) -> np.ndarray:
    """Express a (2, 2) [position; velocity] state given in an old ground frame
    in a new one placed at ``origin_new_in_old`` turned by ``yaw_new_in_old``."""
    c, s = math.cos(yaw_new_in_old), math.sin(yaw_new_in_old)
    Rt = np.array([[c, s], [-s, c]])
    out = np.empty_like(state)
    out[0] = Rt @ (state[0] - np.asarray(origin_new_in_old)[:2])
    out[1] = Rt @ state[1]
    return out
