"""The early support (``early_support_n``, wired in the stabilizer) in the
closed loop: the realistic plant, in-process, the push sweep's 4-step walk
pushed forward a quarter into its second single support. The swing foot
comes down ahead before the pattern lands it; taken as a support, it catches
the walk that otherwise falls sideways a second later (docs/equations.md)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from controller.daemon import Core
from liptrack.config import load_config
from liptrack.lab.experiments import PHASES, PUSH_DURATION
from liptrack.lab.run import _fallen
from simrobot.emulator import Emulator

pytestmark = pytest.mark.integration

SEED = 201  # a push tuning seed
IMPULSE = 13.5  # N s forward (the bisection without the option: 12.5 survived, 13.1 fell)


def pushed_walk_falls(gains: dict[str, float]) -> bool:
    """Whether the pushed 4-step walk falls (truth: pelvis tilt or height)."""
    cfg = load_config(None)
    cfg = replace(cfg, sim=replace(cfg.sim, seed=SEED, terrain="flat"))
    core, emu = Core(cfg), Emulator(cfg.sim)
    core.reset_count = emu.reset_count
    if gains:
        core.set_params(gains)
    at = PHASES["walking-early"][0]
    start = None
    try:
        for k in range(3000):
            s = emu.sensors()
            core.last_tick = s.tick
            emu.set_command(core.step(s))
            emu.step()
            t = emu.truth()
            if _fallen((t.tick, t.base_pos, t.base_quat)):
                return True
            if k == 10:
                core.request_start("walk", None, None, {"steps": 4})
            if start is None and core.state == "walking":
                start = k
                emu.schedule_push(np.array([IMPULSE / PUSH_DURATION, 0.0, 0.0]), PUSH_DURATION, (k + 1) * 0.005 + at)
            if start is not None and (k - start) * 0.005 > 6.5:
                return False
    finally:
        core.executor.shutdown(wait=False)
    raise AssertionError("the walk did not run to its end")


def test_an_early_foot_taken_as_support_catches_a_forward_push():
    assert pushed_walk_falls({}), "the default should fall to this push (the premise)"
    assert not pushed_walk_falls({"early_support_n": 200.0})
