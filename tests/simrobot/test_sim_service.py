"""The emulator service over Zenoh (issue 2): both modes, a client driving it,
the control queryable, the watchdog, clean shutdown."""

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


def _answer_behind(s, net, sens, pub, hold, behind, seconds):
    """Answer each sensor tick k only once the sensors of k + ``behind`` are
    in, from the subscriber's callback (at once: no polling delay); the send
    times, for the client's own pauses."""
    import threading

    lock = threading.Lock()
    state = {"answered": sens.snapshot()[-1].tick}
    sent_at: list[float] = []

    def on_sensors(sample) -> None:
        try:
            m = wire.decode(sample.payload.to_bytes(), wire.Sensors)
        except wire.WireError:
            return
        with lock:
            for t in range(state["answered"] + 1, m.tick - behind + 1):
                pub.put(wire.encode(wire.Command(tick=t, q_ref=hold, reset_count=m.reset_count)))
                state["answered"] = t
                sent_at.append(time.monotonic())

    sub = s.declare_subscriber(net.keys.sensors, on_sensors)
    time.sleep(seconds)
    sub.undeclare()
    st = wire.decode(query(s, net.keys.sim_control, None), wire.SimControlReply).status
    # the watchdog trips only where this client itself paused (a loaded
    # machine can stall a test process): never while commands keep coming
    with lock:
        pauses = int(np.sum(np.diff(sent_at) > 0.05))
        return st, pauses, state["answered"]


def test_realtime_commands_have_a_tick_more_and_late_ones_are_applied_late_not_dropped():
    """Realistic plant (a command acts a tick after the sensors it answers):
    an answer to tick k sent once the sensors of k+1 are in is on time (the
    physics needs it only for tick k+1: the emulator gives it a whole tick).
    One sent only once k+2 is in misses its cutoff: the servos follow it from
    the next tick on, as a real servo keeps the newest reference; no watchdog,
    nothing dropped; an older command than the one applied is dropped as stale."""
    net = Net()
    sim = spawn(["simrobot", *net.args, "--mode", "realtime", "--watchdog", "0.1"])
    with services(sim), client(net, listen=False) as s:
        wait_alive(s, net.keys.alive_sim)
        sens = Collector(s, net.keys.sensors, wire.Sensors)
        pub = s.declare_publisher(net.keys.command, express=True)
        j = wire.JOINT_NAMES.index("neck_yaw")
        while not sens.snapshot():
            time.sleep(0.001)
        hold = list(sens.snapshot()[0].q)
        hold[j] += 0.3  # visible in the encoders only if the commands are applied
        # one tick behind: on time
        st0, pauses, _ = _answer_behind(s, net, sens, pub, hold, 1, 2.0)
        assert st0.state == "running" and st0.watchdog_trips <= pauses, (st0, pauses)
        # a client stalled by a loaded machine misses some; the rest are on time
        assert st0.commands_applied > 0.8 * st0.ticks_total - 100, st0
        assert st0.late_commands < 0.2 * st0.ticks_total, st0
        assert abs(sens.snapshot()[-1].q[j] - hold[j]) < 0.02  # the servos follow
        # two ticks behind: every one late, applied a tick late
        hold[j] -= 0.6
        st, pauses, answered = _answer_behind(s, net, sens, pub, hold, 2, 2.0)
        assert st.state == "running" and st.watchdog_trips <= pauses + st0.watchdog_trips, (st, pauses)
        late = st.late_applied - st0.late_applied
        assert late > 0.8 * (st.ticks_total - st0.ticks_total) - 10, (st0, st)
        assert st.commands_applied - st0.commands_applied < 10, (st0, st)
        assert st.stale_commands == 0
        assert abs(sens.snapshot()[-1].q[j] - hold[j]) < 0.02
        # an answer older than the one applied: dropped
        latest = sens.snapshot()[-1]
        pub.put(wire.encode(wire.Command(tick=answered - 5, q_ref=hold, reset_count=latest.reset_count)))
        time.sleep(0.2)
        st = wire.decode(query(s, net.keys.sim_control, None), wire.SimControlReply).status
        assert st.stale_commands == 1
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


def test_pipelined_lockstep_is_the_same_physics_as_one_tick_at_a_time(tmp_path):
    """[sim] pipeline (default, with the realistic plant's 1-tick delay): the
    emulator steps tick k while the controller answers it. The truth of a short
    walk is bit for bit that of the sequential lockstep, tick by tick, and no
    tick is skipped."""
    from liptrack.lab.run import RunOptions, run_scenario

    off = tmp_path / "sequential.toml"
    off.write_text("[sim]\npipeline = false\n")
    runs = {}
    for name, cfg in (("pipelined", None), ("sequential", str(off))):
        r = run_scenario(RunOptions(scenario="walk", overrides={"steps": 2}, keep_data=True, config=cfg))
        assert r.ok and not r.fell, (name, r.error)
        runs[name] = {t.tick: t for t in r.data["truth"]}
    a, b = runs["pipelined"], runs["sequential"]
    common = sorted(set(a) & set(b))
    assert len(common) > 1200 and common == list(range(common[0], common[-1] + 1))
    for k in common:
        assert a[k].base_pos == b[k].base_pos and a[k].com == b[k].com, k
