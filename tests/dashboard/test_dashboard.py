"""Dashboard logic (unit) and end to end in headless Chromium (issue 7)."""

import math
import os
import re
import shutil
import subprocess
import sys

import msgspec
import numpy as np
import pytest
from wire_samples import sample

from dashboard.state import PLOTS, History, Live, ParamForm, pick, poles_text, status_markdown
from liptrack import wire


def tele(**kw):
    t = sample(wire.Telemetry)
    for k, v in kw.items():
        setattr(t, k, v)
    return t


def test_pick_and_history_series():
    t = tele(com=[0.3, -0.1], zmp_meas=None)
    assert pick(t, "com.1") == -0.1 and math.isnan(pick(t, "zmp_meas.0"))
    h = History(window_s=1.0, decimate=1)
    for k in range(300):
        h.add(tele(t=k * 0.005, com=[k * 0.001, 0.0]))
    cols = h.series("sagittal")
    assert len(cols) == 1 + len(PLOTS["sagittal"][1])
    assert len(cols[0]) == h.n and cols[0][-1] == pytest.approx(299 * 0.005)  # rolling window
    assert cols[1][-1] == pytest.approx(0.299)


def test_status_markdown_shows_state_and_services():
    live = Live()
    live.on_tele(tele(state="fallen", reason="pelvis tilt 40 deg", late_ticks=3))
    live.alive = {"sim": True, "ctrl": True}
    md = status_markdown(live)
    assert "fallen: pelvis tilt 40 deg" in md and "late: 3" in md and "sim: up" in md


def test_param_form_changes_apply_reject_undo():
    f = ParamForm()
    f.load(
        {
            "params": {"k_c": 5.0, "poles": [-13.0, -3.0, -3.36], "stabilizer": True},
            "K": [1, 2, 3],
            "closed_loop_poles": [-13.0, -3.0, -3.36],
        }
    )
    assert f.changes({"k_c": 5.0, "poles": [-13.0, -3.0, -3.36], "stabilizer": True}) == {}
    sent = f.changes({"k_c": 3.0, "poles": [-13.0, -3.0, -3.36], "stabilizer": False})
    assert sent == {"k_c": 3.0, "stabilizer": False}
    assert f.applied(sent, {"ok": True, "params": {"k_c": 3.0, "poles": [-13, -3, -3.36], "stabilizer": False}})
    assert f.current["k_c"] == 3.0 and "applied" in f.message
    assert not f.applied(
        {"k_c": -1.0}, {"ok": False, "error": "k_c: -1 is out of range", "params": {"k_c": 3.0, "stabilizer": False}}
    )
    assert f.current["k_c"] == 3.0 and "rejected: k_c: -1 is out of range" in f.message
    assert f.undo_set() == {"k_c": 5.0, "stabilizer": True}
    assert "K = [1.000, 2.000, 3.000]" in poles_text(f.implied)


def test_param_form_shows_the_k_in_force_and_omega_poles():
    """K following the poles shows the K in force, marked, not zeros; an "omega"
    pole shows as -sqrt(g/z_c) and stays "omega" unless edited."""
    import math

    f = ParamForm()
    f.load(
        {
            "params": {"poles": [-13.0, -3.0, "omega"], "K": None, "z_c": 0.87},
            "K": [-1.55, -0.46, -0.03],
            "closed_loop_poles": [-13.0, -3.36, -3.0],
        }
    )
    assert f.shown("K") == [-1.55, -0.46, -0.03] and "follows the poles" in f.label_note("K")
    w = -math.sqrt(9.81 / 0.87)
    assert f.shown("poles") == [-13.0, -3.0, w] and "omega" in f.label_note("poles")
    # untouched controls send nothing
    assert f.changes({"K": [-1.55, -0.46, -0.03], "poles": [-13.0, -3.0, w]}) == {}
    # editing the first pole keeps the omega one symbolic; editing K fixes K
    assert f.changes({"poles": [-10.0, -3.0, w]}) == {"poles": [-10.0, -3.0, "omega"]}
    assert f.changes({"K": [-2.0, -0.46, -0.03]}) == {"K": [-2.0, -0.46, -0.03]}
    assert f.changes({"poles": [-13.0, -3.0, -4.0]}) == {"poles": [-13.0, -3.0, -4.0]}


def test_identified_t_p_is_read_from_a_step_response_file(tmp_path):
    import json

    from dashboard.state import identified_t_p_of

    ok = tmp_path / "sr.json"
    ok.write_text(json.dumps({"identified_T_p_s": 0.045, "identified_from": "the paper's model"}))
    assert identified_t_p_of(str(ok)) == (0.045, "the paper's model")
    none = tmp_path / "none.json"
    none.write_text(json.dumps({"identified_T_p_s": None, "identified_from": "fits only at its T_p bound"}))
    assert identified_t_p_of(str(none)) == (None, "fits only at its T_p bound")
    assert identified_t_p_of(str(tmp_path / "missing.json"))[0] is None
    bad = tmp_path / "bad.json"
    bad.write_text("[1, 2]")
    assert "not a step-response.json" in identified_t_p_of(str(bad))[1]


# ---------------------------------------------------------------- end to end
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"


def _have_browser() -> str | None:
    if not os.path.exists(CHROMIUM):
        return "Debian's chromium is not installed (apt-get install -y chromium)"
    try:
        import playwright  # noqa: F401
    except ImportError:
        return "playwright is not installed"
    return None


@pytest.mark.integration
def test_dashboard_end_to_end(tmp_path):
    from helpers import Net, client, query, require, services, spawn, stop, wait_alive

    require(_have_browser())
    from playwright.sync_api import sync_playwright

    from liptrack.lab.run import RunOptions, free_port, run_scenario

    # a short recorded session for the replay part
    (tmp_path / "sessions").mkdir()
    rec = run_scenario(RunOptions(scenario="walk", overrides={"steps": 2}, record=str(tmp_path / "sessions/s.mcap")))
    assert rec.ok, rec.error
    net = Net()
    port = free_port()
    with client(net) as s:
        # a slower refresh than the default 30 Hz: the software-rendered browser shares 2 cores here
        conf = tmp_path / "dash.toml"
        conf.write_text("[dashboard]\nrate_hz = 4.0\n")
        dash = subprocess.Popen(
            [sys.executable, "-m", "dashboard", *net.args, "--port", str(port), "--config", str(conf)],
            cwd=tmp_path,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            start_new_session=True,
        )
        procs = [dash]
        with services(procs):
            wait_alive(s, net.keys.alive_dashboard)
            with sync_playwright() as pw:
                b = pw.chromium.launch(
                    executable_path=CHROMIUM,
                    args=[
                        "--headless",
                        "--no-sandbox",
                        "--disable-gpu",
                        "--no-first-run",
                        "--disable-background-networking",
                        "--disable-component-update",
                        "--disable-sync",
                    ],
                )
                # small: Chromium draws WebGL on the CPU here (SwiftShader); at 1000 x 700 a
                # page script waited 75-125 s for the renderer beside the realtime robot
                page = b.new_page(viewport={"width": 640, "height": 400})
                try:
                    # the tick threads run first (SCHED_FIFO): beside them the browser got
                    # too little CPU for Playwright's 30 s default, for 17-90 s at a time
                    page.set_default_timeout(90_000)
                    # the page loads before the robot starts, as when someone opens the
                    # dashboard first: on 2 cores, loading it beside the two realtime
                    # tick threads took over 60 s of the software-rendered browser's time
                    page.goto(f"http://127.0.0.1:{port}/")
                    page.get_by_text("Tuning", exact=True).wait_for(timeout=60000)
                    # realtime, as people use the dashboard (lockstep would take both cores from the browser)
                    sim = spawn(["simrobot", *net.args, "--mode", "realtime"])
                    procs += [sim, spawn(["controller", *net.args, "--mode", "realtime"])]
                    wait_alive(s, net.keys.alive_ctrl)
                    # the status line, not the hidden Tuning tab's "foot_t_standing"
                    page.get_by_text(re.compile(r"Controller:\s*standing")).first.wait_for(timeout=180_000)
                    page.wait_for_timeout(1500)
                    img = _shot3d(page)
                    center = img[img.shape[0] // 4 : 3 * img.shape[0] // 4, img.shape[1] // 4 : 3 * img.shape[1] // 4]
                    assert len(np.unique(center.reshape(-1, center.shape[-1]), axis=0)) > 50  # not blank
                    # the rest needs the controller's parameters and a session file, not
                    # the robot: without the emulator's tick the browser gets the CPU back
                    stop(sim)
                    # tuning: change k_c in the page, the controller's parameter changes
                    page.get_by_text("Tuning", exact=True).click()
                    box = _input_after(page, "k_c [1/s]")
                    box.fill("3.5")
                    box.press("Enter")
                    page.wait_for_timeout(300)
                    page.get_by_role("button", name="Apply", exact=True).click()
                    page.get_by_text("applied: k_c").wait_for(timeout=10000)
                    got = msgspec.json.decode(query(s, net.keys.params, None))
                    assert got["params"]["k_c"] == 3.5
                    # a rejected value shows the controller's reason; the control returns to the value in force
                    box.fill("-1")
                    box.press("Enter")
                    page.wait_for_timeout(300)
                    page.get_by_role("button", name="Apply", exact=True).click()
                    page.get_by_text("out of range").first.wait_for(timeout=10000)
                    page.wait_for_timeout(500)
                    assert float(box.input_value()) == 3.5
                    assert msgspec.json.decode(query(s, net.keys.params, None))["params"]["k_c"] == 3.5
                    # replay: open the session and scrub: the robot moves
                    page.get_by_text("Replay", exact=True).click()
                    page.get_by_role("button", name="Open", exact=True).click()
                    page.get_by_text("s.mcap").first.wait_for(timeout=30000)
                    t_box = _input_after(page, "Time [s]")
                    t_box.fill("1.0")
                    t_box.press("Enter")
                    page.wait_for_timeout(1500)
                    a = _shot3d(page)
                    t_box.fill(f"{rec.ticks * 0.005 + 3:.1f}")
                    t_box.press("Enter")
                    page.wait_for_timeout(1500)
                    c = _shot3d(page)
                    assert np.mean(np.any(a != c, axis=-1)) > 0.001  # the view changed: the robot moved
                    b.close()
                except Exception as e:
                    raise AssertionError(f"{e}\n{_state_of(page, dash)}") from e


def _state_of(page, dash) -> str:
    """What the page showed and how the dashboard process was, for a failure's message."""
    try:
        text = page.evaluate("document.body.innerText")[:600]
    except Exception as e:  # the page itself gone
        text = f"(no page text: {e})"
    alive = "running" if dash.poll() is None else f"exited with code {dash.returncode}"
    err = ""
    if dash.poll() is not None and dash.stderr is not None:
        err = dash.stderr.read().decode(errors="replace")[-1500:]
    return f"dashboard {alive}; page text: {text!r}; dashboard stderr: {err!r}"


def _shot3d(page) -> np.ndarray:
    """A screenshot of the 3D view (the largest canvas; it animates, so clip the page)."""
    box = page.evaluate(
        """() => { let best = null, area = 0;
                   for (const c of document.querySelectorAll('canvas')) {
                     const r = c.getBoundingClientRect();
                     if (r.width * r.height > area) { area = r.width * r.height;
                       best = {x: r.x, y: r.y, width: r.width, height: r.height}; } }
                   return best; }"""
    )
    return _decode_png(page.screenshot(clip=box, animations="disabled"))


def _input_after(page, label):
    return page.locator(f"label:has-text('{label}')").first.locator("xpath=following::input[not(@type='hidden')][1]")


def _decode_png(data: bytes) -> np.ndarray:
    import io

    import matplotlib.image as mpimg

    return mpimg.imread(io.BytesIO(data), format="png")


def test_tick_health_turns_red_when_the_tick_degrades():
    from wire_samples import sample

    from dashboard.state import TickHealth

    def st(ticks: int, late: int, without: int, mode: str = "realtime"):
        m = sample(wire.SimStatus)
        m.ticks_total, m.late_commands, m.ticks_without_command, m.mode, m.dt = ticks, late, without, mode, 0.005
        return m

    h = TickHealth(window_s=5.0)
    assert "waiting" in h.summary()[0]
    for i in range(11):  # 2 s at 200 Hz, nothing late
        h.update(st(40 * i, 0, 0), 0.2 * i)
    text, bad = h.summary()
    assert not bad and "200 Hz" in text and "late 0.00 %" in text
    h.update(st(40 * 11, 3, 0), 2.2)  # 3 late ticks in 2.2 s: 0.7 %
    assert h.summary()[1] is True
    h2 = TickHealth()
    for i in range(11):  # ticking at 150 Hz: too slow
        h2.update(st(30 * i, 0, 0), 0.2 * i)
    assert h2.summary()[1] is True
    h3 = TickHealth()
    for i in range(11):
        h3.update(st(40 * i, 0, i // 5), 0.2 * i)  # a tick ran without a command
    assert h3.summary()[1] is True
    h4 = TickHealth()
    for i in range(11):
        h4.update(st(100 * i, 0, 0, "lockstep"), 0.2 * i)
    assert h4.summary() == ("tick: lockstep, 500 ticks/s", False)
    # the emulator's own timing: jitter and latency p99 over the window
    from liptrack.maths import timing_hist

    def timed(i: int, lag_s: float) -> wire.SimStatus:
        m = st(40 * i, 0, 0)
        lag, lat = timing_hist.TimingHist(), timing_hist.TimingHist()
        for _ in range(40 * i):
            lag.add(lag_s)
            lat.add(0.00157)  # the bin 1.55-1.6 ms
        m.publish_lag_hist, m.command_latency_hist = lag.snapshot(), lat.snapshot()
        return m

    h5, h6 = TickHealth(), TickHealth()
    for i in range(11):
        h5.update(timed(i, 0.00003), 0.2 * i)  # on time
        h6.update(timed(i, 0.0008), 0.2 * i)  # every tick 0.8 ms late
    text, bad = h5.summary()
    assert not bad and "jitter p99 0.05 ms" in text and "latency p99 1.6 ms" in text, text
    text, bad = h6.summary()
    assert bad and "jitter p99 0.85 ms" in text, text
