"""The vertical force damping (controller/posture_force/vertical_force.py):
its signs, clamp and time constant, and the damping it gives a body bouncing
on a stiff leg (a mass on a spring, the law run every 5 ms with the
commanded leg length one tick late)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.posture_force.vertical_force import VerticalForceParams, vertical_force_step

DT = 0.005
W = 43.0 * 9.81


def test_off_gives_no_offset():
    assert vertical_force_step(0.01, 2 * W, W, VerticalForceParams(d=0.0), DT) == 0.0


def test_a_heavy_landing_lowers_the_body_and_an_unloading_raises_it():
    p = VerticalForceParams(d=2000.0, t=0.3)
    down = vertical_force_step(0.0, W + 200.0, W, p, DT)
    up = vertical_force_step(0.0, W - 200.0, W, p, DT)
    assert down < 0.0 < up
    # eq. (14)'s rate, D^-1 times the error, over one tick (to first order)
    assert up == pytest.approx(200.0 / 2000.0 * DT, rel=0.01)


def test_clamp_and_return_to_neutral():
    p = VerticalForceParams(d=100.0, t=0.2, limit_m=0.02)
    z = 0.0
    for _ in range(200):
        z = vertical_force_step(z, 0.0, W, p, DT)  # in the air: legs extend
    assert z == pytest.approx(0.02)
    for _ in range(int(5 * 0.2 / DT)):
        z = vertical_force_step(z, W, W, p, DT)  # weight carried: back to zero with T
    assert abs(z) < 0.02 * math.exp(-4.5)


def _bounce(d: float) -> np.ndarray:
    """Force error (N) of a 43 kg body on a 177 kN/m leg (the sole bush at the
    toe's lever, README) that lands at 0.2 m/s, every 0.25 ms for 0.6 s; the
    leg's commanded length follows the law one 5 ms tick late."""
    m, k, c = 43.0, 177e3, 50.0  # a little structural damping
    p = VerticalForceParams(d=d, t=0.3)
    z = -m * 9.81 / k  # body height over the leg's rest length: at rest
    v = -0.2
    z_v = cmd = 0.0
    h = 0.00025
    out = []
    for i in range(int(0.6 / h)):
        f = k * (cmd - z) - c * v  # leg force on the body
        if i % int(DT / h) == 0:
            cmd = z_v  # last tick's command reaches the servo
            z_v = vertical_force_step(z_v, f, m * 9.81, p, DT)
        v += h * (f / m - 9.81)
        z += h * v
        out.append(f - m * 9.81)
    return np.array(out)


def test_it_damps_a_bounce_on_a_stiff_leg():
    off, on = _bounce(0.0), _bounce(2000.0)
    late = slice(int(0.2 / 0.00025), None)  # after 0.2 s
    rms_off = float(np.sqrt(np.mean(off[late] ** 2)))
    rms_on = float(np.sqrt(np.mean(on[late] ** 2)))
    assert rms_off > 200.0  # the bounce goes on (premise; measured 310 N)
    assert rms_on < 0.1 * rms_off, (rms_on, rms_off)  # measured 2.3 N
