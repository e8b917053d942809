"""The emulator service over Zenoh (issue 2): both modes, a client driving it,
the control queryable, the watchdog, clean shutdown."""

import os
import signal
import time

import numpy as np
import pytest
from helpers import Collector, Net, client, query, services, spawn, stop, wait_alive

from liptrack import wire

pytestmark = pytest.mark.integration


def drive(session, net, n, q_ref=None, timeout=30.0):
    """Answer n sensor ticks with a command each (lockstep client)."""
    sens = Collector(session, net.keys.sensors, wire.Sensors)
    pub = session.declare_publisher(net.keys.command, express=True)
    answered = -1
    t_end = time.monotonic() + timeout
    got = []
    hold = q_ref
    while answered < n - 1 and time.monotonic() < t_end:
        # lockstep: answer every sensor tick, in order (pipelined, the emulator
        # sends tick k+1 before tick k is answered)
        fresh = [m for m in sens.snapshot() if m.tick > answered]
        if not fresh:
            time.sleep(0.0005)
        for s in sorted({m.tick: m for m in fresh}.values(), key=lambda m: m.tick):
            if (s.tick != answered + 1 and answered >= 0) or answered >= n - 1:
                break  # a gap (wait for the republished tick), or done
            if hold is None:
                hold = list(s.q)  # hold the first posture seen (commanding the measured one sags)
            # joining at tick k > 0 (the first ticks were sent before this client
            # subscribed): a pipelined robot waits for the command of k-1 too
            first = s.tick - min(2, s.tick) if answered < 0 else s.tick
            for t in range(first, s.tick + 1):
                pub.put(wire.encode(wire.Command(tick=t, q_ref=list(hold), reset_count=s.reset_count)))
            answered = s.tick
            got.append(s)
    sens.sub.undeclare()
    pub.undeclare()
    return got, sens


def test_lockstep_client_drives_robot_and_control_ops():
    net = Net()
    sim = spawn(["simrobot", *net.args, "--mode", "lockstep"])
    with services(sim), client(net, listen=False) as s:
        wait_alive(s, net.keys.alive_sim)
        t0 = time.monotonic()
        got, _ = drive(s, net, 400)
        wall = time.monotonic() - t0
        ticks = [m.tick for m in got]
        # no tick skipped (the client may join after tick 0 was sent: the robot
        # republishes only its latest tick)
        assert ticks[0] <= 1 and ticks == list(range(ticks[0], 400))
        assert wall < 30

        # control: status, push, terrain, reset, bad request
        def status() -> wire.SimControlReply:
            return wire.decode(
                query(s, net.keys.sim_control, wire.encode(wire.SimControlRequest(op="status"))),
                wire.SimControlReply,
            )

        # the query may overtake the last command: wait for the step it triggers;
        # pipelined (the realistic plant's 1-tick delay) the robot is one tick
        # ahead of the last answer: tick 400 needs only the command of 399
        ahead = 1
        t_end = time.monotonic() + 5.0
        st = status()
        while st.status.tick < 400 + ahead and time.monotonic() < t_end:
            time.sleep(0.01)
            st = status()
        assert st.ok and st.status.mode == "lockstep" and st.status.tick == 400 + ahead
        assert st.status.commands_applied == 400 and st.status.ticks_without_command == 0
        time.sleep(0.3)
        assert status().status.tick == 400 + ahead  # lockstep: no command, no step
        r = wire.decode(
            query(
                s,
                net.keys.sim_control,
                wire.encode(wire.SimControlRequest(op="push", force=[0, 60, 0], duration_s=0.1)),
            ),
            wire.SimControlReply,
        )
        assert r.ok
        truth = Collector(s, net.keys.truth, wire.Truth)
        drive(s, net, 460)
        assert any(m.push[1] == 60 for m in truth.snapshot())
        r = wire.decode(
            query(s, net.keys.sim_control, wire.encode(wire.SimControlRequest(op="terrain", terrain="slope:3"))),
            wire.SimControlReply,
        )
        assert r.ok and r.status.terrain == "slope:3" and r.status.tick == 0
        r = wire.decode(
            query(s, net.keys.sim_control, wire.encode(wire.SimControlRequest(op="terrain", terrain="lava"))),
            wire.SimControlReply,
        )
        assert not r.ok and "lava" in r.error
        r = wire.decode(query(s, net.keys.sim_control, b"garbage"), wire.SimControlReply)
        assert not r.ok
        assert stop(sim, signal.SIGINT) < 4.0  # measured 0.1-0.5 s


def test_realtime_200hz_and_watchdog():
    net = Net()
    sim = spawn(["simrobot", *net.args, "--mode", "realtime", "--watchdog", "0.1"])
    with services(sim), client(net, listen=False) as s:
        wait_alive(s, net.keys.alive_sim)
        events = Collector(s, net.keys.sim_events, wire.Event)
        sens = Collector(s, net.keys.sensors, wire.Sensors)
        time.sleep(0.3)
        got, _ = drive(s, net, 10**9, timeout=2.0)  # answer every tick for 2 s
        ticks = np.array([m.tick for m in got])
        rate = (ticks[-1] - ticks[0]) / 2.0
        # never faster than the wall clock (absolute deadlines), and ticking: 200 Hz
        # idle; a loaded 2-core machine may drop late ticks (measured in `liptrack bench`)
        assert 120 < rate < 215
        # stop commanding: the watchdog trips and holds
        time.sleep(0.4)
        ev = events.wait(lambda e: e.kind == "watchdog", timeout=2.0)
        assert "hold" in ev.message
        st = wire.decode(query(s, net.keys.sim_control, None), wire.SimControlReply)
        assert st.status.state == "watchdog" and st.status.watchdog_trips >= 1
        # the robot keeps standing while held (no assist: the servos hold a standing posture)
        tr = Collector(s, net.keys.truth, wire.Truth)
        time.sleep(0.5)
        assert tr.snapshot()[-1].base_pos[2] > 0.8
        assert len(sens.snapshot()) > 300
        assert stop(sim, signal.SIGTERM) < 4.0  # measured 0.1-0.5 s


def _sim_status(s, net) -> wire.SimStatus:
    return wire.decode(query(s, net.keys.sim_control, None), wire.SimControlReply).status


def _answer(s, net, sens, pub, hold, settle, seconds, after_s):
    """Answer each sensor tick ``after_s`` seconds after its sensors are in
    (a controller whose compute takes that long), from a
    sender thread fed by the subscriber's callback. Returns the emulator's
    status ``settle`` seconds after the answers start and ``seconds`` after
    that (a window of steady answers, without the stream's start and end),
    and the last tick answered."""
    import collections
    import threading

    arrived: collections.deque = collections.deque()
    ready = threading.Event()
    done = threading.Event()
    state = {"answered": sens.snapshot()[-1].tick}

    def on_sensors(sample) -> None:
        try:
            m = wire.decode(sample.payload.to_bytes(), wire.Sensors)
        except wire.WireError:
            return
        arrived.append((time.perf_counter(), m.tick, m.reset_count))
        ready.set()

    def sender() -> None:
        while not done.is_set():
            if not arrived:
                ready.wait(0.01)
                ready.clear()
                continue
            t_in, upto, reset = arrived.popleft()
            while (wait := t_in + after_s - time.perf_counter()) > 0:
                time.sleep(wait)
            for t in range(state["answered"] + 1, upto + 1):
                pub.put(wire.encode(wire.Command(tick=t, q_ref=hold, reset_count=reset)))
                state["answered"] = t

    th = threading.Thread(target=sender, daemon=True)
    th.start()
    sub = s.declare_subscriber(net.keys.sensors, on_sensors)
    time.sleep(settle)
    st0 = _sim_status(s, net)
    time.sleep(seconds)
    st1 = _sim_status(s, net)
    sub.undeclare()
    done.set()
    th.join()
    return st0, st1, state["answered"]


# This test checks which command each tick's physics runs with, not how well
# the machine keeps a 5 ms tick (`liptrack bench` measures that): at a 50 ms
# tick the scheduling jitter of a loaded 2-core VM (measured: sensor arrival
# gaps of 0.1 to 16 ms at a 5 ms tick, with 33-60 % CPU steal) is small
# against the windows. The physics runs 20 steps of 2.5 ms a tick (8-15 ms
# measured here), so tick k's cutoff falls about 30 ms after its sensors, and
# a pipelined robot's cutoff for the answer to tick k about 80 ms after them:
# an answer 55 ms after the sensors is 20-25 ms from each.
SLOW_DT = 0.05
SLOW_SUBSTEPS = 20


@pytest.mark.parametrize("pipeline", [True, False])
def test_realtime_commands_have_a_tick_more_and_late_ones_are_applied_late_not_dropped(tmp_path, pipeline):
    """Realistic plant (a command acts a tick after the sensors it answers):
    the emulator steps tick k+1's physics, the first the answer to tick k acts
    on, at tick k+1's cutoff (its deadline plus a tick, minus the step's time).
    Pipelined, so, the answer to tick k has until then: one sent 1.1 ticks
    after the sensors is on time, where an unpipelined robot (cutoff a tick
    earlier) counts it late and applies it a tick late. One sent 2.3 ticks
    after misses even the pipelined cutoff: the servos follow it from the next
    tick on, as a real servo keeps the newest reference; no watchdog, nothing
    dropped; an older command than the one applied is dropped as stale."""
    cfg = tmp_path / "sim.toml"
    cfg.write_text(f"[sim]\npipeline = {str(pipeline).lower()}\ndt = {SLOW_DT}\nsubsteps = {SLOW_SUBSTEPS}\n")
    net = Net()
    sim = spawn(["simrobot", *net.args, "--config", str(cfg), "--mode", "realtime", "--watchdog", "0.5"])
    with services(sim), client(net, listen=False) as s:
        wait_alive(s, net.keys.alive_sim)
        sens = Collector(s, net.keys.sensors, wire.Sensors)
        pub = s.declare_publisher(net.keys.command, express=True)
        j = wire.JOINT_NAMES.index("neck_yaw")
        while not sens.snapshot():
            time.sleep(0.001)
        hold = list(sens.snapshot()[0].q)
        hold[j] += 0.3  # visible in the encoders only if the commands are applied
        # steady answers over 2.5 s (50 ticks), from 0.5 s after they start
        a, b, _ = _answer(s, net, sens, pub, hold, 0.5, 2.5, after_s=1.1 * SLOW_DT)
        n = b.ticks_total - a.ticks_total
        on_time = b.commands_applied - a.commands_applied
        late = b.late_applied - a.late_applied
        assert b.state == "running" and b.watchdog_trips == 0, b
        assert n >= 45, (a, b)
        # a tick's jitter may still put one answer past its cutoff
        if pipeline:
            assert on_time >= n - 1 and late <= 1, (a, b)
        else:
            assert late >= n - 1 and on_time <= 1, (a, b)
        assert b.stale_commands == 0
        assert abs(sens.snapshot()[-1].q[j] - hold[j]) < 0.02  # the servos follow
        if pipeline:
            # past even the pipelined cutoff: every one late, applied a tick late
            hold[j] -= 0.6
            a, b, answered = _answer(s, net, sens, pub, hold, 0.5, 2.5, after_s=2.3 * SLOW_DT)
            n = b.ticks_total - a.ticks_total
            assert b.state == "running" and b.watchdog_trips == 0, b
            assert b.late_applied - a.late_applied >= n - 1, (a, b)
            assert b.commands_applied - a.commands_applied <= 1, (a, b)
            assert b.stale_commands == 0
            assert abs(sens.snapshot()[-1].q[j] - hold[j]) < 0.02
            # an answer older than the one applied: dropped
            latest = sens.snapshot()[-1]
            pub.put(wire.encode(wire.Command(tick=answered - 5, q_ref=hold, reset_count=latest.reset_count)))
            time.sleep(0.2)
            assert _sim_status(s, net).stale_commands == 1
        pub.undeclare()
        assert stop(sim, signal.SIGTERM) < 4.0


def test_services_start_in_any_order_and_survive_restarts():
    """A client that is up first reaches an emulator started later, and one restarted."""
    net = Net()
    with client(net, listen=False) as s:
        # the client only connects; nobody listens yet
        sim = spawn(["simrobot", *net.args, "--mode", "lockstep"])
        with services(sim):
            wait_alive(s, net.keys.alive_sim, timeout=30)
            got, _ = drive(s, net, 20)
            assert got[-1].tick == 19
            stop(sim, signal.SIGKILL)
        sim2 = spawn(["simrobot", *net.args, "--mode", "lockstep"])
        with services(sim2):
            wait_alive(s, net.keys.alive_sim, timeout=30)
            got, _ = drive(s, net, 5)
            assert got[0].tick == 0  # a fresh robot


def test_pipelined_lockstep_is_the_same_physics_as_one_tick_at_a_time(tmp_path, monkeypatch):
    """[sim] pipeline (default, with the realistic plant's 1-tick delay): the
    emulator steps tick k while the controller answers it. The truth of a short
    walk is bit for bit that of the sequential lockstep, tick by tick, and no
    tick is skipped, though the pipelined run's controller is stopped
    (SIGSTOP) for 0.8 s a third of the way into the walk, so the emulator, a
    tick ahead, waits and republishes meanwhile. (The premise used to be the
    cold pattern cache's generation stalling the controller: once the
    generation got faster, 6 steps left 45 republished sensor ticks against 42
    alone and 48 against 39 in the full suite, 2026-12-21, against 90 / 43
    before.)"""
    from liptrack.lab import run as run_mod
    from liptrack.lab.run import RunOptions, run_scenario

    monkeypatch.setenv("LIPTRACK_CACHE", str(tmp_path / "cache"))
    spawned = []
    real_spawn = run_mod._spawn

    def spawn(args, quiet):
        p = real_spawn(args, quiet)
        spawned.append((args, p))
        return p

    monkeypatch.setattr(run_mod, "_spawn", spawn)
    paused = []

    def pause_controller(frac):
        if frac > 0.3 and not paused:
            ctrl = [p for a, p in spawned if a[0] == "controller"][-1]
            os.kill(ctrl.pid, signal.SIGSTOP)
            try:
                time.sleep(0.8)
            finally:
                os.kill(ctrl.pid, signal.SIGCONT)
            paused.append(frac)

    off = tmp_path / "sequential.toml"
    off.write_text("[sim]\npipeline = false\n")
    runs, republished = {}, {}
    for name, cfg, progress in (("pipelined", None, pause_controller), ("sequential", str(off), None)):
        opts = RunOptions(scenario="walk", overrides={"steps": 6}, keep_data=True, config=cfg, progress=progress)
        r = run_scenario(opts)
        assert r.ok and not r.fell, (name, r.error)
        assert r.sensor_gaps == r.data["tele"][-1].sensor_gaps == 0, name
        runs[name] = {t.tick: t for t in r.data["truth"]}
        republished[name] = r.data["sim_status"].sensors_republished
    # the premise: the pipelined run's emulator waited through the pause
    assert paused, "the pipelined run was not paused"
    assert republished["pipelined"] > republished["sequential"] + 10, republished
    a, b = runs["pipelined"], runs["sequential"]
    common = sorted(set(a) & set(b))
    assert len(common) > 1200 and common == list(range(common[0], common[-1] + 1))
    for k in common:
        assert a[k].base_pos == b[k].base_pos and a[k].com == b[k].com, k
