"""An in-process loop (one `Core`, one `Emulator`, no network), as the sweeps,
`experiment foot-loop` and bench's compute run, is the run the services make
over Zenoh: the same seed, config and start give the same ground truth."""

from dataclasses import replace

import pytest

from controller.daemon import Core
from liptrack.config import load_config
from liptrack.lab.run import RunOptions, run_scenario
from simrobot.emulator import Emulator

pytestmark = pytest.mark.integration

SEED = 7
TERRAIN = "rough:0.01:7"


def test_an_in_process_loop_is_the_run_over_processes(tmp_path, monkeypatch):
    """Two steps on +-1 cm tiles, the realistic plant: `run_scenario` (emulator
    and controller processes, lockstep) against the same loop in one process
    that also reads its sensors twice on some ticks (a tool reading the reset
    count first, say). The walk starts at the first settled tick in both (the
    start request arrives before it), and the truth is the same to the bit on
    every tick both have."""
    monkeypatch.setenv("LIPTRACK_CACHE", str(tmp_path / "cache"))
    r = run_scenario(RunOptions(scenario="walk", overrides={"steps": 2}, seed=SEED, terrain=TERRAIN, keep_data=True))
    assert r.ok and not r.fell, r.error
    over = {t.tick: t for t in r.data["truth"]}

    cfg = load_config(None)
    cfg = replace(cfg, sim=replace(cfg.sim, seed=SEED, terrain=TERRAIN))
    core, emu = Core(cfg), Emulator(cfg.sim)
    core.reset_count = emu.sensors().reset_count  # a second read of tick 0
    mine = {}
    try:
        for k in range(max(over) + 1):
            s = emu.sensors()
            if k % 7 == 0:
                s = emu.sensors()
            mine[k] = emu.truth()
            core.last_tick = s.tick
            emu.set_command(core.step(s))
            emu.step()
            if k == 10:
                core.request_start("walk", None, None, {"steps": 2})
    finally:
        core.executor.shutdown(wait=False)
    common = sorted(set(over) & set(mine))
    assert len(common) > 1500 and common == list(range(common[0], common[-1] + 1))
    walking = [k for k in common if mine[k].com[0] - mine[common[0]].com[0] > 0.2]
    assert walking, "the walk did not move the robot forward by 0.2 m"
    for k in common:
        assert mine[k].base_pos == over[k].base_pos and mine[k].com == over[k].com, k
