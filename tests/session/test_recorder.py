"""Sessions recorded to MCAP, read back, replayed, recovered (issue 6)."""

import json
import os
import signal
import subprocess
import sys
import time

import msgspec
import pytest
from helpers import Collector, Net, client, spawn, stop, wait_alive
from mcap.reader import make_reader

from liptrack import wire
from liptrack.config import RecorderConfig
from liptrack.lab.run import RunOptions, run_scenario
from liptrack.session.recorder import Item, RecorderError, SessionFileError, SessionWriter, recover
from liptrack.session.replay import export_csv, open_messages, session_info, summary


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """A short lockstep session (three steps of walking), recorded and run-summarised."""
    out = tmp_path_factory.mktemp("sess") / "walk3.mcap"
    res = run_scenario(RunOptions(scenario="walk", overrides={"steps": 3}, record=str(out)))
    assert res.ok, res.error
    return out, res


@pytest.mark.integration
def test_session_contents(recorded):
    path, _ = recorded
    with open(path, "rb") as f:
        r = make_reader(f)
        summ = r.get_summary()
        meta = {m.name: m.metadata for m in r.iter_metadata()}
        att = {a.name: a.data for a in r.iter_attachments()}
        topics = {c.topic: c for c in summ.channels.values()}
        schemas = summ.schemas
    rel = {t.split("/", 2)[2] for t in topics}
    for k in (
        "sim/sensors",
        "sim/truth",
        "ctrl/command",
        "ctrl/telemetry",
        "ctrl/events",
        "sim/status",
        "viz/tf",
        "viz/scene",
        "alive",
    ):
        assert k in rel, k
    # schemas: JSON Schema for the JSON channels, Foxglove's for 3D
    for c in topics.values():
        s = schemas[c.schema_id]
        if c.message_encoding == "json":
            assert s.encoding == "jsonschema" and json.loads(s.data)["type"] == "object"
        else:
            assert c.message_encoding == "protobuf" and s.name in ("foxglove.FrameTransforms", "foxglove.SceneUpdate")
    # context
    lt = meta["liptrack"]
    assert lt["liptrack_version"] and len(lt["model_sha256"]) == 64 and "config" in lt and "command_line" in lt
    assert json.loads(meta["gains_at_start"]["params"])["k_c"] == 5.0
    assert json.loads(meta["patterns"]["patterns"])[0]["pattern"] == "walk"
    assert att["robot.xml"].startswith(b"<!-- GENERATED")
    # the writer kept up: its backlog is reported, and a lockstep run's is small
    assert 0 <= json.loads(meta["counts"]["backlog_max"]) < 2000
    # one sensor, truth and command per tick
    ticks = {k: set() for k in ("sim/sensors", "sim/truth", "ctrl/command")}
    for topic, _enc, _lt, _pt, data in open_messages(path):
        r_ = topic.split("/", 2)[2]
        if r_ in ticks:
            ticks[r_].add(msgspec.json.decode(data)["tick"])
    n = max(ticks["sim/truth"]) + 1
    assert ticks["sim/truth"] == set(range(n))
    assert ticks["sim/sensors"] >= set(range(n - 1))
    assert ticks["ctrl/command"] >= set(range(n - 2))


@pytest.mark.integration
def test_summary_equals_live_run(recorded):
    path, res = recorded
    s = summary(path)
    assert s["fell"] == res.fell is False
    assert s["steps_completed"] == res.steps_completed == 3
    assert s["distance_m"] == pytest.approx(res.distance_m, abs=1e-6)
    assert s["yaw_deg"] == pytest.approx(res.yaw_deg, abs=1e-6)
    assert s["zmp_rms_m"] == pytest.approx(res.zmp_rms_m, rel=0.02)
    assert s["com_rms_m"] == pytest.approx(res.com_rms_m, rel=0.02)


@pytest.mark.integration
def test_replay_publishes_same_payloads_in_order(recorded):
    path, _ = recorded
    net = Net()
    with client(net) as s:
        got = Collector(s, f"{net.keys.ns}/ctrl/command", wire.Command)
        p = spawn(
            [
                "liptrack.cli",
                "replay",
                str(path),
                "--speed",
                "20",
                "--namespace",
                net.robot,
                *net.args,
                "--start",
                "0",
                "--end",
                "3",
            ]
        )
        p.wait(timeout=60)
        assert p.returncode == 0
        time.sleep(0.3)
    want = [
        d
        for t, _e, _l, _p, d in open_messages(
            path, start_ns=session_info(path)["start_ns"], end_ns=session_info(path)["start_ns"] + int(3e9)
        )
        if t.endswith("/ctrl/command")
    ]
    assert got.raw == want


@pytest.mark.integration
def test_csv_export(recorded, tmp_path):
    path, _ = recorded
    out = tmp_path / "tele.csv"
    n = export_csv(path, "ctrl/telemetry", out)
    head = out.read_text().splitlines()
    assert n > 100 and len(head) == n + 1
    assert "zmp_meas_0" in head[0] and "com_ref_1" in head[0]


def test_bad_files_reported_cleanly(tmp_path, recorded):
    path, _ = recorded
    for name, data in (("text.mcap", b"hello world"), ("empty.mcap", b""), ("trunc.mcap", path.read_bytes()[:5000])):
        f = tmp_path / name
        f.write_bytes(data)
        with pytest.raises(SessionFileError):
            summary(f)
        cli = subprocess.run(
            [sys.executable, "-m", "liptrack.cli", "replay", str(f), "--summary"], capture_output=True, text=True
        )
        assert cli.returncode == 2 and "Traceback" not in cli.stderr and str(f) in cli.stderr
    with pytest.raises(SessionFileError):
        summary(tmp_path / "missing.mcap")


def test_full_disk_stops_recording_with_clear_error(tmp_path, monkeypatch):
    w = SessionWriter(tmp_path / "x.mcap", RecorderConfig(flush_s=0.0), "r", scene=False)

    def full(*a, **k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(w.f, "write", full)
    with pytest.raises(RecorderError, match="disk is full"):
        for i in range(100):
            w.write(Item("liptrack/r/sim/status", b'{"v":1}', i, i))


@pytest.mark.integration
def test_sigkill_leaves_recoverable_file(tmp_path):
    """Kill the recorder mid-session: at most about a second is lost, and recover() rebuilds the file."""
    net = Net()
    out = tmp_path / "killed.mcap"
    with client(net) as s:
        sim = spawn(["simrobot", *net.args, "--mode", "realtime"])
        rec = spawn(["liptrack.cli", "record", *net.args, "--out", str(out)])
        try:
            wait_alive(s, net.keys.alive_sim)
            wait_alive(s, net.keys.alive_recorder)
            sens = Collector(s, net.keys.sensors, wire.Sensors)
            time.sleep(4.0)
            stop(rec, signal.SIGKILL)
            n_live = len(sens.snapshot())
        finally:
            stop(sim)
    with pytest.raises(SessionFileError):
        session_info(out)  # no footer: the seeking reader refuses it
    fixed = tmp_path / "fixed.mcap"
    counts = recover(out, fixed)
    n_rec = counts.get(net.keys.sensors, 0)
    assert n_rec >= n_live - 200 - 20  # lost at most about a second (200 ticks) and a little
    info = session_info(fixed)
    assert info["topics"][net.keys.sensors] == n_rec
    assert "recovered" in info["metadata"]
    cli = subprocess.run(
        [sys.executable, "-m", "liptrack.cli", "recover", str(out), "--out", str(tmp_path / "cli.mcap")],
        capture_output=True,
        text=True,
    )
    assert cli.returncode == 0 and os.path.exists(tmp_path / "cli.mcap")


def test_writer_memory_stays_bounded_over_a_long_session(tmp_path, monkeypatch):
    """The MCAP writer keeps an index entry per chunk until the file is finished.
    With the configured chunking, a session's index must stay small: simulate
    60 s of a realtime session (200 Hz sensors, truth, telemetry of realistic
    size) and extrapolate the writer's growth to an hour (issue 10's soak)."""
    import tracemalloc

    from liptrack.config import Config
    from liptrack.configload import load_toml
    from liptrack.session import recorder as rec_mod

    cfg = load_toml(os.path.join(os.path.dirname(__file__), "..", "..", "config", "liptrack.toml"), Config)
    clock = [1000.0]
    monkeypatch.setattr(rec_mod.time, "monotonic", lambda: clock[0])
    w = SessionWriter(tmp_path / "long.mcap", cfg.recorder, "r", scene=False)
    rng = __import__("random").Random(0)
    sizes = {"sim/sensors": 900, "sim/truth": 700, "ctrl/telemetry": 3000, "ctrl/command": 500}
    blobs = {k: bytes(rng.getrandbits(8) for _ in range(n)) for k, n in sizes.items()}

    def run(seconds: float, tick0: int) -> int:
        n = int(seconds * 200)
        for k in range(tick0, tick0 + n):
            clock[0] += 0.005
            for topic, data in blobs.items():
                w.write(Item(f"liptrack/r/{topic}", data, k * 5_000_000, k * 5_000_000))
        return tick0 + n

    tracemalloc.start()
    try:
        tick = run(10.0, 0)  # channels, schemas, first chunks: one-off
        m0 = tracemalloc.get_traced_memory()[0]
        run(50.0, tick)
        m1 = tracemalloc.get_traced_memory()[0]
    finally:
        tracemalloc.stop()
    w.finish()
    per_hour = (m1 - m0) / 50.0 * 3600.0
    assert per_hour < 6e6, f"writer memory grows {per_hour / 1e6:.1f} MB per hour of session"
    info = session_info(tmp_path / "long.mcap")
    assert info["topics"]["liptrack/r/sim/sensors"] == 12000
