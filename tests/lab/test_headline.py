"""The README's headline claims, over real processes (the emulator and the
controller as separate processes over Zenoh), on the default realistic plant,
judged from the emulator's truth as `liptrack run` does."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

pytestmark = pytest.mark.integration


def run(*args: str, timeout: float = 400) -> dict:
    return run_together([list(args)], timeout)[0]


def run_together(arg_lists: list[list[str]], timeout: float = 400) -> list[dict]:
    """`liptrack run ... --json` for each argument list, all at once (a lockstep
    run keeps about one core busy: its emulator and controller take turns)."""
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "liptrack", "run", *args, "--json"],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for args in arg_lists
    ]
    out = []
    try:
        for p in procs:
            stdout, stderr = p.communicate(timeout=timeout)
            assert stdout.strip(), stderr[-2000:]
            d = json.loads(stdout)
            assert d["plant"] == "realistic" and d["physics_errors"] == 0
            out.append(d)
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
    return out


def test_ten_step_walk():
    """Figs. 11-13: the 0.265 m / 1.1 s walk, 10 steps. Measured (seed 0): 2.44 m,
    CoM rms 31 mm, ZMP rms 52 mm, worst landed foot 46 mm (all from truth,
    in the world)."""
    d = run("--scenario", "walk")
    assert d["ok"] and not d["fell"] and d["steps_completed"] == 10, d
    assert 2.3 < d["distance_m"] < 2.6 and abs(d["yaw_deg"]) < 5
    assert d["com_rms_m"] < 0.08 and d["zmp_rms_m"] < 0.12 and d["foot_err_max_m"] < 0.12


def test_ninety_degree_turn():
    """Figs. 14-16: the clockwise 90 degree turn ends within 5 degrees of it."""
    d = run("--scenario", "turn")
    assert d["ok"] and not d["fell"], d
    assert abs(d["yaw_deg"] - -90.0) <= 5.0, d["yaw_deg"]


def test_pavement_pattern_on_a_slope():
    """Section V-C: the flat-ground pavement pattern on a 3 degree slope, no fall."""
    d = run("--scenario", "pavement", "--terrain", "slope:3")
    assert d["ok"] and not d["fell"] and d["steps_completed"] >= 15, d
    assert d["distance_m"] > 2.5


def test_pavement_pattern_beyond_the_papers_ground():
    """Issue 19: the flat pavement pattern walked up and down a 5 degree slope,
    over +-2 cm paving tiles (tuning seed 3) and across a 5 degree slope
    (tuning seed 0), the runs at once. Down 5
    degrees needs soles that meet a crease as soles do (the model's rails,
    simrobot/models/hrp4c_like/generate.py): with the box sole it had, the
    robot walked 0 of 5 on seeds 0-4 in-process. Up 5 degrees the
    ground-inclination estimate (`slope_t`, controller/estimation/ground_slope.py)
    carries most seeds: on seeds 0-4 in-process 5 walk with it and 2 without
    (this seed walks either way). Across 5 degrees the edge search
    (`edge_search_rate`, the same module) lays each landing foot on the slope:
    tuning seed 0 walks with it and falls without it
    (tests/controller/test_stabilizer.py shows both)."""
    grounds = (("slope:5", 3), ("slope:-5", 3), ("rough:0.02:3", 3), ("cross:5", 0))
    results = run_together([["--scenario", "pavement", "--terrain", t, "--seed", str(s)] for t, s in grounds])
    for (terrain, _seed), d in zip(grounds, results):
        assert d["terrain"] == terrain, d
        assert d["ok"] and not d["fell"] and d["steps_completed"] >= 15, d
        assert d["distance_m"] > 2.5, d


def _walk_truth(path) -> tuple[int, dict[int, object]]:
    """(first walking tick, truth by tick) of a recorded run."""
    from liptrack import wire
    from liptrack.session.replay import open_messages

    truth, start = {}, None
    for topic, _enc, _lt, _pt, data in open_messages(path):
        if topic.endswith("/sim/truth"):
            m = wire.decode(data, wire.Truth)
            truth[m.tick] = m
        elif start is None and topic.endswith("/ctrl/telemetry"):
            m = wire.decode(data, wire.Telemetry)
            if m.state == "walking":
                start = m.tick
    assert start is not None and truth
    return start, truth


def test_a_push_while_walking_is_survived(tmp_path):
    """6 N s sideways in the middle of the second single support of a 4-step
    walk: the stabilizer survives it; the same push on the open-loop robot is
    not a fair comparison (it falls unpushed), so the test is that the pushed
    walk completes and the push really happened: the truth shows 60 N on the
    pelvis for 0.1 s, and over that window the CoM's sideways velocity gains at
    least half of the impulse over mass (6 N s / 43 kg = 0.14 m/s) on the
    unpushed walk's at the same time."""
    at = 1.0 + 1.1 + 0.5 * 0.88
    walk = ["--scenario", "walk", "--steps", "4"]
    d, calm = run_together(
        [
            [*walk, "--push", f"{at}:0,60,0:0.1", "--record", str(tmp_path / "p.mcap")],
            [*walk, "--record", str(tmp_path / "c.mcap")],
        ]
    )
    assert d["ok"] and not d["fell"] and d["steps_completed"] == 4, d
    assert calm["ok"] and not calm["fell"], calm
    s_p, tr_p = _walk_truth(tmp_path / "p.mcap")
    s_c, tr_c = _walk_truth(tmp_path / "c.mcap")
    pushed = sorted(k for k, m in tr_p.items() if m.push[1] != 0.0)
    assert len(pushed) == 20 and all(tr_p[k].push[1] == 60.0 for k in pushed), pushed
    assert abs((pushed[0] - s_p) * 0.005 - at) < 0.02
    k0, k1 = pushed[0] - 1, pushed[-1]
    dv_p = tr_p[k1].com_vel[1] - tr_p[k0].com_vel[1]
    dv_c = tr_c[k1 - s_p + s_c].com_vel[1] - tr_c[k0 - s_p + s_c].com_vel[1]
    assert dv_p - dv_c > 0.5 * 6.0 / 43.0, (dv_p, dv_c)


def test_liptrack_up_walks_in_realtime(tmp_path):
    """`liptrack up --autostart walk --no-dashboard`: emulator, controller and
    recorder in real time; the robot stands up and walks for 10 s from the
    walk's start (which waits for the pattern: generated on a cold cache, that
    takes seconds of CPU beside the realtime tick). Judged afterwards from the
    recorded session's truth (`replay --summary`)."""
    from helpers import Collector, Net, client

    from liptrack import wire

    net = Net()
    rec = tmp_path / "up.mcap"
    cmd = [sys.executable, "-m", "liptrack", "up", *net.args, "--autostart", "walk", "--no-dashboard"]
    p = subprocess.Popen(
        [*cmd, "--record", str(rec)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        cwd=tmp_path,
    )
    try:
        with client(net, listen=False) as s:
            events = Collector(s, net.keys.events, wire.Event)
            events.wait(lambda e: e.kind == "pattern_start", timeout=120)
            time.sleep(10.0)
            events.sub.undeclare()
        assert p.poll() is None, p.stderr.read()[-2000:] if p.stderr else ""
    finally:
        os.killpg(p.pid, signal.SIGINT)
        try:
            p.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    r = subprocess.run(
        [sys.executable, "-m", "liptrack", "replay", str(rec), "--summary", "--json"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    s = json.loads(r.stdout)
    brief = {k: v for k, v in s.items() if k not in ("messages", "topics")}  # what a failure should show
    assert s["plant"] == "realistic" and not s["fell"] and s["physics_errors"] == 0, brief
    assert [p_["pattern"] for p_ in s["patterns"]] == ["walk"]
    assert s["distance_m"] > 0.5  # walking, in real time, several steps in
    assert s["com_rms_m"] is not None and s["com_rms_m"] < 0.08
