"""A notch filter on the measured foot torques of eq. (14) (liptrack's addition).

In single support the foot torque loop (eq. 14 on a position-servoed ankle)
meets a lightly damped mode of the body near 5.5 Hz. Identified on the
emulator (``liptrack experiment foot-loop``; docs/equations.md, "The foot
torque loop in single support"), the loop's gain there is 0.5-0.7 with its
phase within 20 degrees of -180, so the loop amplifies whatever excites that
mode about two to three times, more so the smaller D is. A notch in the
feedback path takes the loop's gain out at that frequency: the resonance is
no longer driven (the amplification moves to 3-4 Hz, at about the same
height). The torque reference is not filtered, and the notch passes a
constant or slow torque unchanged (its gain is 1 at 0 Hz).

The filter is the second-order band-stop of R. Bristow-Johnson's "Audio EQ
Cookbook" (bilinear transform, frequency pre-warped), run per channel in
direct form I:

    H(z) = (1 - 2 cos(w0) z^-1 + z^-2) / ((1 + a) - 2 cos(w0) z^-1 + (1 - a) z^-2)
    w0 = 2 pi f0 dt,  a = sin(w0) / (2 Q)

Pure functions and an explicit state; no I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class NotchCoeffs:
    """Normalised coefficients (a0 = 1) of :func:`notch_coeffs`."""

    b0: float
    b1: float
    b2: float
    a1: float
    a2: float


def notch_coeffs(f0_hz: float, q: float, dt: float) -> NotchCoeffs:
    """The band-stop at ``f0_hz`` (Hz) with quality factor ``q`` (the
    centre frequency over the -3 dB bandwidth), sampled every ``dt`` s.
    ``f0_hz`` must lie strictly between 0 and the Nyquist frequency."""
    if not 0.0 < f0_hz < 0.5 / dt:
        raise ValueError(f"notch frequency {f0_hz} Hz must be in (0, {0.5 / dt:g}) Hz at dt = {dt} s")
    if q <= 0.0:
        raise ValueError(f"notch quality factor must be positive, got {q}")
    w0 = 2.0 * math.pi * f0_hz * dt
    a = math.sin(w0) / (2.0 * q)
    c = math.cos(w0)
    n = 1.0 + a
    return NotchCoeffs(b0=1.0 / n, b1=-2.0 * c / n, b2=1.0 / n, a1=-2.0 * c / n, a2=(1.0 - a) / n)


def notch_gain(c: NotchCoeffs, f_hz: float, dt: float) -> complex:
    """The filter's frequency response at ``f_hz`` (Hz)."""
    z1 = complex(math.cos(2.0 * math.pi * f_hz * dt), -math.sin(2.0 * math.pi * f_hz * dt))  # z^-1
    return (c.b0 + c.b1 * z1 + c.b2 * z1 * z1) / (1.0 + c.a1 * z1 + c.a2 * z1 * z1)


class NotchState:
    """Per-channel history (x[k-1], x[k-2], y[k-1], y[k-2]) of ``n`` channels.

    Unprimed, the first sample primes it at rest on that sample (the
    filter's steady state for a constant input, its gain at 0 Hz being 1), so
    switching the notch on does not kick the output."""

    __slots__ = ("hist", "primed")

    def __init__(self, n: int) -> None:
        self.hist = [[0.0] * 4 for _ in range(n)]
        self.primed = False

    def reset(self) -> None:
        self.primed = False


def notch_step(state: NotchState, x: list[float], c: NotchCoeffs) -> list[float]:
    """Filter one sample per channel; ``state`` is updated. Returns the outputs."""
    h = state.hist
    if not state.primed:
        for i, v in enumerate(x):
            h[i] = [v, v, v, v]
        state.primed = True
    out = []
    for i, v in enumerate(x):
        x1, x2, y1, y2 = h[i]
        y = c.b0 * v + c.b1 * x1 + c.b2 * x2 - c.a1 * y1 - c.a2 * y2
        h[i] = [v, x1, y, y1]
        out.append(y)
    return out
