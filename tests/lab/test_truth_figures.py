"""Figures from truth (issue 16): the pure computation on synthetic messages,
and a recorded session's figures against a computation written here from the
MCAP file alone, over real processes on the default (realistic) plant."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from liptrack import wire
from liptrack.lab.truth_figures import tracking_figures

Z4 = [1.0, 0.0, 0.0, 0.0]


def truth(tick: int, com: tuple[float, float], cop: tuple[float, float] | None, r=(0.0, -0.08), l=(0.0, 0.08)):
    return wire.Truth(
        tick=tick,
        t=tick * 0.005,
        base_pos=[0.0, 0.0, 0.9],
        base_quat=Z4,
        base_linvel=[0.0] * 3,
        base_angvel=[0.0] * 3,
        com=[com[0], com[1], 0.87],
        com_vel=[0.0] * 3,
        cop=list(cop) if cop is not None else None,
        grf=[0.0, 0.0, 420.0],
        contact_r=True,
        contact_l=True,
        sole_pos_r=[r[0], r[1], 0.0],
        sole_quat_r=Z4,
        sole_pos_l=[l[0], l[1], 0.0],
        sole_quat_l=Z4,
        push=[0.0] * 3,
    )


def info(tick: int, n: int, wfp: list[float]) -> wire.PatternInfo:
    return wire.PatternInfo(
        tick=tick,
        name="synthetic",
        dt=0.005,
        n=n,
        world_from_pattern=wfp,
        com=[[0.001 * i, 0.0, 0.87] for i in range(n)],
        zmp=[[0.001 * i, 0.0] for i in range(n)],
        support=[0] * n,
        feet0=[[0.0, -0.08], [0.0, 0.08]],
        landings=[wire.Landing(side="left", pos=[0.01, 0.08], yaw=0.0, k=n - 30)],
    )


def test_truth_against_a_rotated_placement():
    """The pattern frame turned by 90 degrees and moved: the truth sits 3 mm (CoM)
    and 4 mm (CoP) off the placed pattern at every tick; the landed foot 5 mm."""
    wfp = [1.0, 2.0, math.pi / 2]
    n = 100
    pi = info(50, n, wfp)

    def place(x, y):
        return 1.0 - y, 2.0 + x

    trs = []
    for i in range(n):
        cx, cy = place(0.001 * i, 0.0)
        left = place(0.01, 0.08) if i >= n - 30 + 20 else place(0.0, 0.08)
        if i >= n - 30 + 20:
            left = (left[0] + 0.003, left[1] + 0.004)  # 5 mm off its footstep
        trs.append(truth(50 + i, (cx + 0.003, cy), (cx, cy - 0.004), r=place(0.0, -0.08), l=left))
    f = tracking_figures(trs, [], [pi])
    assert f["com_rms_m"] == pytest.approx(0.003, abs=1e-9)
    assert f["zmp_rms_m"] == pytest.approx(0.004, abs=1e-9)
    assert f["foot_err_max_m"] == pytest.approx(0.005, abs=1e-9)
    assert f["start_offset_m"] == pytest.approx(0.0, abs=1e-9)
    assert f["landings"] == 1
    # a fall at tick 100: later ticks do not count
    trs_fall = [*trs[:50], *[truth(t.tick, (9.0, 9.0), None) for t in trs[50:]]]
    assert tracking_figures(trs_fall, [], [pi], until_tick=100)["com_rms_m"] == pytest.approx(0.003, abs=1e-9)
    assert tracking_figures(trs_fall, [], [pi])["com_rms_m"] > 1.0


def test_modified_zmp_is_placed_on_the_truth_feet():
    """p^d* is in the controller's ground frame (Fig. 8): in double support the
    soles' midpoint and mean heading. Here the truth feet are turned by 90 deg
    at (1, 2): p^d* = (0.02, 0.01) in that frame is (0.99, 2.02) in the world."""
    n = 10
    pi = info(0, n, [0.0, 0.0, 0.0])
    q90 = [math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)]
    trs, tele = [], []
    for i in range(n):
        tr = truth(i, (0.0, 0.0), (0.99, 2.02 + 0.002), r=(1.08, 2.0), l=(0.92, 2.0))
        tr.sole_quat_r = tr.sole_quat_l = q90
        trs.append(tr)
        tele.append(_tele(i, [0.02, 0.01]))
    f = tracking_figures(trs, tele, [pi])
    assert f["zmp_mod_rms_m"] == pytest.approx(0.002, abs=1e-9)


def _tele(tick: int, zmp_mod: list[float], support: str = "double") -> wire.Telemetry:
    from wire_samples import sample

    m = sample(wire.Telemetry)
    m.tick, m.state, m.support, m.zmp_mod, m.reset_count = tick, "walking", support, zmp_mod, 0
    return m


def test_modified_zmp_error_split_by_support_phase():
    """30 ticks of double support with the truth CoP 6 mm off p^d*, then 10 of
    single support (on the right sole) 2 mm off: each phase's rms is its own
    offset, and the whole is their pooled rms."""
    n = 40
    pi = info(0, n, [0.0, 0.0, 0.0])
    trs, tele = [], []
    for i in range(n):
        double = i < 30
        # p^d* = (0.01, 0) in the phase's ground frame: the soles' midpoint (0, 0),
        # or the right sole (0, -0.08)
        want = (0.01, 0.0) if double else (0.01, -0.08)
        off = 0.006 if double else 0.002
        trs.append(truth(i, (0.0, 0.0), (want[0], want[1] + off)))
        tele.append(_tele(i, [0.01, 0.0], "double" if double else "right"))
    f = tracking_figures(trs, tele, [pi])
    assert f["zmp_mod_rms_double_m"] == pytest.approx(0.006, abs=1e-12)
    assert f["zmp_mod_rms_single_m"] == pytest.approx(0.002, abs=1e-12)
    assert f["zmp_mod_rms_m"] == pytest.approx(math.sqrt((30 * 0.006**2 + 10 * 0.002**2) / 40), abs=1e-12)


def test_lag_model_figure_of_a_ramp_is_its_speed_times_t_p():
    """A first-order lag of T behind a ramp at v settles v T behind it (eq. 22):
    p^d* moving at 0.5 m/s for 10 s, T_p = 50 ms: 25 mm, whatever the truth CoP
    does; a p^d* at rest scores 0."""
    from liptrack.lab.truth_figures import lag_rms

    dt, v = 0.005, 0.5
    ramp = np.array([[v * dt * i, 0.0] for i in range(2000)])
    # the discrete lag settles at v dt / a - v dt behind, a = 1 - exp(-dt / T)
    a = 1.0 - math.exp(-dt / 0.05)
    lag = v * dt * (1.0 - a) / a
    assert lag == pytest.approx(v * 0.05, rel=0.06)
    assert lag_rms(ramp, 0.05, dt) == pytest.approx(lag, rel=0.02)
    assert lag_rms(np.tile([0.3, -0.1], (100, 1)), 0.05, dt) == 0.0
    # through tracking_figures: the same ramp as p^d*, in double support
    n = 400
    pi = info(0, n, [0.0, 0.0, 0.0])
    trs = [truth(i, (0.0, 0.0), (0.0, 0.0)) for i in range(n)]
    tele = [_tele(i, [v * dt * i, 0.0]) for i in range(n)]
    f = tracking_figures(trs, tele, [pi], t_p=0.05)
    assert f["zmp_mod_model_tp_m"] == pytest.approx(lag_rms(ramp[:n], 0.05, dt), rel=1e-9)
    assert f["zmp_mod_model_tp_m"] > 0.02


@pytest.mark.integration
def test_recorded_walk_figures_match_an_independent_computation(tmp_path):
    """The README's `liptrack run --scenario walk` on the default plant, 3 steps,
    recorded: the run's truth figures, `replay --summary`'s, and a computation
    here straight from the MCAP file (its own rotation maths) agree."""
    from mcap.reader import make_reader

    rec = tmp_path / "walk.mcap"
    out = subprocess.run(
        [sys.executable, "-m", "liptrack", "run", "--scenario", "walk", "--steps", "3", "--json", "--record", str(rec)],
        capture_output=True,
        text=True,
        timeout=240,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    run = json.loads(out.stdout)
    assert run["plant"] == "realistic" and run["ok"] and not run["fell"] and run["steps_completed"] == 3
    assert run["physics_errors"] == 0
    summ = json.loads(
        subprocess.run(
            [sys.executable, "-m", "liptrack", "replay", str(rec), "--summary", "--json"],
            capture_output=True,
            text=True,
            check=True,
            timeout=120,
        ).stdout
    )
    truth, pats = {}, []
    with open(rec, "rb") as f:
        for _schema, channel, message in make_reader(f).iter_messages():
            if channel.topic.endswith("/sim/truth"):
                d = json.loads(message.data)
                truth[(d["reset_count"], d["tick"])] = d
            elif channel.topic.endswith("/ctrl/pattern"):
                pats.append(json.loads(message.data))
    assert len(pats) == 1
    p = pats[0]
    x0, y0, yaw = p["world_from_pattern"]
    R = np.array([[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]])
    ce, ze = [], []
    for i, (c, z) in enumerate(zip(p["com"], p["zmp"])):
        tr = truth.get((p["reset_count"], p["tick"] + i * p["stride"]))
        if tr is None:
            continue
        cw = R @ np.array(c[:2]) + [x0, y0]
        ce.append(np.linalg.norm(np.array(tr["com"][:2]) - cw))
        if tr["cop"] is not None:
            ze.append(np.linalg.norm(np.array(tr["cop"]) - (R @ np.array(z) + [x0, y0])))
    com_rms = math.sqrt(np.mean(np.square(ce)))
    zmp_rms = math.sqrt(np.mean(np.square(ze)))
    assert len(ce) > 0.9 * p["n"]
    for figs in (run, summ):
        assert figs["com_rms_m"] == pytest.approx(com_rms, rel=1e-6)
        assert figs["zmp_rms_m"] == pytest.approx(zmp_rms, rel=1e-6)
    # measured on this plant: CoM 8.5 mm, ZMP 35 mm rms (3 steps, seed 0); 2-3x margins
    assert 0.001 < com_rms < 0.025 and zmp_rms < 0.08
    assert summ["zmp_mod_rms_m"] == pytest.approx(run["zmp_mod_rms_m"], rel=1e-6)
    assert summ["foot_err_max_m"] == pytest.approx(run["foot_err_max_m"], rel=1e-6) and run["foot_err_max_m"] < 0.03
    assert run["start_offset_m"] < 0.005  # the controller's world is the truth world at the start


@pytest.mark.integration
def test_a_diverging_simulation_fails_the_run():
    """An absurd push (10 MN) makes MuJoCo diverge: the emulator reports it and
    `liptrack run` fails with the reason instead of judging a reset robot."""
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "liptrack",
            "run",
            "--scenario",
            "stand",
            "--duration",
            "2",
            "--push",
            "0.2:1e7,0,0:0.05",
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=240,
    )
    assert out.returncode == 1, out.stderr[-2000:]
    res = json.loads(out.stdout)
    assert res["ok"] is False and "diverged" in res["error"], res


def test_a_run_reports_the_sensor_ticks_its_controller_never_got():
    """A lockstep run whose controller missed sensor ticks (answered with the
    next tick's reference) is not the run its seed repeats: its result says how
    many, from the controller's last telemetry, and stays a valid run."""
    from types import SimpleNamespace

    from liptrack.lab.run import RunOptions, _summarize

    def tele(tick: int, gaps: int) -> SimpleNamespace:
        return SimpleNamespace(
            state="standing", tick=tick, reset_count=0, compute_s=0.001, late_ticks=0, sensor_gaps=gaps
        )

    state = {
        "truth": [],
        "tele": [tele(1, 0), tele(2, 1), tele(3, 2)],
        "t0_tick": None,
        "fall": None,
        "truth_full": [],
        "patterns": [],
        "events": [],
        "sim_events": [],
    }
    r = _summarize(RunOptions(scenario="stand"), state, 1.0, None, None)
    assert r.sensor_gaps == 2 and r.as_dict()["sensor_gaps"] == 2 and r.ok
    state["tele"] = [tele(1, 0)]
    assert _summarize(RunOptions(scenario="stand"), state, 1.0, None, None).sensor_gaps == 0
