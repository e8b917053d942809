"""ZMP preview control on the cart-table model (Kajita et al., ICRA 2003).

Cart-table (LIPM) model per horizontal axis, state [x, x', x''], jerk input u:

    x[k+1] = A x[k] + B u[k],   p[k] = C x[k],   C = [1, 0, -z_c / g]

The servo-type preview controller minimises sum Q_e e^2 + R du^2 with
e = p - p_ref, using the future ZMP reference over the preview horizon:

    u[k] = -G_i sum_{i<=k} e[i] - G_x x[k] - sum_{j=1}^{N} G_p[j] p_ref[k+j]

Gains from the discrete Riccati equation (scipy).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_discrete_are


@dataclass(frozen=True)
class PreviewGains:
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    Gi: float
    Gx: np.ndarray
    Gp: np.ndarray
    """Preview gains for p_ref[k+1..k+N]."""


def preview_gains(
    z_c: float, dt: float, horizon_s: float = 1.6, q_e: float = 1.0, r: float = 1e-6, g: float = 9.81
) -> PreviewGains:
    A = np.array([[1.0, dt, dt * dt / 2], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    B = np.array([[dt**3 / 6], [dt * dt / 2], [dt]])
    C = np.array([[1.0, 0.0, -z_c / g]])
    # augmented (error integral) system
    At = np.zeros((4, 4))
    At[0, 0] = 1.0
    At[0, 1:] = (C @ A).ravel()
    At[1:, 1:] = A
    Bt = np.zeros((4, 1))
    Bt[0, 0] = (C @ B).item()
    Bt[1:, :] = B
    Q = np.zeros((4, 4))
    Q[0, 0] = q_e
    R = np.array([[r]])
    P = solve_discrete_are(At, Bt, Q, R)
    S = R + Bt.T @ P @ Bt
    K = np.linalg.solve(S, Bt.T @ P @ At)
    Gi = K[0, 0]
    Gx = K[0, 1:].copy()
    N = int(round(horizon_s / dt))
    Ac = At - Bt @ K
    It = np.array([[1.0], [0.0], [0.0], [0.0]])
    X = -Ac.T @ P @ It
    Gp = np.empty(N)
    Gp[0] = -Gi
    for j in range(1, N):
        Gp[j] = np.linalg.solve(S, Bt.T @ X).item()
        X = Ac.T @ X
    return PreviewGains(A, B, C, float(Gi), Gx, Gp)


def preview_track(
    p_ref: np.ndarray, gains: PreviewGains, x0: np.ndarray | None = None, lead_in: int | None = None
) -> np.ndarray:
    """CoM states [x, x', x''] (len(p_ref), 3) whose cart-table ZMP tracks ``p_ref``.

    The reference beyond its end is held at its last value; before its start
    it is held at its first value for ``lead_in`` samples (default: the preview
    horizon), so the controller does not start with a jolt towards a change it
    sees coming. Those lead-in samples are simulated and dropped.
    """
    N0 = len(gains.Gp) if lead_in is None else lead_in
    if N0 > 0:
        full = preview_track(np.concatenate([np.full(N0, p_ref[0]), p_ref]), gains, x0, lead_in=0)
        return full[N0:]
    n = len(p_ref)
    N = len(gains.Gp)
    ext = np.concatenate([p_ref, np.full(N + 1, p_ref[-1])])
    x = np.array([p_ref[0], 0.0, 0.0]) if x0 is None else np.asarray(x0, dtype=float).copy()
    out = np.empty((n, 3))
    esum = 0.0
    A, B, C = gains.A, gains.B.ravel(), gains.C.ravel()
    for k in range(n):
        out[k] = x
        p = C @ x
        esum += p - ext[k]
        u = -gains.Gi * esum - gains.Gx @ x - gains.Gp @ ext[k + 1 : k + 1 + N]
        x = A @ x + B * u
    return out
