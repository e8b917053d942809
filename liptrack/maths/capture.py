"""How large a push the ankle strategy can take on a fixed schedule of supports
(linear inverted pendulum, numpy only).

Along one horizontal direction the LIPM's divergent component of motion
xi = x + xdot / omega obeys xi' = omega (xi - p), p the ZMP. Its solution stays
bounded only if

    xi(0) = integral_0^inf omega e^(-omega t) p(t) dt.

A push of impulse I (N s) on a mass M adds I / (M omega) to xi. If the ZMP may
move by at most s(t) beyond the pattern's own (the distance from the pattern's
ZMP to the edge of the support the pattern stands on at t, in the push's
direction), the largest push any ankle strategy can take without a change of
footholds or timing is

    I_max = M omega W / g,   W = integral_0^inf omega e^(-omega t) s(t) dt,

with g = (1 - e^(-omega tau)) / (omega tau) for a push spread evenly over tau
seconds (a push spread in time moves xi less than the same impulse at once;
g = 1 for tau = 0). W is s(t) averaged over the future with the pendulum's
own time constant 1 / omega (0.3 s at z_c = 0.87 m): for a support that does
not change, it is s(0), the capture point's distance to the edge; in walking
the supports of the next few tenths of a second count as much as today's.
"""

from __future__ import annotations

import math

import numpy as np


def future_weighted(values: np.ndarray, dt: float, omega: float) -> float:
    """integral_0^inf omega e^(-omega t) v(t) dt for ``values`` v sampled every
    ``dt`` s, each held over its sample, the last held for ever. ``omega`` in 1/s."""
    v = np.asarray(values, dtype=float)
    if v.size == 0:
        raise ValueError("future_weighted needs at least one sample")
    if dt <= 0.0 or omega <= 0.0:
        raise ValueError("dt and omega must be positive")
    edges = np.exp(-omega * dt * np.arange(v.size + 1))
    return float(np.dot(v, edges[:-1] - edges[1:]) + v[-1] * edges[-1])


def spread_push_factor(omega: float, duration: float) -> float:
    """How much of an impulse spread evenly over ``duration`` s reaches xi,
    against the same impulse at once: (1 - e^(-omega tau)) / (omega tau)."""
    if duration < 0.0:
        raise ValueError("duration must be >= 0")
    x = omega * duration
    return 1.0 if x < 1e-9 else (1.0 - math.exp(-x)) / x


def ankle_impulse_limit(margins_m: np.ndarray, dt: float, omega: float, mass: float, duration: float = 0.0) -> float:
    """The largest push (N s) the LIPM survives with its ZMP kept within
    ``margins_m`` (m, s(t) from the push's start, sampled every ``dt`` s) of the
    pattern's ZMP in the push's direction, for a push of ``duration`` s on a
    ``mass`` kg pendulum: M omega W / g (module docstring)."""
    w = future_weighted(np.maximum(np.asarray(margins_m, dtype=float), 0.0), dt, omega)
    return mass * omega * w / spread_push_factor(omega, duration)
