"""The CoM estimate under a push in the closed loop (controller/estimation/
com_estimator.py's third state and accelerometer, wired in the stabilizer):
the realistic plant, in-process, the push sweep's 4-step walk, pushed to the
left in the middle of its first double support."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from controller.daemon import Core
from liptrack.config import load_config
from liptrack.lab.experiments import PHASES, PUSH_DURATION
from simrobot.emulator import Emulator

pytestmark = pytest.mark.integration

SEED = 3  # a tuning seed
IMPULSE = 6.0  # N s, survived with either filter
ON = {"com_dist_std": 20.0, "com_imu_std": 2.0}  # the values docs/equations.md measured


def velocity_error(gains: dict[str, float]) -> np.ndarray:
    """The estimate's lateral CoM velocity less the truth's (m/s, ground frame)
    on every tick from the push's start to 50 ms after its end."""
    cfg = load_config(None)
    cfg = replace(cfg, sim=replace(cfg.sim, seed=SEED, terrain="flat"))
    core, emu = Core(cfg), Emulator(cfg.sim)
    core.reset_count = emu.reset_count
    if gains:
        core.set_params(gains)
    at = PHASES["walking-double"][0]
    start = None
    errs: list[float] = []
    try:
        for k in range(4000):
            s = emu.sensors()
            core.last_tick = s.tick
            emu.set_command(core.step(s))
            core.stab.finish_log()
            emu.step()
            truth = emu.truth()
            assert core.state != "fallen", (k, core.reason)
            if k == 10:
                core.request_start("walk", None, None, {"steps": 4})
            if start is None and core.state == "walking":
                start = k
                emu.schedule_push(np.array([0.0, IMPULSE / PUSH_DURATION, 0.0]), PUSH_DURATION, (k + 1) * 0.005 + at)
            if start is not None:
                t = (k - start) * 0.005
                if at <= t <= at + PUSH_DURATION + 0.05:
                    yaw = core.stab.log["ground"][3]
                    v_true = -math.sin(yaw) * truth.com_vel[0] + math.cos(yaw) * truth.com_vel[1]
                    errs.append(float(core.stab.log["com_vel"][1]) - v_true)
                if t > at + 2.0:
                    break
    finally:
        core.executor.shutdown(wait=False)
    assert len(errs) > 25, "the push was not reached"
    return np.array(errs)


def test_the_accelerometer_keeps_the_velocity_estimate_on_a_push():
    """During the push and 50 ms after it: with the third state and the
    accelerometer the estimate follows the truth's lateral CoM velocity within
    30 mm/s rms; the two-state filter (the default) lags it by more than twice
    that (measured: 10.5 and 48.4 mm/s)."""
    on = velocity_error(ON)
    off = velocity_error({})
    rms_on, rms_off = (float(np.sqrt(np.mean(e**2))) for e in (on, off))
    assert rms_on < 0.03, rms_on
    assert rms_off > 2.0 * rms_on, (rms_off, rms_on)
