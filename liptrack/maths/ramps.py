"""Scalar ramps (pure functions)."""

from __future__ import annotations


def smoothstep(x: float) -> float:
    """3 x^2 - 2 x^3 on x clamped to [0, 1]: 0 to 1 with zero slope at both ends."""
    x = min(1.0, max(0.0, x))
    return x * x * (3.0 - 2.0 * x)
