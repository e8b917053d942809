"""The notch on eq. (14)'s measured foot torques (controller/posture_force/notch.py)."""

import math

import numpy as np
import pytest

from controller.posture_force.notch import NotchState, notch_coeffs, notch_gain, notch_step

DT = 0.005


def _run(c, x: np.ndarray) -> np.ndarray:
    st = NotchState(1)
    return np.array([notch_step(st, [float(v)], c)[0] for v in x])


@pytest.mark.parametrize(("f0", "q"), [(5.5, 1.0), (3.0, 0.5), (12.0, 4.0)])
def test_the_notch_passes_slow_and_fast_torques_and_stops_its_own_frequency(f0, q):
    c = notch_coeffs(f0, q, DT)
    assert abs(notch_gain(c, 0.0, DT)) == pytest.approx(1.0, abs=1e-12)
    assert abs(notch_gain(c, 0.5 / DT, DT)) == pytest.approx(1.0, abs=1e-9)
    assert abs(notch_gain(c, f0, DT)) < 1e-9
    # the -3 dB band is f0 / q wide (the bilinear transform pre-warped at f0)
    lo, hi = f0 * (math.sqrt(1 + 1 / (4 * q * q)) - 1 / (2 * q)), f0 * (math.sqrt(1 + 1 / (4 * q * q)) + 1 / (2 * q))
    for f in (lo, hi):
        assert abs(notch_gain(c, f, DT)) == pytest.approx(1 / math.sqrt(2), abs=0.03)


def test_the_filtered_signal_is_what_the_frequency_response_says():
    """A sine at f0 dies out; one at 1 Hz comes through with the gain and
    phase of :func:`notch_gain` (the recursion is the transfer function)."""
    c = notch_coeffs(5.5, 1.0, DT)
    t = np.arange(4000) * DT
    y = _run(c, np.sin(2 * math.pi * 5.5 * t))
    assert np.abs(y[-400:]).max() < 1e-3
    g = notch_gain(c, 1.0, DT)
    y = _run(c, np.sin(2 * math.pi * 1.0 * t))
    want = abs(g) * np.sin(2 * math.pi * 1.0 * t + np.angle(g))
    assert np.abs(y[-400:] - want[-400:]).max() < 1e-6


def test_the_first_sample_primes_the_filter_at_rest_and_channels_are_independent():
    c = notch_coeffs(5.5, 1.0, DT)
    st = NotchState(3)
    for _ in range(50):
        out = notch_step(st, [12.5, -3.0, 0.0], c)
    assert out == pytest.approx([12.5, -3.0, 0.0], abs=1e-12)  # no kick when it is switched on
    st.reset()
    assert notch_step(st, [1.0, 2.0, 3.0], c) == pytest.approx([1.0, 2.0, 3.0])


@pytest.mark.parametrize(("f0", "q"), [(0.0, 1.0), (100.0, 1.0), (150.0, 1.0), (5.5, 0.0)])
def test_bad_notch_settings_are_refused(f0, q):
    with pytest.raises(ValueError, match="notch"):
        notch_coeffs(f0, q, DT)


def test_the_stabilizer_feeds_eq_14_the_notched_torques_and_nothing_when_it_is_off(kin):
    """``foot_notch_hz``: off, the feet's measured torques reach eq. (14) as
    they are (the same objects); on, a 5.5 Hz oscillation of the x and y
    torques on top of a constant one is taken out and the z torque passes;
    switched off and on again, the filter starts at rest on the torques of
    then instead of from its old history."""
    from dataclasses import replace

    from controller.stabilizer import Stabilizer
    from liptrack.params import Gains

    assert Gains().foot_notch_hz == 5.5  # the default: on
    stab = Stabilizer(kin, replace(Gains(), foot_notch_hz=0.0), dt=DT)
    t_r, t_l = np.array([1.0, 2.0, 3.0]), np.array([-4.0, 5.0, 6.0])
    a, b = stab._notched(t_r, t_l)
    assert a is t_r and b is t_l
    stab.set_gains(replace(stab.gains, foot_notch_hz=5.5, foot_notch_q=1.0))
    base_r, base_l = np.array([10.0, -5.0, 0.7]), np.array([-3.0, 8.0, -0.2])
    out = []
    for k in range(2000):
        w = math.sin(2 * math.pi * 5.5 * k * DT)
        osc_r, osc_l = np.array([4 * w, -3 * w, w]), np.array([2 * w, 5 * w, -w])
        out.append(np.concatenate(stab._notched(base_r + osc_r, base_l + osc_l)))
    tail = np.array(out[-200:])
    want_xy = np.array([base_r[0], base_r[1], base_l[0], base_l[1]])
    assert np.abs(tail[:, [0, 1, 3, 4]] - want_xy).max() < 0.01  # 4 N m in, < 0.01 out
    assert np.ptp(tail[:, 2]) > 1.9 and np.ptp(tail[:, 5]) > 1.9  # z unfiltered
    stab.set_gains(replace(stab.gains, foot_notch_hz=0.0))
    stab._notched(base_r, base_l)
    stab.set_gains(replace(stab.gains, foot_notch_hz=5.5))
    a, b = stab._notched(base_r + 100.0, base_l)
    assert a == pytest.approx(base_r + 100.0) and b == pytest.approx(base_l)
