"""Controller and emulator as separate processes over Zenoh, lockstep (issue 5)."""

import signal

import msgspec
import pytest
from helpers import Collector, Net, client, query, services, spawn, stop, wait_alive

from liptrack import wire

pytestmark = pytest.mark.integration


def control(s, net, **kw):
    return wire.decode(
        query(s, net.keys.ctrl_control, wire.encode(wire.CtrlControlRequest(**kw))), wire.CtrlControlReply
    )


def params(s, net, obj=None):
    return msgspec.json.decode(query(s, net.keys.params, None if obj is None else msgspec.json.encode(obj)))


@pytest.fixture
def system():
    net = Net()
    with client(net) as s:
        sim = spawn(["simrobot", *net.args, "--mode", "lockstep"])
        ctrl = spawn(["controller", *net.args, "--mode", "lockstep"])
        with services(sim, ctrl):
            wait_alive(s, net.keys.alive_sim)
            wait_alive(s, net.keys.alive_ctrl)
            yield net, s, sim, ctrl


def test_stand_walk_push_and_parameters(system):
    net, s, _sim, ctrl = system
    tele = Collector(s, net.keys.telemetry, wire.Telemetry)
    events = Collector(s, net.keys.events, wire.Event)
    truth = Collector(s, net.keys.truth, wire.Truth)
    tele.wait(lambda m: m.state == "standing", timeout=60)
    # parameters: get, set, reject
    p = params(s, net)
    assert p["ok"] and p["params"]["k_c"] == 5.0 and len(p["K"]) == 3
    r = params(s, net, {"k_c": 4.0})
    assert r["ok"] and r["params"]["k_c"] == 4.0
    events.wait(lambda e: e.kind == "params")
    r = params(s, net, {"poles": [-1.0, 2.0, -3.0]})
    assert not r["ok"] and "out of range" in r["error"] and r["params"]["k_c"] == 4.0
    r = params(s, net, {"k_c": 3.0, "nope": 1})
    assert not r["ok"] and r["params"]["k_c"] == 4.0
    # walk three steps, then a push while standing
    rep = control(s, net, op="start", pattern="walk", overrides={"steps": 3})
    assert rep.ok
    tele.wait(lambda m: m.state == "walking", timeout=60)
    end = events.wait(lambda e: e.kind == "pattern_end", timeout=120)
    assert end.data["steps"] == 3
    tele.wait(lambda m: m.state == "standing" and m.tick > end.tick)
    r = wire.decode(
        query(
            s,
            net.keys.sim_control,
            wire.encode(wire.SimControlRequest(op="push", force=[40.0, 0.0, 0.0], duration_s=0.1)),
        ),
        wire.SimControlReply,
    )
    assert r.ok
    t_push = truth.wait(lambda m: m.push[0] > 0).tick
    truth.wait(lambda m: m.tick > t_push + 400, timeout=60)
    last = tele.snapshot()[-1]
    assert last.state == "standing", last.reason
    tr = truth.snapshot()[-1]
    assert tr.base_pos[2] > 0.8 and tr.base_pos[0] > 0.4  # walked forward and still up
    # telemetry carries what a tuner needs
    assert last.K == pytest.approx(p["K"])  # k_c does not change K
    assert last.compute_s > 0 and last.params_version == 1
    assert stop(ctrl, signal.SIGINT) < 4.0  # measured 0.1-0.5 s


def test_fall_refusal_and_reset(system):
    net, s, _sim, _ctrl = system
    tele = Collector(s, net.keys.telemetry, wire.Telemetry)
    first = tele.wait(lambda m: m.state == "standing", timeout=60)
    query(s, net.keys.sim_control, wire.encode(wire.SimControlRequest(op="push", force=[0, 700.0, 0], duration_s=0.2)))
    fallen = tele.wait(lambda m: m.state == "fallen", timeout=60)
    assert fallen.reason
    rep = control(s, net, op="start", pattern="walk")
    assert not rep.ok and "fallen" in rep.error
    # reset both: the robot restarts, the controller sees the new reset count and recalibrates
    query(s, net.keys.sim_control, wire.encode(wire.SimControlRequest(op="reset")))
    tele.wait(lambda m: m.state == "standing" and m.reset_count == first.reset_count + 1, timeout=60)


def test_sensor_loss_and_return(system):
    net, s, sim, _ctrl = system
    tele = Collector(s, net.keys.telemetry, wire.Telemetry)
    events = Collector(s, net.keys.events, wire.Event)
    before = tele.wait(lambda m: m.state == "standing", timeout=60)
    stop(sim, signal.SIGKILL)
    ev = events.wait(lambda e: e.kind == "state" and e.data.get("state") == "no_sensors", timeout=5)
    assert "no sensors" in ev.message
    sim2 = spawn(["simrobot", *net.args, "--mode", "lockstep"])
    with services(sim2):
        first = tele.wait(lambda m: m.reset_count != before.reset_count, timeout=60)
        assert first.tick < 20 < before.tick  # a fresh robot: its ticks started again from 0
        back = tele.wait(lambda m: m.reset_count == first.reset_count and m.state == "standing", timeout=60)
        assert back.tick > first.tick
        assert any(e.kind == "robot_reset" for e in events.snapshot())
