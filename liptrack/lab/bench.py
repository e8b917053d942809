"""``liptrack bench``: the measurements, side by side in one run (issue 8).

Figures (name, value, unit):

* controller compute per tick, p50/p99, split by layer (estimation, kinematics,
  CoM/ZMP layer, posture/force layer, IK), replaying recorded inputs;
* emulator cost per tick (physics, sensors, truth) and MuJoCo stepping alone;
* the closed loop in lockstep over Zenoh: ticks per second, realtime factor, and
  its ratio to MuJoCo stepping alone;
* realtime: tick period jitter and sensor-to-command latency at a subscriber,
  and as the emulator itself measured them (``emu_publish_lag``: its sensors
  published after each tick's deadline; ``emu_command_latency``: sensors out to
  command in), late ticks, over a configurable time; then the same with the
  recorder and the dashboard running.

Benchmarks never fail on timing; they report.
"""

from __future__ import annotations

import gc
import tempfile
import threading
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from liptrack import wire
from liptrack.config import Config
from liptrack.hoststats import HostMeter
from liptrack.maths import timing_hist
from liptrack.realtime import io_priority, io_threads

LAYERS = ("t_estimation", "t_kinematics", "t_com_zmp", "t_posture_force", "t_ik", "t_total")


def _pct(a: list[float] | np.ndarray, q: float) -> float:
    return float(np.percentile(np.asarray(a), q)) if len(a) else float("nan")


def controller_compute(seconds: float = 10.0) -> dict[str, Any]:
    """Compute per tick by layer: record a closed loop in-process, replay its inputs."""
    from controller.daemon import Core
    from simrobot.emulator import Emulator

    cfg = Config()
    cfg = replace(cfg, controller=replace(cfg.controller, autostart="walk"))
    core = Core(cfg)
    emu = Emulator(cfg.sim)
    rec = []
    walk_tick = None
    n_walk = int(seconds / 0.005)
    # until it has walked for ``seconds``: the walk starts once its pattern is
    # loaded or generated in the background, which takes a while on a busy machine
    for _ in range(int((seconds + 120.0) / 0.005)):
        s = emu.sensors()
        core.last_tick = s.tick
        emu.set_command(core.step(s))
        emu.step()
        rec.append(s)
        if walk_tick is None and core.state == "walking":
            walk_tick = s.tick
        if walk_tick is not None and s.tick - walk_tick >= n_walk:
            break
    if walk_tick is None:
        raise RuntimeError(f"controller compute: the walk did not start (state {core.state}: {core.reason})")
    # replay the same inputs; the same pattern starts at the same tick (the
    # daemon loads patterns in the background, so its start time varies)
    core2 = Core(replace(cfg, controller=replace(cfg.controller, autostart="")), core.kin)
    times: dict[str, list[float]] = {k: [] for k in LAYERS}
    step_times = []
    command_times = []
    gc.collect()
    for s in rec:
        if walk_tick is not None and s.tick == walk_tick - 1 and core.pattern is not None:
            core2.queued = ("file", core.pattern)
        core2.last_tick = s.tick
        t0 = time.perf_counter()
        core2.step_command(s)
        t1 = time.perf_counter()
        core2.finish_step()
        step_times.append(time.perf_counter() - t0)
        if core2.state == "walking":
            command_times.append(t1 - t0)
            for k in LAYERS:
                times[k].append(core2.stab.log[k])
    out: dict[str, Any] = {"ticks": len(rec), "walking_ticks": len(times["t_total"]), "budget_ms": 5.0}
    for k in LAYERS:
        name = k[2:]
        out[f"{name}_p50_ms"] = _pct(times[k], 50) * 1e3
        out[f"{name}_p99_ms"] = _pct(times[k], 99) * 1e3
    out["step_p50_ms"] = _pct(step_times, 50) * 1e3
    out["step_p99_ms"] = _pct(step_times, 99) * 1e3
    # the command's part (sensors in -> joint references out), while walking;
    # the tick's remainder (log, fall check) runs after the command is sent
    out["command_p50_ms"] = _pct(command_times, 50) * 1e3
    out["command_p99_ms"] = _pct(command_times, 99) * 1e3
    out["p99_fraction_of_budget"] = out["step_p99_ms"] / 5.0
    return out


def emulator_cost(ticks: int = 2000) -> dict[str, Any]:
    from liptrack.config import SimConfig
    from simrobot.emulator import Emulator

    emu = Emulator(SimConfig())
    q0 = np.array(emu.sensors().q)
    phys, sens, truth = [], [], []
    for _ in range(ticks):
        emu.set_command(q0)
        t0 = time.perf_counter()
        emu.step()
        t1 = time.perf_counter()
        wire.encode(emu.sensors())
        t2 = time.perf_counter()
        wire.encode(emu.truth())
        t3 = time.perf_counter()
        phys.append(t1 - t0)
        sens.append(t2 - t1)
        truth.append(t3 - t2)
    m, d = emu.model, emu.data
    t0 = time.perf_counter()
    for _ in range(ticks * emu.substeps):
        mujoco.mj_step(m, d)
    alone = (time.perf_counter() - t0) / ticks
    return {
        "physics_per_tick_p50_ms": _pct(phys, 50) * 1e3,
        "sensors_encode_p50_ms": _pct(sens, 50) * 1e3,
        "truth_encode_p50_ms": _pct(truth, 50) * 1e3,
        "emulator_tick_p50_ms": (_pct(phys, 50) + _pct(sens, 50) + _pct(truth, 50)) * 1e3,
        "mujoco_alone_per_tick_ms": alone * 1e3,
        "substeps": emu.substeps,
        "mujoco_alone_ticks_per_s": 1.0 / alone,
        "mujoco_alone_realtime_factor": 0.005 / alone,
    }


def lockstep_loop(steps: int = 4, record: bool = False) -> dict[str, Any]:
    """A walk in lockstep (emulator and controller processes), optionally with
    the recorder writing the session to a temporary MCAP file."""
    from liptrack.lab.run import RunOptions, run_scenario

    with tempfile.TemporaryDirectory() as tmp:
        rec = str(Path(tmp) / "bench.mcap") if record else None
        r = run_scenario(RunOptions(scenario="walk", overrides={"steps": steps}, record=rec))
    loop_ticks_per_s = r.realtime_factor / 0.005
    return {
        "ticks": r.ticks,
        "ticks_per_s": loop_ticks_per_s,
        "realtime_factor": r.realtime_factor,
        "fell": r.fell,
        "ok": r.ok,
        "error": r.error,
        "controller_compute_p50_ms": r.compute_p50_ms,
        "controller_compute_p99_ms": r.compute_p99_ms,
        "recorder": record,
    }


CHROMIUM = "/usr/bin/chromium"


def browser_available() -> str | None:
    """None if a headless browser can be opened on the dashboard, else why not."""
    import os

    if not os.path.exists(CHROMIUM):
        return f"no browser at {CHROMIUM} (Debian's chromium)"
    try:
        import playwright  # noqa: F401
    except ImportError:
        return "playwright is not installed"
    return None


_BROWSER_SCRIPT = """
import sys, time
from playwright.sync_api import sync_playwright
with sync_playwright() as pw:
    b = pw.chromium.launch(executable_path=sys.argv[1], headless=True,
        args=["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update"])
    page = b.new_page()
    page.goto(sys.argv[2], timeout=60_000)
    print("ready", flush=True)
    sys.stdin.read()  # until the bench closes the pipe
    b.close()
"""


class _Browser:
    """Headless Chromium showing the dashboard while a realtime run is measured.

    Driven from its own process: Playwright's driver thread, at normal
    priority beside Chromium, held the GIL the observer's callbacks wait for,
    so in the bench's own process it would have measured its own delays."""

    def __init__(self, url: str) -> None:
        import subprocess
        import sys

        self._p = subprocess.Popen(
            [sys.executable, "-c", _BROWSER_SCRIPT, CHROMIUM, url],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        line = self._p.stdout.readline() if self._p.stdout else ""
        if line.strip() != "ready":
            err = self._p.stderr.read()[-2000:] if self._p.stderr else ""
            self.close()
            raise RuntimeError(f"the headless browser did not open the dashboard: {err}")

    def close(self) -> None:
        try:
            if self._p.stdin:
                self._p.stdin.close()
            self._p.wait(timeout=30)
        except Exception:
            self._p.kill()
            self._p.wait()


def realtime_run(
    seconds: float = 10.0, with_recorder: bool = False, with_dashboard: bool = False, with_browser: bool = False
) -> dict[str, Any]:
    """Sim and controller in realtime; a subscriber measures period jitter and
    sensor-to-command latency; the emulator counts the ticks that ran without a
    command. ``with_browser`` opens the dashboard in headless Chromium."""
    from liptrack.lab.run import _spawn, _wait_keys, free_port, spawn_meeting_sim, stop_procs
    from liptrack.net import open_session

    robot = f"bench{int(time.time() * 1000) % 100000}"
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    keys = wire.Keys(robot)
    common = ["--robot", robot, "--endpoint", endpoint, "-q"]
    procs = []
    browser: _Browser | None = None
    sens_t: dict[int, float] = {}
    cmd_t: dict[int, float] = {}
    lock = threading.Lock()
    tmp = tempfile.mkdtemp(prefix="liptrack-bench-")
    from liptrack.config import NetworkConfig

    net = NetworkConfig(robot=robot, endpoint=endpoint)
    # the emulator owns the meeting endpoint (spawn_meeting_sim); the stamps
    # come through this process's session, which only connects
    with open_session(net, listen=False) as s:

        def stamp(times: dict[int, float], msg_type: Any) -> Any:
            """A callback noting when each tick's first message of ``msg_type`` arrived."""

            def on_sample(sample: Any) -> None:
                now = time.perf_counter()
                try:
                    tick = wire.decode(sample.payload.to_bytes(), msg_type).tick
                except wire.WireError:
                    return
                with lock:
                    times.setdefault(tick, now)

            return on_sample

        subs = [
            s.declare_subscriber(keys.sensors, stamp(sens_t, wire.Sensors)),
            s.declare_subscriber(keys.command, stamp(cmd_t, wire.Command)),
        ]
        try:
            procs.append(spawn_meeting_sim(s, ["simrobot", *common, "--mode", "realtime"], True, keys))
            if with_recorder:
                from liptrack.session.recorder_proc import spawn_recorder

                procs.append(spawn_recorder(robot, endpoint, str(Path(tmp) / "bench.mcap")))
            procs.append(_spawn(["controller", *common, "--mode", "realtime"], True))
            port = free_port()
            if with_dashboard:
                procs.append(_spawn(["dashboard", *common, "--port", str(port)], True))
            _wait_keys(s, {keys.alive_sim, keys.alive_ctrl}, procs, 60.0, keys)
            if with_dashboard:
                _wait_keys(s, {keys.alive_dashboard}, procs, 60.0, keys)
            if with_browser:
                browser = _Browser(f"http://127.0.0.1:{port}")
            time.sleep(3.0)  # calibration and ramp
            # the observer is an instrument: at SCHED_OTHER beside a browser it
            # measured its own delays (jitter p99 16 ms where the emulator's
            # own publish lag was under 1 ms); its Zenoh and callback threads
            # get the services' I/O priority (where permitted), as the soak's
            io_threads(io_priority(Config().sim.rt_priority))
            with lock:
                sens_t.clear()
                cmd_t.clear()
            st0 = _sim_status(s, keys)
            time.sleep(seconds)
            st1 = _sim_status(s, keys)
        finally:
            if browser is not None:
                browser.close()
            for sub in subs:
                sub.undeclare()
            stop_procs(procs)
    ticks = sorted(sens_t)
    arr = np.array([sens_t[k] for k in ticks])
    period = np.diff(arr) * 1e3 if len(arr) > 1 else np.array([])
    lat = np.array([(cmd_t[k] - sens_t[k]) * 1e3 for k in ticks if k in cmd_t])
    late = (st1.late_commands - st0.late_commands) if (st0 and st1) else None
    n_ticks = (st1.ticks_total - st0.ticks_total) if (st0 and st1) else len(ticks)
    return {
        "seconds": seconds,
        "ticks": int(n_ticks),
        "period_p50_ms": _pct(period, 50),
        "period_p99_ms": _pct(period, 99),
        "jitter_p50_ms": _pct(np.abs(period - 5.0), 50),
        "jitter_p99_ms": _pct(np.abs(period - 5.0), 99),
        "latency_p50_ms": _pct(lat, 50),
        "latency_p99_ms": _pct(lat, 99),
        "late_ticks": late,
        "late_fraction": (late / n_ticks) if late is not None and n_ticks else None,
        "ticks_without_command": _diff(st0, st1, "ticks_without_command"),
        "commands_applied": _diff(st0, st1, "commands_applied"),
        "late_applied": _diff(st0, st1, "late_applied"),
        "sensors_sent": _diff(st0, st1, "sensors_sent"),
        "overruns": _diff(st0, st1, "overruns"),
        **_emulator_timing(st0, st1),
        "recorder": with_recorder,
        "dashboard": with_dashboard,
        "browser": with_browser,
    }


def _emulator_timing(st0: Any, st1: Any) -> dict[str, float | int]:
    """The tick's timing as the emulator measured it over the run: how late
    each tick's sensors were published after its deadline, and how long their
    command took to come back (p50/p99/p99.9, ms, to a bin's upper edge)."""
    out: dict[str, float | int] = {}
    for name, field in (("emu_publish_lag", "publish_lag_hist"), ("emu_command_latency", "command_latency_hist")):
        counts = timing_hist.window(getattr(st0, field, None), getattr(st1, field, None))
        for q, tag in ((50, "p50"), (99, "p99"), (99.9, "p999")):
            out[f"{name}_{tag}_ms"] = timing_hist.percentile_ms(counts, q)
        out[f"{name}_count"] = int(counts.sum()) if counts is not None else 0
    return out


def _diff(a: Any, b: Any, name: str) -> int | None:
    return int(getattr(b, name) - getattr(a, name)) if (a is not None and b is not None) else None


ECHO = """
import sys, zenoh
from liptrack.config import NetworkConfig
from liptrack.net import open_session
robot, endpoint = sys.argv[1], sys.argv[2]
with open_session(NetworkConfig(robot=robot, endpoint=endpoint), listen=False) as s:
    pub = s.declare_publisher(f"liptrack/{robot}/bench/pong", express=True)
    sub = s.declare_subscriber(f"liptrack/{robot}/bench/ping", lambda smp: pub.put(smp.payload.to_bytes()))
    print("ready", flush=True)
    sys.stdin.read()
"""


def zenoh_floor(n: int = 2000) -> dict[str, Any]:
    """The floor under every tick: a Python-to-Python round trip over Zenoh on
    loopback (a process echoing what it gets), p50 and p99."""
    import subprocess
    import sys

    from liptrack.config import NetworkConfig
    from liptrack.lab.run import free_port
    from liptrack.net import open_session

    robot = f"floor{int(time.time() * 1000) % 100000}"
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    got = threading.Event()
    rtt: list[float] = []
    with open_session(NetworkConfig(robot=robot, endpoint=endpoint)) as s:
        echo = subprocess.Popen(
            [sys.executable, "-c", ECHO, robot, endpoint], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
        )
        try:
            assert echo.stdout is not None and echo.stdout.readline().startswith("ready")
            sub = s.declare_subscriber(f"liptrack/{robot}/bench/pong", lambda _smp: got.set())
            pub = s.declare_publisher(f"liptrack/{robot}/bench/ping", express=True)
            payload = b"x" * 1200  # about a Sensors message
            t_end = time.monotonic() + 10.0
            while len(rtt) < 50 and time.monotonic() < t_end:  # until the echo's routes are up
                got.clear()
                pub.put(payload)
                got.wait(0.1)
                if got.is_set():
                    rtt.append(0.0)
            rtt.clear()
            for _ in range(n):
                got.clear()
                t0 = time.perf_counter()
                pub.put(payload)
                if got.wait(0.5):
                    rtt.append(time.perf_counter() - t0)
            sub.undeclare()
        finally:
            if echo.stdin is not None:
                echo.stdin.close()
            echo.wait(timeout=10)
    return {
        "round_trip_p50_ms": _pct(rtt, 50) * 1e3,
        "round_trip_p99_ms": _pct(rtt, 99) * 1e3,
        "round_trips": len(rtt),
    }


def _sim_status(s: Any, keys: wire.Keys) -> wire.SimStatus | None:
    for r in s.get(keys.sim_control, payload=wire.encode(wire.SimControlRequest(op="status")), timeout=5.0):
        if r.ok is not None:
            return wire.decode(r.ok.payload.to_bytes(), wire.SimControlReply).status
    return None


def run_bench(
    seconds: float = 10.0, short: bool = False, progress: Any = None, browser: bool = False
) -> dict[str, Any]:
    def step(name: str, frac: float) -> None:
        if progress:
            progress(name, frac)

    out: dict[str, Any] = {}

    def measure(name: str, fn: Any, *args: Any) -> dict[str, Any]:
        # each figure with the machine's CPU over it (a VM's host may take some)
        with HostMeter() as h:
            r = fn(*args)
        r.update(h.figures())
        out[name] = r
        return r

    step("controller compute", 0.0)
    measure("controller_compute", controller_compute, 2.0 if short else 12.0)
    step("emulator", 0.2)
    mj = measure("emulator", emulator_cost, 300 if short else 2000)["mujoco_alone_ticks_per_s"]
    step("lockstep loop", 0.4)
    r = measure("lockstep", lockstep_loop, 2 if short else 6)
    r["ratio_to_mujoco_alone"] = r["ticks_per_s"] / mj
    step("lockstep loop + recorder", 0.5)
    r = measure("lockstep_with_recorder", lockstep_loop, 2 if short else 6, True)
    r["ratio_to_mujoco_alone"] = r["ticks_per_s"] / mj
    step("realtime", 0.6)
    measure("realtime", realtime_run, 2.0 if short else seconds)
    step("realtime + recorder + dashboard", 0.75)
    measure("realtime_with_recorder_dashboard", realtime_run, 2.0 if short else seconds, True, True)
    if browser:
        why = browser_available()
        if why:
            out["realtime_with_recorder_dashboard_browser"] = {"skipped": why}
        else:
            step("realtime + recorder + dashboard + browser", 0.85)
            measure(
                "realtime_with_recorder_dashboard_browser", realtime_run, 2.0 if short else seconds, True, True, True
            )
    step("zenoh floor", 0.95)
    measure("zenoh_floor", zenoh_floor, 300 if short else 2000)
    step("done", 1.0)
    out["units"] = {
        "*_ms": "milliseconds",
        "*_per_s": "per second",
        "realtime_factor": "robot s / wall s",
        "host_*_frac": "fraction of all CPUs' time over that figure's run (steal: taken by a VM's host)",
    }
    return out
