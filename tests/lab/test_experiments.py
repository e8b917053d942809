"""Experiments and benchmarks (issue 8): the maths of the identification, and
short runs producing well-formed output (benchmarks never fail on timing)."""

import json
import subprocess
import sys

import numpy as np
import pytest

from liptrack.lab.experiments import _model_response, ankle_limit, fit_step_response, step_time, summary_markdown


def test_fit_recovers_known_delay_and_damping():
    # synthetic responses of eqs. (22)-(24): with the commanded k_d, and with
    # extra realised velocity feedback (k_d -1.2 s instead of -0.34 s)
    for tp, kd_real in ((0.05, -0.34), (0.12, -1.2)):
        syn = _model_response(tp, 0.87, 800, -2.67, kd_real, 0.02)
        f = fit_step_response(np.arange(800) * 0.005, syn[:, 0], syn[:, 2], -2.67, -0.34, 0.02)
        assert f["T_p_damped_s"] == pytest.approx(tp, rel=1e-3)
        assert f["k_d_realised_s"] == pytest.approx(kd_real, rel=1e-3)
        assert f["extra_velocity_gain_s"] == pytest.approx(-0.34 - kd_real, abs=1e-3)
        assert f["fit_rms_com_damped_m"] < 1e-6
        assert f["z_c_fit_m"] == pytest.approx(0.87, rel=1e-3)
        if kd_real == -0.34:
            assert f["T_p_s"] == pytest.approx(tp, rel=1e-3)
        else:  # the paper's model with the commanded k_d cannot fit it
            assert f["fit_rms_com_m"] > 1e-4


def test_step_time_is_when_the_parameters_changed():
    ts = np.arange(1000) * 0.005
    version = np.where(ts >= 2.06, 2, 1)
    assert step_time(ts, version, 2.0) == pytest.approx(2.06)
    assert step_time(ts, np.ones(1000, int), 2.0) == 2.0  # never applied: nominal


def test_ankle_strategy_limit_matches_field_figure():
    # M omega d with d about 0.1 m: about 14 N s
    assert 13.0 < ankle_limit("backward") < 16.0
    assert ankle_limit("sideways") > ankle_limit("forward") > ankle_limit("backward")


def test_summary_markdown_lists_every_experiment():
    figs = {
        "push-sweep": {
            "push_duration_s": 0.1,
            "walking_phase": "x",
            "resolution_ns": 1.0,
            "table": [
                {
                    "condition": "standing",
                    "direction": "forward",
                    "stabilizer_on_ns": 20.0,
                    "stabilizer_off_ns": 10.0,
                    "ankle_limit_ns": 16.0,
                    "on_over_limit": 1.25,
                    "pattern_limit_ns": 25.0,
                    "on_over_pattern_limit": 0.8,
                }
            ],
        }
    }
    syn = _model_response(0.1, 0.87, 800, -2.67, -1.0, 0.02)
    fit = fit_step_response(np.arange(800) * 0.005, syn[:, 0], syn[:, 2], -2.67, -0.34, 0.02)
    figs["step-response"] = {"k_d": -0.34, "sagittal": fit, "lateral": fit, "suggested_T_p_s": 0.1}
    md = summary_markdown(figs)
    assert "| standing | forward | 20.0 | 10.0 | 16.0 | 1.25 | 25.0 | 0.80 |" in md and "push-sweep.png" in md
    assert "sagittal 100 ms (k_d -1.00 s)" in md and "Suggested T_p: 0.100 s" in md


@pytest.mark.integration
def test_experiment_walk_short_writes_figures_and_plot(tmp_path):
    r = subprocess.run(
        [sys.executable, "-m", "liptrack.cli", "experiment", "walk", "--short", "--json", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    figs = json.loads(r.stdout)
    assert figs["fell"] is False and figs["steps_completed"] == 3
    # from truth on the realistic plant, 3 steps, seed 0: CoM 8.5 mm, ZMP 35 mm rms (about 3x and 2.3x margins)
    assert figs["plant"] == "realistic"
    assert figs["com_rms_m"] < 0.025 and figs["zmp_rms_m"] < 0.08 and figs["zmp_mod_rms_m"] < 0.08
    assert (tmp_path / "walk.png").stat().st_size > 10000
    assert json.loads((tmp_path / "walk.json").read_text())["distance_m"] == pytest.approx(figs["distance_m"])
    assert (tmp_path / "sessions" / "walk.mcap").exists()


@pytest.mark.integration
def test_bench_short_is_well_formed():
    r = subprocess.run(
        [sys.executable, "-m", "liptrack.cli", "bench", "--short", "--json"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    b = json.loads(r.stdout)
    for section, keys in {
        "controller_compute": [
            "total_p50_ms",
            "total_p99_ms",
            "estimation_p99_ms",
            "ik_p99_ms",
            "budget_ms",
            "command_p50_ms",
            "command_p99_ms",
        ],
        "emulator": ["emulator_tick_p50_ms", "mujoco_alone_per_tick_ms"],
        "lockstep": ["ticks_per_s", "realtime_factor", "ratio_to_mujoco_alone"],
        "lockstep_with_recorder": ["ticks_per_s", "realtime_factor", "ratio_to_mujoco_alone"],
        "realtime": [
            "jitter_p99_ms",
            "latency_p50_ms",
            "latency_p99_ms",
            "late_ticks",
            "late_applied",
            "ticks_without_command",
            "emu_publish_lag_p99_ms",
            "emu_command_latency_p50_ms",
            "emu_command_latency_p99_ms",
        ],
        "realtime_with_recorder_dashboard": ["jitter_p99_ms", "late_ticks", "ticks_without_command"],
        "zenoh_floor": ["round_trip_p50_ms", "round_trip_p99_ms"],
    }.items():
        for k in keys:
            v = b[section][k]
            assert isinstance(v, int | float) and np.isfinite(v), (section, k, v)
    assert b["lockstep"]["ok"] is True and b["lockstep_with_recorder"]["ok"] is True
    # the emulator timed every tick it published, and every command it got back
    rt = b["realtime"]
    assert rt["emu_publish_lag_count"] == rt["sensors_sent"] > 0, rt
    got = rt["emu_command_latency_count"]
    assert rt["commands_applied"] - 2 <= got <= rt["commands_applied"] + rt["late_applied"] + 2, rt
    # each figure carries the machine's CPU over its run (Linux: /proc/stat)
    for section in ("controller_compute", "emulator", "lockstep", "realtime", "zenoh_floor"):
        f = [b[section][f"host_{k}_frac"] for k in ("busy", "idle", "steal")]
        assert all(0.0 <= x <= 1.0 for x in f) and sum(f) == pytest.approx(1.0), (section, f)
    assert b["lockstep_with_recorder"]["recorder"] is True and b["lockstep"]["recorder"] is False


def test_ankle_limit_follows_the_support_polygon_of_the_phase():
    from liptrack.lab.experiments import PHASES

    standing = {d: ankle_limit(d, "standing") for d in ("forward", "backward", "left", "right")}
    assert standing["left"] == pytest.approx(standing["right"], rel=1e-6)  # symmetric stance
    # single support on the right foot (mid and late): the polygon is one sole,
    # so a push to the left (over the sole's inner edge) is caught by far less
    # than standing; the capture point moves left as the step goes on
    for c in ("walking-early", "walking", "walking-late"):
        assert ankle_limit("left", c) < 0.5 * standing["left"], c
    assert ankle_limit("left", "walking-late") < ankle_limit("left", "walking") < ankle_limit("left", "walking-early")
    # double support while walking: both soles, limits of the standing order
    for d in ("forward", "backward", "left", "right"):
        assert 0.4 * standing[d] < ankle_limit(d, "walking-double") < 2.5 * standing[d], d
    assert set(PHASES) == {"walking", "walking-double", "walking-early", "walking-late"}


def test_terrain_map_covers_both_slopes_and_tiles_and_renders(tmp_path):
    from liptrack.lab.terrain_map import grounds, markdown, plot
    from liptrack.terrain_spec import parse_terrain

    g = grounds()
    fams = {f for f, _s, _v in g}
    assert fams == {"flat", "along", "across", "tiles"}
    for _f, spec, _v in g:
        parse_terrain(spec.format(seed=3))  # every ground is a valid spec
    table = [
        {
            "family": f,
            "terrain": s.format(seed="SEED"),
            "value": v,
            "survived": 1,
            "n": 2,
            "fell_seeds": [4],
            "errors": [],
            "distance_m_median": 0.5,
        }
        for f, s, v in g
    ]
    figs = {"seeds": [3, 4], "table": table}
    md = markdown(figs)
    assert "| cross:-6 | 1/2 | 4 | 0.50 |" in md and "seeds 3-4" in md
    plot(figs, tmp_path / "t.png")
    assert (tmp_path / "t.png").stat().st_size > 10000


def test_loop_figures_identify_a_known_lag_and_force_steps():
    """Synthetic step response: the truth CoP follows p^d* as a 40 ms lag; the
    target force difference f_Lz - f_Rz steps by -150 N and the measured one
    by +100 N (as the standing robot's did, measured: the opposite way). The
    figures give back the lag and both steps, with their signs."""
    import math

    from wire_samples import sample

    from liptrack import wire
    from liptrack.lab.experiments import _loop_figures

    dt, n, k_step = 0.005, 800, 400
    tele, trs, p = [], [], 0.0
    for k in range(n):
        after = k >= k_step
        pd = -0.02 if after else 0.0
        p += (pd - p) * (1 - math.exp(-dt / 0.04))
        m = sample(wire.Telemetry)
        m.tick, m.zmp_mod = k, [0.0, pd]
        d_ref, d_meas = (75.0, -50.0) if after else (0.0, 0.0)
        m.f_ref_r, m.f_ref_l = [0.0, 0.0, 210.0 + d_ref], [0.0, 0.0, 210.0 - d_ref]
        m.f_r, m.f_l = [0.0, 0.0, 210.0 + d_meas], [0.0, 0.0, 210.0 - d_meas]
        tele.append(m)
        tr = sample(wire.Truth)
        tr.tick, tr.cop = k, [0.0, p]
        trs.append(tr)
    t = np.arange(n) * dt
    f = _loop_figures(tele, trs, t, t, k_step * dt, 1)
    assert f["zmp_lag_T_s"] + f["zmp_lag_delay_s"] == pytest.approx(0.04, abs=0.006)
    assert f["zmp_lag_fit_rms_m"] < 5e-4
    assert f["est_force_diff_target_step_n"] == pytest.approx(-150.0)
    assert f["est_force_diff_realised_step_n"] == pytest.approx(100.0)


@pytest.mark.integration
def test_bench_browser_opens_a_page_from_its_own_process_and_says_why_not():
    """bench --browser drives headless Chromium from a separate process (its
    Playwright thread would share the observer's GIL): it opens a served page
    and closes; a page that does not load is an error that says so."""
    import http.server
    import threading

    from helpers import require

    from liptrack.lab import bench
    from liptrack.lab.run import free_port

    require(bench.browser_available())

    seen: list[str] = []

    class Page(http.server.BaseHTTPRequestHandler):
        def do_GET(self):  # http.server's name
            seen.append(self.path)
            body = b"<html><body>liptrack bench page</body></html>"
            self.send_response(200)
            self.send_header("Content-Type", "text/html")
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

        def log_message(self, *a):
            pass

    port = free_port()
    srv = http.server.HTTPServer(("127.0.0.1", port), Page)
    threading.Thread(target=srv.serve_forever, daemon=True).start()
    try:
        b = bench._Browser(f"http://127.0.0.1:{port}/")
        assert b._p.poll() is None and "/" in seen  # open, in another process
        b.close()
        assert b._p.returncode == 0
    finally:
        srv.shutdown()
    with pytest.raises(RuntimeError, match="did not open the dashboard"):
        bench._Browser(f"http://127.0.0.1:{free_port()}/")  # nothing listens there
