"""The tick pipeline and the controller core, in-process against the emulator
(no network): state machine, standing, fall detection, recorded-input replay."""

import numpy as np
import pytest

from controller.daemon import Core
from liptrack import wire
from liptrack.config import Config
from simrobot.emulator import Emulator


def closed_loop(core, emu, seconds, until=None, deliver=None):
    """``deliver(core)``: whether this tick's sensors reach the controller
    (default all); one that does not leaves the emulator on the last command."""
    for _ in range(int(seconds / 0.005)):
        s = emu.sensors()
        if deliver is None or deliver(core):
            core.last_tick = s.tick
            emu.set_command(core.step(s))
        emu.step()
        if until is not None and until(core):
            break
    return emu.truth()


def walk_ticks(core, emu, pat, start_tick, n_ticks):
    """Tick the closed loop ``n_ticks`` times, queuing the pattern ``pat`` at
    ``start_tick``; yields after each tick (its sensors) and fails on a fall."""
    for _ in range(n_ticks):
        s = emu.sensors()
        core.last_tick = s.tick
        if s.tick == start_tick:
            core.queued, core.queued_name = ("file", pat), "walk"
        emu.set_command(core.step(s))
        emu.step()
        assert core.state != "fallen", (s.tick, core.reason)
        yield s


@pytest.fixture(scope="module")
def stood_up(kin):
    cfg = Config()
    core = Core(cfg, kin)
    emu = Emulator(cfg.sim)
    states = []
    for _ in range(int(4.0 / 0.005)):
        s = emu.sensors()
        core.last_tick = s.tick
        emu.set_command(core.step(s))
        emu.step()
        if not states or states[-1] != core.state:
            states.append(core.state)
    return core, emu, states


def test_states_idle_calibrating_standing(stood_up):
    core, emu, states = stood_up
    assert states == ["calibrating", "standing"]
    ev = [e[0] for e in core.events]
    assert "calibrated" in ev
    tr = emu.truth()
    assert tr.base_pos[2] > 0.85 and abs(tr.base_pos[0]) < 0.02


def test_standing_keeps_zmp_and_com_on_reference(stood_up):
    core, emu, _ = stood_up
    errs = []
    for _ in range(400):
        s = emu.sensors()
        core.last_tick = s.tick
        emu.set_command(core.step(s))
        emu.step()
        L = core.stab.log
        errs.append(np.hypot(*(np.asarray(L["com"]) - np.asarray(L["com_ref"]))))
    assert np.mean(errs) < 0.01  # within 1 cm standing
    assert core.state == "standing"


def test_commands_are_finite_and_within_limits(stood_up, kin):
    core, emu, _ = stood_up
    for _ in range(50):
        s = emu.sensors()
        core.last_tick = s.tick
        cmd = core.step(s)
        assert cmd.shape == (wire.NUM_JOINTS,) and np.all(np.isfinite(cmd))
        assert np.all(cmd >= kin.lower - 1e-9) and np.all(cmd <= kin.upper + 1e-9)
        emu.set_command(cmd)
        emu.step()


def test_fall_detected_and_command_held(kin):
    cfg = Config()
    core = Core(cfg, kin)
    emu = Emulator(cfg.sim)
    closed_loop(core, emu, 3.5)
    assert core.state == "standing"
    emu.schedule_push(np.array([0.0, 600.0, 0.0]), 0.15)  # 90 N s sideways: far beyond recovery
    closed_loop(core, emu, 3.0, until=lambda c: c.state == "fallen")
    assert core.state == "fallen" and core.reason
    held = core.last_cmd.copy()
    for _ in range(20):
        s = emu.sensors()
        core.last_tick = s.tick
        assert np.array_equal(core.step(s), held)
        emu.step()
    with pytest.raises(ValueError, match="fallen"):
        core.request_start("walk", None, None, None)
    core.reset()
    assert core.state == "idle"


def test_recorded_inputs_replay_identically(kin):
    """The pipeline is a function of its inputs: replaying recorded sensors gives the same commands."""
    cfg = Config()
    core = Core(cfg, kin)
    emu = Emulator(cfg.sim)
    rec, cmds = [], []
    for _ in range(700):
        s = emu.sensors()
        core.last_tick = s.tick
        c = core.step(s)
        rec.append(s)
        cmds.append(c.copy())
        emu.set_command(c)
        emu.step()
    core2 = Core(cfg, kin)
    for s, c in zip(rec, cmds):
        core2.last_tick = s.tick
        assert np.array_equal(core2.step(s), c)


def test_open_loop_switch(kin):
    cfg = Config()
    core = Core(cfg, kin)
    emu = Emulator(cfg.sim)
    closed_loop(core, emu, 3.0)
    core.set_params({"stabilizer": False})
    s = emu.sensors()
    core.last_tick = s.tick
    cmd = core.step(s)
    assert np.allclose(cmd, core.stand_ref.joints)  # the pattern, unmodified


def test_pattern_generated_while_ticking_is_sound(kin, tmp_path, monkeypatch):
    """A pattern generated in the daemon's pattern thread while the tick thread
    runs the stabilizer is the same as one generated alone (a shared Pinocchio
    model once corrupted it: the walk's last step broke the LIPM equation by 0.5 m)."""
    from controller.motion.pattern import builtin
    from controller.motion.pattern_io import lipm_error

    monkeypatch.setenv("LIPTRACK_CACHE", str(tmp_path))  # force generation
    cfg = Config()
    core = Core(cfg, kin)
    emu = Emulator(cfg.sim)
    closed_loop(core, emu, 3.0, until=lambda c: c.state == "standing")
    core.request_start("walk", None, None, {"steps": 3})
    closed_loop(core, emu, 30.0, until=lambda c: c.state == "walking")
    assert core.state == "walking", core.events[-3:]
    alone = builtin("walk", kin, steps=3)
    assert lipm_error(core.pattern) < 0.05
    np.testing.assert_allclose(core.pattern.joints, alone.joints, atol=1e-6)
    np.testing.assert_allclose(core.pattern.com, alone.com, atol=1e-9)


@pytest.mark.integration
@pytest.mark.parametrize("terrain", ["slope:3", "rough:0.01:2"])
def test_flat_pattern_on_slope_and_pavement(kin, terrain):
    """Section V-C: the flat-ground pavement pattern on a 3 degree slope and on
    1 cm pavement, without knowledge of the ground: no fall, and on the slope
    the support foot's commanded pitch shows the slope (Fig. 18b: toes up,
    about 3 deg). That is the whole modification of the foot's reference: the
    ground-inclination estimate's tilt and eq. (15)'s damping output, which
    carried all of it before the estimate (controller/estimation/ground_slope.py)."""
    from dataclasses import replace

    cfg = Config()
    cfg = replace(cfg, sim=replace(cfg.sim, terrain=terrain))
    core = Core(cfg, kin)
    emu = Emulator(cfg.sim)
    closed_loop(core, emu, 3.0, until=lambda c: c.state == "standing")
    core.request_start("pavement", None, None, {"steps": 9})
    closed_loop(core, emu, 30.0, until=lambda c: c.state == "walking")
    pitch = []
    for _ in range(int(core.pattern.duration / 0.005) + 200):
        s = emu.sensors()
        core.last_tick = s.tick
        emu.set_command(core.step(s))
        emu.step()
        L = core.stab.log
        if L["support"] in ("right", "left"):
            pitch.append(L["foot_mod_r" if L["support"] == "right" else "foot_mod_l"][1])
        assert core.state != "fallen", core.reason
    tr = emu.truth()
    assert core.state == "standing" and tr.base_pos[0] > 1.5 and tr.base_pos[2] > 0.8
    if terrain.startswith("slope"):
        assert np.degrees(np.percentile(pitch, 5)) < -2.0  # foot fitted to the slope (toes up)


@pytest.mark.integration
@pytest.mark.parametrize("seed,start_tick", [(2, 799), (6, 799), (7, 813)])
def test_ten_step_walk_over_seeds(kin, seed, start_tick):
    """Issue 5: the 10-step walk (0.265 m, 1.1 s) on flat ground with the default
    sensor noise, no fall, over several seeds and start times (the noise each
    step sees). These are runs that fell when a support foot kept the long
    standing T of eq. (14) while walking (its damping outputs drifted)."""
    from dataclasses import replace

    from controller.motion.pattern_io import builtin_cached

    pat = builtin_cached("walk", kin)
    cfg = Config()
    cfg = replace(cfg, sim=replace(cfg.sim, seed=seed))
    core = Core(cfg, kin)
    emu = Emulator(cfg.sim)
    for _ in walk_ticks(core, emu, pat, start_tick, start_tick + int(pat.duration / 0.005) + 200):
        pass
    tr = emu.truth()
    assert core.state == "standing" and tr.base_pos[0] > 2.2 and tr.base_pos[2] > 0.8
    assert [e for e in core.events if e[0] == "pattern_start"]


@pytest.mark.integration
def test_the_feet_commands_have_no_step_at_a_change_of_support(kin):
    """At lift-off and touchdown, each foot's commanded orientation moves on a
    ramp, not a step: the swing foot's carrying by the support foot's
    modification ramps in and out (FOLLOW_RAMP_S), and the double-support
    proportional term hands over to eq. (14)'s state (hand_over). With steps
    there (1.2 deg on this walk; on the +-2 cm tiles they unloaded a lifting
    foot within 10 ms and the robot bounced off the ground) this fails; so it
    does when the ramping out copies the old support foot's proportional term
    onto the landed foot (1.65 deg from one tick to the next)."""
    import math

    from controller.motion.pattern_io import builtin_cached

    pat = builtin_cached("walk", kin)
    core = Core(Config(), kin)
    emu = Emulator(Config().sim)
    prev = prev_support = None
    at_switch, within = [], []
    start = 400
    for _ in walk_ticks(core, emu, pat, start, start + int(0.6 * pat.duration / 0.005)):
        log = core.stab.log
        if core.state != "walking" or log.get("foot_mod_r") is None:
            continue
        mod = np.array([*log["foot_mod_r"], *log["foot_mod_l"]])  # rad
        support = core.ref_of(core.pattern, core.k).support
        if prev is not None:
            (at_switch if support != prev_support else within).append(float(np.max(np.abs(mod - prev))))
        prev, prev_support = mod, support
    assert len(at_switch) >= 6  # three steps' lift-offs and touchdowns
    assert math.degrees(max(at_switch)) < 0.1, [round(math.degrees(x), 3) for x in at_switch]
    assert math.degrees(max(within)) < 0.6


@pytest.mark.integration
def test_missed_sensor_ticks_keep_calibration_and_the_pattern_on_the_robot_clock(kin):
    """Realtime can miss a sensor tick (the controller answers only the newest
    sensors): the calibration still happens when its own tick is the one
    missed, and the walk plays the pattern sample of the robot's tick, not of
    the number of ticks the controller ran (that slowed the walk down behind
    its pattern: 62 missed ticks made the demo's truth CoM rms 24 mm, not 7)."""
    from controller.motion.pattern_io import builtin_cached

    cfg = Config()
    core, emu = Core(cfg, kin), Emulator(cfg.sim)
    n_cal = round(cfg.controller.calibrate_s / 0.005)
    missed = 0
    pat = builtin_cached("walk", kin)
    samples = {}
    for _ in range(int(4.0 / 0.005) + int(pat.duration / 0.005) + 200):
        s = emu.sensors()
        if s.tick == n_cal or (core.state == "walking" and s.tick % 37 == 0):
            missed += 1  # this tick's sensors never reach the controller: the servos keep the last command
        else:
            core.last_tick = s.tick
            was = core.state
            emu.set_command(core.step(s))
            if was == "walking":
                samples[s.tick] = core.k
        if core.state == "standing" and core.pattern is None and core.queued is None:
            core.queued, core.queued_name = ("file", pat), "walk"
        emu.step()
        assert core.state != "fallen", core.reason
    assert "calibrated" in [e[0] for e in core.events]
    ticks = sorted(samples)
    assert missed > 50 and len(ticks) > 2000
    # one pattern sample per robot tick, from the first walking tick
    assert all(samples[t] == min(t - ticks[0], pat.n - 1) for t in ticks)
    tr = emu.truth()
    assert core.state == "standing" and tr.base_pos[0] > 2.2


@pytest.mark.integration
def test_a_walk_survives_a_quarter_of_its_sensor_ticks_missed(kin):
    """Realtime, a controller that runs late misses sensor ticks: the emulator
    steps on with the last command, and the next sensors the controller reads
    are some ticks newer. Its filters and integrators (attitude, CoM observer,
    foot damping, chest, force difference, landing) must advance by the robot's
    time, not by one tick per message read: advanced one tick per message, this
    walk fell 7.8 s into it (with 1 tick in 10 missed it walked, its CoP 53 mm
    RMS off p^d* against 33 mm with none missed)."""
    from dataclasses import replace

    base = Config()
    cfg = replace(base, sim=replace(base.sim, seed=1), controller=replace(base.controller, autostart="walk"))
    core = Core(cfg, kin)
    emu = Emulator(cfg.sim)
    rng = np.random.default_rng(99)
    count = {"missed": 0, "walking": 0}

    def deliver(core) -> bool:
        if core.state != "walking":
            return True
        count["walking"] += 1
        if rng.random() < 0.25:
            count["missed"] += 1  # this tick's sensors never reach the controller
            return False
        return True

    def ended(core) -> bool:
        return core.state == "fallen" or any(e[0] == "pattern_end" for e in core.events)

    tr = closed_loop(core, emu, 35.0, until=ended, deliver=deliver)
    missed, walking = count["missed"], count["walking"]
    assert core.state != "fallen", core.reason
    assert any(e[0] == "pattern_end" for e in core.events), "the walk did not end"
    assert missed > 0.2 * walking  # a quarter of the walk's ticks
    assert tr.base_pos[2] > 0.8 and tr.com[0] > 2.0  # upright, and it walked its 10 steps' 2.4 m


def test_a_tick_split_at_the_command_is_the_same_tick(kin):
    """The daemon sends the command after :meth:`Core.step_command` and only
    then runs :meth:`Core.finish_step` (the log, the fall check, a pattern's
    start or end): the same commands and states as one :meth:`Core.step`,
    through calibration, standing and a walk's start; a finish left out is
    done by the next tick's step_command."""
    from dataclasses import replace

    cfg = Config()
    cfg = replace(cfg, controller=replace(cfg.controller, autostart="walk"))
    whole, split, unfinished = Core(cfg, kin), Core(cfg, kin), Core(cfg, kin)
    emu = Emulator(cfg.sim)
    states = []
    for _ in range(int(6.0 / 0.005)):
        s = emu.sensors()
        for c in (whole, split, unfinished):
            c.last_tick = s.tick
        cmd = whole.step(s)
        cmd_split = split.step_command(s)
        split.finish_step()
        assert np.array_equal(cmd_split, cmd)
        assert split.state == whole.state
        assert split.stab.log["cp_margin"] == whole.stab.log["cp_margin"]
        assert np.array_equal(unfinished.step_command(s), cmd)
        emu.set_command(cmd)
        emu.step()
        if not states or states[-1] != whole.state:
            states.append(whole.state)
    assert states == ["calibrating", "standing", "walking"], states


def _pavement_across(kin, edge_search_rate: float):
    """9 steps of the flat pavement pattern onto 5 degrees across (tuning seed 0); the truth at the end."""
    from dataclasses import replace

    cfg = Config()
    lp = replace(cfg.controller.landing, edge_search_rate=edge_search_rate)
    cfg = replace(cfg, sim=replace(cfg.sim, terrain="cross:5", seed=0), controller=replace(cfg.controller, landing=lp))
    core, emu = Core(cfg, kin), Emulator(cfg.sim)
    closed_loop(core, emu, 3.0, until=lambda c: c.state == "standing")
    core.request_start("pavement", None, None, {"steps": 9})
    closed_loop(core, emu, 30.0, until=lambda c: c.state == "walking")
    tr = closed_loop(core, emu, core.pattern.duration + 1.0, until=lambda c: c.state == "fallen")
    return core, tr


@pytest.mark.integration
def test_the_edge_search_lays_a_landing_foot_on_a_sideways_slope(kin):
    """Issue 19: 5 degrees across, the first foot onto the slope lands flat on
    its uphill edge and, turned by eq. (14) alone, rolls the body with it in
    single support (docs/equations.md); with the edge search
    (controller/estimation/ground_slope.py) it lies on the slope before then.
    Tuning seed 0: the robot falls without it and walks with it."""
    core, tr = _pavement_across(kin, 0.0)
    assert core.state == "fallen", "walked without the edge search: the test no longer shows what it is for"
    core, tr = _pavement_across(kin, 0.3)
    assert core.state == "standing", core.reason
    assert tr.base_pos[0] > 1.5 and tr.base_pos[2] > 0.8
