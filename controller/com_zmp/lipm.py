"""Linear inverted pendulum with ZMP delay, eqs. (22)-(25).

    p = 1 / (1 + s T_p) p^d                                   (22)
    x'' = g / z_c (x - p)                                     (23)

State x := [x, x', p]^T (CoM position m, velocity m/s, ZMP m), input u = p^d
(the ZMP reference, m):

    d/dt x = A x + B u                                        (25)
    A = [[0, 1, 0], [g/z_c, 0, -g/z_c], [0, 0, -1/T_p]],  B = [0, 0, 1/T_p]^T

Discretised exactly (zero-order hold) at the control period.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import expm

G = 9.81


def omega(z_c: float, g: float = G) -> float:
    """omega_c = sqrt(g / z_c), rad/s."""
    return math.sqrt(g / z_c)


def lipm_matrices(z_c: float, t_p: float, g: float = G) -> tuple[np.ndarray, np.ndarray]:
    """A (3x3) and B (3x1) of eq. (25)."""
    if z_c <= 0 or t_p <= 0:
        raise ValueError("z_c and T_p must be positive")
    w2 = g / z_c
    A = np.array([[0.0, 1.0, 0.0], [w2, 0.0, -w2], [0.0, 0.0, -1.0 / t_p]])
    B = np.array([[0.0], [0.0], [1.0 / t_p]])
    return A, B


def discretize(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH discretisation: x[k+1] = Ad x[k] + Bd u[k]."""
    n, m = A.shape[0], B.shape[1]
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A
    M[:n, n:] = B
    E = expm(M * dt)
    return E[:n, :n], E[:n, n:]


def simulate(Ad: np.ndarray, Bd: np.ndarray, x0: np.ndarray, u: np.ndarray) -> np.ndarray:
    """States x[0..N] for inputs u[0..N-1] (N,) or (N, m)."""
    u = np.asarray(u, dtype=float).reshape(len(u), -1)
    xs = np.empty((len(u) + 1, len(x0)))
    xs[0] = x0
    for k in range(len(u)):
        xs[k + 1] = Ad @ xs[k] + Bd @ u[k]
    return xs
