"""The walking-time "up" window in the closed loop (controller/estimation/
tilt_window.py, wired in the stabilizer): the realistic plant, in-process,
an 8-step walk whose gyro bias estimate is set wrong by (2, -1.5) mrad/s as
it starts, as a short calibration can leave it."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from controller.daemon import Core
from liptrack.config import load_config
from liptrack.lab.run import quat_to_matrix
from simrobot.emulator import Emulator

pytestmark = pytest.mark.integration

SEED = 3  # a tuning seed
BIAS_ERROR = np.array([2e-3, -1.5e-3, 0.0])


def walk_tilt_error(window_s: float) -> np.ndarray:
    """The estimate's tilt error (rad) on every walking tick, against the
    accelerometer's own "up" in truth (the true up tilted by the emulator's
    accelerometer bias, which no IMU filter can see)."""
    cfg = load_config(None)
    cfg = replace(cfg, sim=replace(cfg.sim, seed=SEED, terrain="flat"))
    core, emu = Core(cfg), Emulator(cfg.sim)
    core.reset_count = emu.reset_count
    core.set_params({"tilt_window_s": window_s})
    errs: list[float] = []
    started = False
    try:
        for k in range(20000):
            s = emu.sensors()
            truth = emu.truth()
            core.last_tick = s.tick
            emu.set_command(core.step(s))
            emu.step()
            assert core.state != "fallen", (k, core.reason)
            if k == 10:
                core.request_start("walk", None, None, {"steps": 8})
            if core.state == "walking" and not started:
                att = core.stab.state.attitude
                core.stab.state.attitude = replace(att, bias=att.bias + BIAS_ERROR)
                started = True
            elif started and core.state != "walking":
                break
            if started:
                up = 9.81 * quat_to_matrix(truth.base_quat)[2] + emu.accel_bias + emu.errors.accel_bias
                v = core.stab.state.attitude.rot.dot(up / np.linalg.norm(up))
                errs.append(math.hypot(v[0], v[1]))
    finally:
        core.executor.shutdown(wait=False)
    assert len(errs) > 2000, "the walk did not run"
    return np.array(errs)


def test_the_window_corrects_a_gyro_bias_error_while_walking():
    """The last 3 s of the walk: within 4 mrad of the accelerometer's up with
    the window (measured: 1.6 mrad rms), and off by more than 8 mrad without
    it (measured: 11.9), the bias error drifting the tilt."""
    on = walk_tilt_error(1.2)
    off = walk_tilt_error(0.0)
    rms_on, rms_off = (float(np.sqrt(np.mean(e[-600:] ** 2))) for e in (on, off))
    assert rms_on < 4e-3, rms_on
    assert rms_off > 8e-3, rms_off
