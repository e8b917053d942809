"""Faults, bad input and long runs (issue 10): each fault injected, each outcome asserted."""

import os
import random
import signal
import time

import msgspec
import numpy as np
import pytest
from helpers import Collector, Net, children, client, query, services, spawn, stop, wait_alive
from wire_samples import sample

from liptrack import wire

pytestmark = pytest.mark.integration


def _system(net, mode="realtime", sim_extra=()):
    sim = spawn(["simrobot", *net.args, "--mode", mode, *sim_extra])
    ctrl = spawn(["controller", *net.args, "--mode", mode])
    return sim, ctrl


def test_emulator_killed_noticed_fast_then_resumes():
    net = Net()
    with client(net) as s:
        sim, ctrl = _system(net)
        with services(sim, ctrl):
            tele = Collector(s, net.keys.telemetry, wire.Telemetry)
            events = Collector(s, net.keys.events, wire.Event)
            before = tele.wait(lambda m: m.state == "standing", timeout=60)
            t_kill = time.monotonic()
            stop(sim, signal.SIGKILL)
            events.wait(lambda e: e.kind == "state" and e.data.get("state") == "no_sensors", timeout=5)
            detect = time.monotonic() - t_kill
            # by liveliness (measured 5-40 ms idle), not the 10 s Zenoh lease; margin for a loaded machine
            assert detect < 0.5, f"noticed after {detect * 1000:.0f} ms"
            sim2 = spawn(["simrobot", *net.args, "--mode", "realtime"])
            with services(sim2):
                back = tele.wait(lambda m: m.reset_count != before.reset_count and m.state == "standing", timeout=60)
                assert back.state == "standing"  # a fresh start of the robot, the controller not restarted
                assert ctrl.poll() is None


def test_controller_killed_watchdog_holds_and_restart_has_no_jump():
    net = Net()
    with client(net) as s:
        sim, ctrl = _system(net)
        with services(sim, ctrl):
            tele = Collector(s, net.keys.telemetry, wire.Telemetry)
            sim_ev = Collector(s, net.keys.sim_events, wire.Event)
            tele.wait(lambda m: m.state == "standing", timeout=60)
            t_kill = time.monotonic()
            stop(ctrl, signal.SIGKILL)
            sim_ev.wait(lambda e: e.kind == "watchdog", timeout=5)
            assert time.monotonic() - t_kill < 0.1 + 0.4  # watchdog_s 0.1 plus delivery (measured < 0.15 s idle)
            truth = Collector(s, net.keys.truth, wire.Truth)
            time.sleep(0.5)
            assert truth.snapshot()[-1].base_pos[2] > 0.8  # the servos hold the robot up
            sens = Collector(s, net.keys.sensors, wire.Sensors)
            cmds = Collector(s, net.keys.command, wire.Command)
            ctrl2 = spawn(["controller", *net.args, "--mode", "realtime"])
            with services(ctrl2):
                first = cmds.wait(lambda c: True, timeout=60)
                q = {m.tick: m.q for m in sens.snapshot()}
                q_at = q.get(first.tick) or sens.snapshot()[-1].q
                assert np.max(np.abs(np.array(first.q_ref) - np.array(q_at))) < 0.03  # starts where it is
                tele.wait(lambda m: m.state == "standing" and m.tick > first.tick, timeout=60)


def test_network_trouble_counted_and_survived():
    """5 % drops, 2 +- 1 ms delay, duplicates and reordering on the sensor topic."""
    net = Net()
    with client(net) as s:
        sim, ctrl = _system(
            net,
            "lockstep",
            [
                "--net-drop",
                "0.05",
                "--net-delay",
                "0.002",
                "--net-jitter",
                "0.001",
                "--net-dup",
                "0.03",
                "--net-reorder",
                "0.03",
            ],
        )
        with services(sim, ctrl):
            tele = Collector(s, net.keys.telemetry, wire.Telemetry)
            events = Collector(s, net.keys.events, wire.Event)
            tele.wait(lambda m: m.state == "standing", timeout=120)
            r = wire.decode(
                query(
                    s,
                    net.keys.ctrl_control,
                    wire.encode(wire.CtrlControlRequest(op="start", pattern="walk", overrides={"steps": 3})),
                ),
                wire.CtrlControlReply,
            )
            assert r.ok
            end = events.wait(lambda e: e.kind == "pattern_end", timeout=240)
            # telemetry and events are separate topics: the tick's telemetry may
            # arrive just after its event, so wait for it rather than take the last
            last = tele.wait(lambda m: m.tick >= end.tick and m.state != "walking", timeout=10)
            assert last.state == "standing"
            assert last.duplicate_sensors > 0 and last.stale_sensors > 0
            truth = wire.decode(query(s, net.keys.sim_control, None), wire.SimControlReply)
            assert truth.ok


# ------------------------------------------------------------------ bad input
valid_sensors = wire.encode(sample(wire.Sensors))
valid_cmd = wire.encode(sample(wire.Command))


HUGE = b"{" + b'"a":1,' * 200000 + b'"b":2}'
"""1.2 MB of JSON, over the payload limit."""


def _mutations(valid: bytes, n: int, rng: random.Random) -> list[bytes]:
    """``n`` payloads, each broken one of these ways (seeded: a failure names its seed)."""
    version = f'"v":{wire.SCHEMA_VERSION}'.encode()
    kinds = [k for k in range(8) if (k != 2 or version in valid) and (k not in (3, 4) or b'"tick":5' in valid)]

    def one() -> bytes:
        kind = rng.choice(kinds)
        if kind == 0:
            return rng.randbytes(rng.randrange(401))
        if kind == 1:
            return valid[: rng.randrange(1, len(valid))]  # truncated JSON
        if kind == 2:
            return valid.replace(version, b'"v":7')  # wrong schema version
        if kind == 3:  # a number out of float range
            key = rng.choice([k for k in (b'"q":[0.1', b'"tick":', b'"gyro":[', b'"q_ref":[') if k in valid])
            return valid.replace(key, key + b"1e999,", 1)
        if kind == 4:
            return valid.replace(b'"tick":5', b'"tick":"five"')
        if kind == 5:  # q_ref of a wrong length
            xs = [rng.uniform(-1e6, 1e6) for _ in range(rng.choice([0, 1, 28, 30, 40]))]
            return msgspec.json.encode({"v": wire.SCHEMA_VERSION, "tick": 3, "q_ref": xs})
        if kind == 6:
            return HUGE
        return "".join(chr(rng.randrange(32, 0x2FFF)) for _ in range(rng.randrange(201))).encode()

    return [one() for _ in range(n)]


def _bad_for(payload: bytes, type_: type) -> bool:
    """True if ``payload`` does not decode as a ``type_`` message."""
    try:
        wire.decode(payload, type_)
    except wire.WireError:
        return True
    return False


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_fuzz_bus_messages_dropped_counted_never_used(fuzz_system, seed):
    net, s, sim, ctrl, tele = fuzz_system
    rng = random.Random(seed)
    bad_sensors = _mutations(valid_sensors, 500, rng)
    bad_cmds = _mutations(valid_cmd, 500, rng)
    bad_queries = _mutations(b'{"op":"push","force":[1,2,3],"duration_s":0.1}', 30, rng)
    # the corpus itself: every message is one the services must refuse
    assert all(_bad_for(b, wire.Sensors) for b in bad_sensors)
    assert all(_bad_for(b, wire.Command) for b in bad_cmds)
    p_s = s.declare_publisher(net.keys.sensors)
    p_c = s.declare_publisher(net.keys.command)
    before = tele.snapshot()[-1].bad_messages
    st0 = wire.decode(query(s, net.keys.sim_control, None), wire.SimControlReply).status.bad_messages
    for n, (a, b) in enumerate(zip(bad_sensors, bad_cmds)):
        p_s.put(a)
        p_c.put(b)
        if n % 5 == 4:
            # spread over ~0.2 s: the services keep only the newest message of a
            # topic, so a burst between two of their ticks would be seen only once
            time.sleep(0.002)
    for q in bad_queries:
        if not q.strip():
            continue  # an empty query is a valid "status" / "get"
        for key in (net.keys.sim_control, net.keys.ctrl_control, net.keys.params):
            rep = msgspec.json.decode(query(s, key, q))
            assert isinstance(rep, dict) and "ok" in rep  # always a clear answer, never a crash
    time.sleep(0.5)
    assert sim.poll() is None and ctrl.poll() is None
    after = tele.snapshot()[-1]
    assert after.bad_messages > before  # dropped and counted
    st1 = wire.decode(query(s, net.keys.sim_control, None), wire.SimControlReply).status.bad_messages
    assert st1 > st0
    assert after.state == "standing"  # never used: the robot is fine
    p_s.undeclare()
    p_c.undeclare()


@pytest.fixture(scope="module")
def fuzz_system():
    net = Net()
    with client(net) as s:
        sim, ctrl = _system(net)
        with services(sim, ctrl):
            tele = Collector(s, net.keys.telemetry, wire.Telemetry)
            tele.wait(lambda m: m.state == "standing", timeout=60)
            yield net, s, sim, ctrl, tele


def test_wrong_state_requests_refused():
    net = Net()
    with client(net) as s:
        ctrl = spawn(["controller", *net.args, "--mode", "realtime"])
        with services(ctrl):
            wait_alive(s, net.keys.alive_ctrl)
            rep = wire.decode(
                query(s, net.keys.ctrl_control, wire.encode(wire.CtrlControlRequest(op="start", pattern="walk"))),
                wire.CtrlControlReply,
            )
            # no emulator yet: the controller is idle; the walk is queued until it stands
            assert rep.ok and rep.status is not None and rep.status.state == "idle", rep
            assert rep.status.pattern == "walk"
            rep = wire.decode(
                query(s, net.keys.ctrl_control, wire.encode(wire.CtrlControlRequest(op="start", pattern="jog"))),
                wire.CtrlControlReply,
            )
            assert not rep.ok and "unknown pattern" in rep.error
            # nobody serves the emulator's queryable: no reply at all
            got = list(
                s.get(net.keys.sim_control, payload=wire.encode(wire.SimControlRequest(op="status")), timeout=1.0)
            )
            assert not [r for r in got if r.ok is not None]


def test_soak_short():
    import json
    import subprocess
    import sys

    r = subprocess.run(
        [sys.executable, "-m", "liptrack.cli", "soak", "--minutes", "0.4", "--json"],
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    d = json.loads(r.stdout)
    assert d["ticks"] > 0.4 * 60 / 0.005 * 0.8  # it ran in real time
    assert d["sensor_messages_lost"] < 0.01 * d["sensor_messages_seen"], d["sensor_gaps"]
    assert d["falls"] == 0
    # each process's memory from the first sample to the last: start-up growth
    # only in 24 s (measured +1 to +6 %); an hour's soak is in the README
    mem = d["memory"]
    assert {"rss_sim_growth_pct", "rss_controller_growth_pct"} <= set(mem), mem
    assert all(abs(v) < 15 for v in mem.values()), mem
    assert len(d["actions"]) >= 2
    cm = d["controller_memory"]  # the controller's own figures, from its status replies
    assert cm["rss_kb"]["last"] > 50_000 and cm["py_blocks"]["last"] > 10_000


@pytest.mark.parametrize(
    "command", [["run", "--scenario", "walk"], ["experiment", "walk", "--short", "--out", "{tmp}"]]
)
def test_sigterm_stops_the_processes_a_command_started(command, tmp_path):
    """`liptrack run` / `experiment` killed with SIGTERM stop their emulator,
    controller and recorder: nothing is left running."""
    p = spawn(["liptrack.cli", *[c.replace("{tmp}", str(tmp_path)) for c in command]])
    kids: list[int] = []
    t_end = time.monotonic() + 60
    while time.monotonic() < t_end and len(kids) < 2:
        kids = children(p.pid)
        time.sleep(0.2)
    assert len(kids) >= 2, "the command did not start its processes"
    time.sleep(2.0)
    stop(p, signal.SIGTERM, timeout=20.0)
    assert p.returncode is not None
    t_end = time.monotonic() + 10
    alive = kids
    while alive and time.monotonic() < t_end:
        alive = [k for k in alive if os.path.exists(f"/proc/{k}") and _state(k) != "Z"]
        time.sleep(0.2)
    assert not alive, f"left running: {alive}"


def _state(pid: int) -> str:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0]
    except OSError:
        return "gone"
