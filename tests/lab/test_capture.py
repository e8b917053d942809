"""The ankle strategy's push limit on a schedule of supports (liptrack/maths/capture.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from liptrack.maths.capture import ankle_impulse_limit, future_weighted, spread_push_factor

OMEGA = math.sqrt(9.81 / 0.87)
MASS = 43.0


def test_future_weighted_of_a_constant_is_the_constant_and_of_a_step_the_exponential_mix():
    assert future_weighted(np.full(7, 0.05), 0.005, OMEGA) == pytest.approx(0.05)
    # 0.08 m for the first 0.3 s, 0.02 m after: 0.08 (1 - e^-0.3w) + 0.02 e^-0.3w
    dt = 0.005
    v = np.where(np.arange(400) * dt < 0.3, 0.08, 0.02)
    e = math.exp(-OMEGA * 0.3)
    assert future_weighted(v, dt, OMEGA) == pytest.approx(0.08 * (1 - e) + 0.02 * e, rel=1e-9)
    with pytest.raises(ValueError):
        future_weighted(np.array([]), dt, OMEGA)


def test_spread_push_factor():
    assert spread_push_factor(OMEGA, 0.0) == 1.0
    assert spread_push_factor(OMEGA, 0.1) == pytest.approx((1 - math.exp(-OMEGA * 0.1)) / (OMEGA * 0.1))
    assert 0.8 < spread_push_factor(OMEGA, 0.1) < 0.9


def _simulate(impulse: float, margin, duration: float, t_end: float = 4.0, h: float = 1e-4) -> np.ndarray:
    """The LIPM's deviation from its pattern after a push of ``impulse`` spread
    over ``duration``, with the ZMP held at its edge ``margin(t)`` (the best an
    ankle strategy can do against it): x'' = w^2 (x - p) + F / M."""
    x, v = 0.0, 0.0
    xs = []
    f = impulse / duration
    for i in range(int(t_end / h)):
        t = i * h
        a = OMEGA**2 * (x - margin(t)) + (f / MASS if t < duration else 0.0)
        v += a * h
        x += v * h
        xs.append(x)
    return np.array(xs)


@pytest.mark.parametrize("duration", [0.05, 0.1])
def test_the_limit_is_the_edge_of_what_the_pendulum_survives(duration):
    # the support shrinks from 8 cm of room to 2 cm after 0.3 s (a foot lifts)
    def margin(t: float) -> float:
        return 0.08 if t < 0.3 else 0.02

    dt = 0.005
    lim = ankle_impulse_limit(np.array([margin(k * dt) for k in range(800)]), dt, OMEGA, MASS, duration)
    # a little less: with its ZMP on the edge the pendulum comes back (over-corrects)
    assert _simulate(0.98 * lim, margin, duration)[-1] < 0.0
    # a little more: it diverges whatever the ZMP does within its room
    assert _simulate(1.02 * lim, margin, duration)[-1] > 1.0
    # the room of today alone would promise more than the pendulum survives:
    # (0.08 (1 - e^-0.3w) + 0.02 e^-0.3w) / 0.08 of it, 0.72
    full = ankle_impulse_limit(np.full(800, 0.08), dt, OMEGA, MASS, duration)
    assert lim < 0.75 * full


def test_the_limit_over_the_pattern_counts_the_footholds_to_come():
    from liptrack.lab.experiments import ankle_limit, ankle_limit_over_pattern

    g = spread_push_factor(OMEGA, 0.1)
    for d in ("forward", "backward", "left", "right"):
        # standing, the supports do not change: the capture point's room, for a spread push
        assert ankle_limit_over_pattern(d, "standing") == pytest.approx(ankle_limit(d, "standing") / g, rel=0.03), d
    # late in single support the capture point is at the front of the sole,
    # but the swing foot lands ahead of it within 0.2 s
    assert ankle_limit("forward", "walking-late") < 4.0
    assert ankle_limit_over_pattern("forward", "walking-late") > 5 * ankle_limit("forward", "walking-late")
    # in the middle of a double support the rear foot lifts within 0.11 s:
    # backward, where only the rear heel gave the room, the limit falls
    assert ankle_limit_over_pattern("backward", "walking-double") < ankle_limit("backward", "walking-double") / g


def test_a_zmp_that_reaches_the_edge_as_eq_22s_lag_keeps_one_over_one_plus_omega_t_p():
    # docs/equations.md: with T_p = 50 ms the ankle strategy keeps about 85 % of the bound
    dt = 0.001
    t = np.arange(20000) * dt
    for t_p in (0.02, 0.05):
        kept = future_weighted(1.0 - np.exp(-t / t_p), dt, OMEGA)
        assert kept == pytest.approx(1.0 / (1.0 + OMEGA * t_p), rel=0.01)
    assert 0.84 < 1.0 / (1.0 + OMEGA * 0.05) < 0.87
