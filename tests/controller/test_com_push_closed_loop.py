"""The CoM estimate under a push in the closed loop (controller/estimation/
com_estimator.py's third state and accelerometer, wired in the stabilizer):
the realistic plant, in-process, the push sweep's 4-step walk, pushed to the
left in the middle of its first double support."""

from __future__ import annotations

import math
from contextlib import closing

import numpy as np
import pytest
from pushed_walk import pushed_walk

from liptrack.lab.experiments import PHASES, PUSH_DURATION

pytestmark = pytest.mark.integration

SEED = 3  # a tuning seed
IMPULSE = 6.0  # N s, survived with either filter
ON = {"com_dist_std": 20.0, "com_imu_std": 2.0}  # the defaults since 2026-12-22 (docs/equations.md)
OFF = {"com_dist_std": 0.0, "com_imu_std": 0.0}  # the two-state filter


def velocity_error(gains: dict[str, float]) -> np.ndarray:
    """The estimate's lateral CoM velocity less the truth's (m/s, ground frame)
    on every tick from the push's start to 50 ms after its end."""
    at = PHASES["walking-double"][0]
    errs: list[float] = []
    with closing(pushed_walk(SEED, gains, "walking-double", (0.0, IMPULSE / PUSH_DURATION, 0.0))) as ticks:
        for core, truth, t in ticks:
            assert core.state != "fallen", core.reason
            if t is None:
                continue
            if at <= t <= at + PUSH_DURATION + 0.05:
                yaw = core.stab.log["ground"][3]
                v_true = -math.sin(yaw) * truth.com_vel[0] + math.cos(yaw) * truth.com_vel[1]
                errs.append(float(core.stab.log["com_vel"][1]) - v_true)
            if t > at + 2.0:
                break
    assert len(errs) > 25, "the push was not reached"
    return np.array(errs)


def test_the_accelerometer_keeps_the_velocity_estimate_on_a_push():
    """During the push and 50 ms after it: with the third state and the
    accelerometer the estimate follows the truth's lateral CoM velocity within
    30 mm/s rms; the two-state filter lags it by more than twice
    that (measured: 10.4 and 48.4 mm/s)."""
    on = velocity_error(ON)
    off = velocity_error(OFF)
    rms_on, rms_off = (float(np.sqrt(np.mean(e**2))) for e in (on, off))
    assert rms_on < 0.03, rms_on
    assert rms_off > 2.0 * rms_on, (rms_off, rms_on)
