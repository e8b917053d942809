"""The damping controller of eq. (14), the building block of the paper's
foot torque (eqs. 15-17) and foot force difference (eq. 18) controls.

    d(delta)/dt = D^-1 (tau^d - tau) - delta / T            (14)

D is the damping gain (the unit of tau per unit of delta per second, e.g.
N m / (rad/s) for a foot torque, N / (m/s) for a force difference), T the time
constant (s) that brings delta back to its neutral point when the error is
zero (a foot in the air). Discretised exactly for an error held over one
period (zero-order hold).
"""

from __future__ import annotations

import math

import numpy as np


def damping_step(
    delta: np.ndarray | float,
    tau_ref: np.ndarray | float,
    tau_meas: np.ndarray | float,
    D: np.ndarray | float,
    T: np.ndarray | float,
    dt: float,
) -> np.ndarray:
    """One step of eq. (14): the new delta after ``dt`` seconds.

    All arguments broadcast (one entry per axis or per foot). ``D`` and ``T``
    must be positive. With the error e = tau_ref - tau_meas held constant:
    delta(t+dt) = a delta(t) + (1 - a) T e / D, a = exp(-dt / T).
    """
    T_ = np.asarray(T, dtype=float)
    a = np.exp(-dt / T_)
    e = np.asarray(tau_ref, dtype=float) - np.asarray(tau_meas, dtype=float)
    return a * np.asarray(delta, dtype=float) + (1.0 - a) * T_ * e / np.asarray(D, dtype=float)


def damping_step_scalar(delta: float, tau_ref: float, tau_meas: float, D: float, T: float, dt: float) -> float:
    """:func:`damping_step` for plain floats (no array allocation)."""
    a = math.exp(-dt / T)
    return a * delta + (1.0 - a) * T * (tau_ref - tau_meas) / D
