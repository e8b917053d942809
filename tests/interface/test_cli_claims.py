"""The README's smaller claims, as a user runs them: `liptrack gains`, `pattern
--check`, `export`, `$LIPTRACK_CONFIG`, the Zenoh configs, and the robot model
being what its generator writes."""

from __future__ import annotations

import csv
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]


def liptrack(*args: str, env: dict[str, str] | None = None, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "liptrack", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env={**os.environ, **(env or {})},
        cwd=ROOT,
    )


def test_gains_places_the_papers_poles():
    """`liptrack gains --poles -13,-3,omega`: K of eq. (26) whose closed loop
    (eq. 27) has exactly those poles, checked here with numpy on eq. (25)."""
    r = liptrack("gains", "--zc", "0.87", "--tp", "0.05", "--poles", "-13,-3,omega", "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    g, zc, tp = 9.81, 0.87, 0.05
    A = np.array([[0, 1, 0], [g / zc, 0, -g / zc], [0, 0, -1 / tp]])
    B = np.array([[0], [0], [1 / tp]])
    ev = np.linalg.eigvals(A - B @ np.array([d["K"]]))
    assert sorted(ev.real) == pytest.approx(sorted([-13.0, -3.0, -math.sqrt(g / zc)]), abs=1e-6)
    assert d["omega_c"] == pytest.approx(math.sqrt(g / zc))
    bad = liptrack("gains", "--poles", "-13,3,omega")
    assert bad.returncode == 2 and "Traceback" not in bad.stderr and bad.stderr.strip()


def test_pattern_written_then_checked(tmp_path):
    out = tmp_path / "walk.csv"
    r = liptrack("pattern", "walk", "--steps", "3", "--out", str(out), "--json", timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    d = json.loads(r.stdout)
    assert d["steps"] == 3 and out.stat().st_size > 10_000
    ok = liptrack("pattern", "--check", str(out), "--json", timeout=300)
    assert ok.returncode == 0 and json.loads(ok.stdout)["ok"] is True, ok.stderr[-2000:]
    # a corrupted file: a ZMP moved 30 cm breaks the LIPM equation, and the check says so
    rows = list(csv.reader(out.read_text().splitlines()))
    header = next(i for i, r_ in enumerate(rows) if r_ and "zmp_x" in r_)
    col = rows[header].index("zmp_x")
    k = header + 1 + len(rows) // 3
    rows[k][col] = str(float(rows[k][col]) + 0.3)
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join(",".join(r_) for r_ in rows) + "\n")
    r = liptrack("pattern", "--check", str(bad), "--json", timeout=300)
    assert r.returncode == 1 and json.loads(r.stdout)["ok"] is False


@pytest.mark.integration
def test_export_a_recorded_topic_to_csv(tmp_path):
    """A recorded session's telemetry exported: one row per message, ticks in
    order, and the values those of the MCAP file."""
    from mcap.reader import make_reader

    rec = tmp_path / "s.mcap"
    r = liptrack("run", "--scenario", "stand", "--duration", "1", "--record", str(rec), "--json", timeout=240)
    assert r.returncode == 0, r.stderr[-2000:]
    out = tmp_path / "t.csv"
    e = liptrack("export", str(rec), "--topic", "ctrl/telemetry", "--csv", str(out))
    assert e.returncode == 0, e.stderr
    rows = list(csv.DictReader(out.read_text().splitlines()))
    with open(rec, "rb") as f:
        msgs = [
            json.loads(m.data) for _s, c, m in make_reader(f).iter_messages() if c.topic.endswith("/ctrl/telemetry")
        ]
    assert len(rows) == len(msgs) > 100
    assert [int(r_["tick"]) for r_ in rows] == [m["tick"] for m in msgs]
    assert float(rows[-1]["z_ctrl"]) == pytest.approx(msgs[-1]["z_ctrl"])
    missing = liptrack("export", str(rec), "--topic", "nope/nothing", "--csv", str(tmp_path / "n.csv"))
    assert missing.returncode == 2 and "Traceback" not in missing.stderr


def test_liptrack_config_env_is_read(tmp_path):
    """`$LIPTRACK_CONFIG` names the file every command reads: a bad one is an
    error naming the field; a good one changes what `gains` places (z_c)."""
    bad = tmp_path / "bad.toml"
    bad.write_text("[controller.gains]\nk_c = -4.0\n")
    r = liptrack("run", "--scenario", "stand", "--duration", "0.5", env={"LIPTRACK_CONFIG": str(bad)}, timeout=120)
    assert r.returncode != 0 and "k_c" in (r.stdout + r.stderr)
    from liptrack.config import load_config

    good = tmp_path / "good.toml"
    good.write_text("[sim]\nseed = 42\n[controller.gains]\nz_c = 0.8\n")
    os.environ["LIPTRACK_CONFIG"] = str(good)
    try:
        cfg = load_config(None)
    finally:
        del os.environ["LIPTRACK_CONFIG"]
    assert cfg.sim.seed == 42 and cfg.controller.gains.z_c == 0.8


@pytest.mark.parametrize("name", sorted(p.name for p in (ROOT / "config").glob("*.json5")))
def test_zenoh_config_files_are_valid_zenoh_configs(name):
    """Each JSON5 file in config/ (client, router, TLS with access control)
    parses as a Zenoh config, with the keys the README says it sets."""
    import zenoh

    path = ROOT / "config" / name
    conf = zenoh.Config.from_file(str(path))
    text = path.read_text()
    if "tls" in name:
        assert "tls/" in text and "root_ca_certificate" in text
    if "router" in name:
        assert json.loads(conf.get_json("mode")) == "router"
    if name == "zenoh-tls-router.json5":
        acl = json.loads(conf.get_json("access_control"))
        assert acl["enabled"] is True and acl["default_permission"] == "deny" and acl["rules"]


def test_robot_model_is_what_its_generator_writes(tmp_path):
    """simrobot/models/hrp4c_like/robot.xml is generate.py's output, byte for byte."""
    gen = ROOT / "simrobot" / "models" / "hrp4c_like" / "generate.py"
    out = tmp_path / "robot.xml"
    r = subprocess.run([sys.executable, str(gen), str(out)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert out.read_bytes() == (gen.parent / "robot.xml").read_bytes()


def test_up_generates_the_autostart_pattern_before_the_services(tmp_path, monkeypatch, capsys):
    """`liptrack up --autostart NAME` on a cold cache: the pattern is generated
    (once) before the realtime services start, into the cache the controller
    reads; a warm cache is left alone."""
    from controller.motion.pattern_io import cached_path, load_npz
    from liptrack.lab.up import warm_pattern

    monkeypatch.setenv("LIPTRACK_CACHE", str(tmp_path))
    path = cached_path("stand", 0.005)
    assert str(path).startswith(str(tmp_path)) and not path.exists()
    assert warm_pattern("stand", 0.005) is True
    assert "generating the stand pattern" in capsys.readouterr().out
    assert path.exists() and load_npz(path).name == "stand"
    assert warm_pattern("stand", 0.005) is False
    assert capsys.readouterr().out == ""


def test_pattern_worker_generates_into_the_cache_in_a_child_process(tmp_path, monkeypatch):
    """A pattern the controller does not have is generated by a child process
    (never beside the tick in the controller's interpreter); a failure there
    comes back as an error naming the cause."""
    from controller.motion.pattern_io import cached_path, load_npz
    from controller.motion.pattern_worker import generate_into_cache

    monkeypatch.setenv("LIPTRACK_CACHE", str(tmp_path))
    path = cached_path("stand", 0.005, None, end_s=0.5)
    assert not path.exists()
    generate_into_cache("stand", 0.005, {"end_s": 0.5})
    p = load_npz(path)
    assert p.name == "stand" and p.meta["gait"]["end_s"] == 0.5
    with pytest.raises(RuntimeError, match="unknown pattern"):
        generate_into_cache("jog", 0.005, {})


def test_run_gait_overrides_are_checked_before_anything_starts():
    """``liptrack run --gait NAME=VALUE``: the pattern's parameters, numbers
    only, checked against the scenario's gait; --steps merges in once."""
    from liptrack.cli.run import parse_gait

    ov = parse_gait(["double_support_ratio=0.3", "com_height = 0.82"], "pavement", steps=4)
    assert ov == {"double_support_ratio": 0.3, "com_height": 0.82, "steps": 4.0}
    assert parse_gait([], "walk") == {}
    with pytest.raises(ValueError, match="unknown pattern parameter; accepted: step_length"):
        parse_gait(["first=1"], "walk")  # a side, not a number: not accepted
    with pytest.raises(ValueError, match="double_support_ratio: must be in"):
        parse_gait(["double_support_ratio=0.9"], "walk")
    with pytest.raises(ValueError, match="once"):
        parse_gait(["steps=2"], "walk", steps=3)
    with pytest.raises(ValueError, match="expected a number"):
        parse_gait(["step_period=slow"], "walk")
    with pytest.raises(ValueError, match="expected NAME=VALUE"):
        parse_gait(["step_period"], "walk")
    with pytest.raises(ValueError, match="finite number"):
        parse_gait(["zmp_offset_x=nan"], "walk")  # a field without a range check
    with pytest.raises(ValueError, match="finite whole number"):
        parse_gait(["steps=2.5"], "walk")
    # the CLI refuses with exit code 2 and the reason, before starting any process
    r = subprocess.run(
        [sys.executable, "-m", "liptrack", "run", "--gait", "com_height=2"], capture_output=True, text=True, timeout=60
    )
    assert r.returncode == 2 and "com_height: must be in [0.6, 1.0] m" in r.stderr
