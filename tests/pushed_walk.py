"""The push sweep's walk in one process (one `Core`, one `Emulator`, no
network), for the closed-loop push tests: the realistic plant, flat ground,
the sweep's 4-step walk pushed at the time of one of its phases."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import closing
from dataclasses import replace

import numpy as np

from controller.daemon import Core
from liptrack.config import load_config
from liptrack.lab.experiments import PHASES, PUSH_DURATION, WALK_STEPS
from liptrack.lab.run import _fallen
from liptrack.wire import Truth
from simrobot.emulator import Emulator


def pushed_walk(
    seed: int, gains: dict[str, float | str], condition: str, force_n: tuple[float, float, float], max_ticks: int = 4000
) -> Iterator[tuple[Core, Truth, float | None]]:
    """Yields (core, truth, t) after every tick: ``t`` the time since the walk
    began (s; None before). The start is requested at tick 10; the push of
    ``force_n`` (N, world) for the sweep's PUSH_DURATION starts at
    PHASES[condition]'s time after the walk began. ``gains`` override the
    defaults from the start. Close the generator (contextlib.closing) to stop
    the controller's workers."""
    cfg = load_config(None)
    cfg = replace(cfg, sim=replace(cfg.sim, seed=seed, terrain="flat"))
    core, emu = Core(cfg), Emulator(cfg.sim)
    core.reset_count = emu.reset_count
    if gains:
        core.set_params(gains)
    at = PHASES[condition][0]
    start = None
    try:
        for k in range(max_ticks):
            s = emu.sensors()
            core.last_tick = s.tick
            emu.set_command(core.step(s))
            core.stab.finish_log()
            emu.step()
            truth = emu.truth()
            if k == 10:
                core.request_start("walk", None, None, {"steps": WALK_STEPS})
            if start is None and core.state == "walking":
                start = k
                emu.schedule_push(np.asarray(force_n, dtype=float), PUSH_DURATION, (k + 1) * 0.005 + at)
            yield core, truth, None if start is None else (k - start) * 0.005
    finally:
        core.executor.shutdown(wait=False)


def pushed_walk_falls(
    seed: int, gains: dict[str, float | str], condition: str, force_n: tuple[float, float, float]
) -> bool:
    """Whether that pushed walk falls (truth: pelvis tilt or height) before
    6.5 s into the walk."""
    with closing(pushed_walk(seed, gains, condition, force_n, 3000)) as ticks:
        for _core, truth, t in ticks:
            if _fallen((truth.tick, truth.base_pos, truth.base_quat)):
                return True
            if t is not None and t > 6.5:
                return False
    raise AssertionError("the walk did not run to its end")
