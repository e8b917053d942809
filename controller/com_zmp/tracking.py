"""LIPM tracking controller, eqs. (26)-(27), and the step-response feedback of eq. (24).

    u = p^d* = K (x^d - x) + p^d,   K := [k1, k2, k3]          (26)
    d/dt dx = (A - B K) dx                                     (27)

K comes from pole placement on (A, B) of eq. (25), by Ackermann's formula (one
input, three states). The paper's poles are (-13, -3, -omega_c), omega_c =
sqrt(g / z_c).

    p^d* = p^d - k_p (x - x^d) - k_d x' - p_aux               (24)

is the plain feedback of the identification experiment (Fig. 9:
k_p = -2.67, k_d = -0.34, p_aux = 2 cm).
"""

from __future__ import annotations

import cmath
from collections.abc import Sequence

import numpy as np

from controller.com_zmp.lipm import G, lipm_matrices, omega

DEFAULT_POLES: tuple[str, ...] = ("-13", "-3", "omega")
"""The paper's poles; ``omega`` stands for the pendulum's stable pole -omega_c."""


class GainError(ValueError):
    """Poles or gains that do not give a strictly stable closed loop."""


def parse_poles(spec: str | Sequence[str | float | complex], z_c: float, g: float = G) -> list[complex]:
    """Poles from ``"-13,-3,omega"`` or a sequence; ``omega``/``-omega``/``-w`` = -omega_c.

    Complex poles are written like ``-3+2j`` and must come with their conjugate.
    """
    items = spec.split(",") if isinstance(spec, str) else list(spec)
    out: list[complex] = []
    w = omega(z_c, g)
    for it in items:
        if isinstance(it, int | float | complex):
            out.append(complex(it))
            continue
        s = str(it).strip().lower().replace(" ", "")
        if s in ("omega", "-omega", "w", "-w", "omega_c", "-omega_c"):
            out.append(complex(-w))
            continue
        try:
            out.append(complex(s))
        except ValueError:
            raise GainError(f"pole {it!r} is not a number or 'omega'") from None
    return out


def check_poles(poles: Sequence[complex]) -> None:
    """Raise GainError unless three strictly stable poles, closed under conjugation."""
    if len(poles) != 3:
        raise GainError(f"need 3 poles for the 3-state LIPM, got {len(poles)}")
    for p in poles:
        if not cmath.isfinite(p):
            raise GainError(f"pole {p} is not finite")
        if p.real >= 0:
            raise GainError(f"pole {_fmt(p)} is not strictly stable (real part must be < 0)")
    cplx = sorted((p for p in poles if p.imag != 0), key=lambda p: (p.real, p.imag))
    if len(cplx) % 2 or any(abs(a - b.conjugate()) > 1e-9 for a, b in zip(cplx[::2], cplx[1::2])):
        raise GainError("complex poles must come in conjugate pairs")


def _fmt(p: complex) -> str:
    return f"{p.real:g}" if p.imag == 0 else f"{p.real:g}{p.imag:+g}j"


def tracking_gains(z_c: float, t_p: float, poles: Sequence[complex], g: float = G) -> np.ndarray:
    """K (3,) placing the eigenvalues of A - B K at ``poles`` (eq. 27)."""
    check_poles(poles)
    A, B = lipm_matrices(z_c, t_p, g)
    try:
        K = ackermann(A, B, poles)
    except np.linalg.LinAlgError as e:
        raise GainError(f"cannot place poles {[_fmt(p) for p in poles]}: {e}") from None
    check_gains(K, z_c, t_p, g)
    return K


def ackermann(A: np.ndarray, B: np.ndarray, poles: Sequence[complex]) -> np.ndarray:
    """K (n,) with eig(A - B K) = ``poles``, for one input (B of shape (n, 1)).

    Ackermann's formula: K = [0 ... 0 1] C^-1 phi(A), with C = [B, AB, ...,
    A^(n-1) B] the controllability matrix and phi the polynomial whose roots
    are the poles. Raises LinAlgError if (A, B) is not controllable.
    """
    n = A.shape[0]
    b = np.asarray(B, dtype=float).reshape(n)
    cols = [b]
    for _ in range(n - 1):
        cols.append(A @ cols[-1])
    C = np.column_stack(cols)
    if np.linalg.cond(C) > 1e12:
        raise np.linalg.LinAlgError("(A, B) is not controllable")
    coeffs = np.real_if_close(np.poly(np.asarray(poles, dtype=complex)))
    if np.iscomplexobj(coeffs):
        raise np.linalg.LinAlgError("complex poles must come with their conjugates")
    phi = np.zeros_like(A, dtype=float)
    for c in coeffs:  # Horner: phi(A) = (((A + c1) A + c2) A + ...)
        phi = phi @ A + c * np.eye(n)
    e_n = np.zeros(n)
    e_n[-1] = 1.0
    return np.linalg.solve(C.T, e_n) @ phi


def closed_loop_poles(K: Sequence[float], z_c: float, t_p: float, g: float = G) -> np.ndarray:
    """Eigenvalues of A - B K (eq. 27), sorted by real part."""
    A, B = lipm_matrices(z_c, t_p, g)
    ev = np.linalg.eigvals(A - B @ np.asarray(K, dtype=float).reshape(1, 3))
    return ev[np.argsort(ev.real)]


def check_gains(K: Sequence[float], z_c: float, t_p: float, g: float = G) -> None:
    """Raise GainError unless A - B K is strictly stable."""
    k = np.asarray(K, dtype=float)
    if k.shape != (3,) or not np.all(np.isfinite(k)):
        raise GainError("K must be 3 finite numbers")
    ev = closed_loop_poles(k, z_c, t_p, g)
    if np.any(ev.real >= 0):
        raise GainError(f"K = {k.tolist()} gives unstable closed-loop poles {[_fmt(p) for p in ev]}")


def tracking_control(K: Sequence[float], x_ref: Sequence[float], x: Sequence[float], p_ref: float) -> float:
    """Eq. (26): the modified ZMP reference p^d* = K (x^d - x) + p^d (m).

    ``x_ref``, ``x``: [CoM position m, CoM velocity m/s, ZMP m] along one axis.
    """
    return float(K[0] * (x_ref[0] - x[0]) + K[1] * (x_ref[1] - x[1]) + K[2] * (x_ref[2] - x[2]) + p_ref)


def step_response_control(
    p_ref: float, x: float, x_ref: float, xdot: float, k_p: float, k_d: float, p_aux: float
) -> float:
    """Eq. (24): p^d* = p^d - k_p (x - x^d) - k_d x' - p_aux (m)."""
    return p_ref - k_p * (x - x_ref) - k_d * xdot - p_aux


def step_response_matrices(
    z_c: float, t_p: float, k_p: float, k_d: float, g: float = G
) -> tuple[np.ndarray, np.ndarray]:
    """Closed loop of eqs. (22)-(24) around x^d = p^d = 0 with input p_aux:
    d/dt [x, x', p] = Acl [x, x', p] + Bcl p_aux."""
    A, B = lipm_matrices(z_c, t_p, g)
    Kfb = np.array([[k_p, k_d, 0.0]])  # u = -k_p x - k_d x' - p_aux
    return A - B @ Kfb, -B
