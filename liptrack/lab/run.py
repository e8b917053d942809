"""``liptrack run``: one headless scenario, emulator and controller as separate
processes talking over Zenoh in lockstep, judged from the emulator's ground truth.

The controller never sees the truth; this supervisor does, to say whether the
robot fell and how far it went.
"""

from __future__ import annotations

import math
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from liptrack import wire
from liptrack.config import NetworkConfig
from liptrack.lab.truth_figures import tracking_figures
from liptrack.maths.rotations import quat_to_matrix, yaw_of

SCENARIOS = ("stand", "walk", "turn", "pavement")
FALL_HEIGHT_M = 0.55
"""The robot has fallen when its pelvis is below this height above the start..."""
FALL_TILT_RAD = math.radians(45)
"""...or tilted more than this."""


@dataclass
class RunOptions:
    scenario: str = "walk"
    stabilizer: bool = True
    terrain: str = "flat"
    pushes: list[tuple[float, tuple[float, float, float], float]] = field(default_factory=list)
    """(robot time s, force N, duration s): robot time counts from the walk's start."""
    seed: int = 0
    plant: str | None = None
    """``realistic`` or ``ideal``; None = the config's ``sim.plant`` (realistic by default)."""
    duration: float | None = None
    """Robot seconds from the pattern's start (default: the pattern plus 2 s)."""
    record: str | None = None
    mode: str = "lockstep"
    robot: str | None = None
    endpoint: str | None = None
    config: str | None = None
    overrides: dict[str, float] = field(default_factory=dict)
    gains: dict[str, Any] = field(default_factory=dict)
    """Parameter set sent to the controller before the start."""
    noise: float | None = None
    param_changes: list[tuple[float, dict[str, Any]]] = field(default_factory=list)
    """(robot s after the pattern starts, parameter set) applied during the run."""
    keep_data: bool = False
    """Return the received truth, telemetry and events in ``RunResult.data``."""
    timeout_s: float = 600.0
    quiet: bool = True
    progress: Any = None
    """Callable(fraction 0..1) for progress bars."""
    stop: threading.Event | None = None
    """Set it to abandon the run: the services are stopped, the result says so."""


@dataclass
class RunResult:
    """A run's figures. Everything but the ``est_`` figures, ``compute_*`` and the
    tick counts comes from the emulator's ground truth (see
    :mod:`liptrack.lab.truth_figures`)."""

    scenario: str
    stabilizer: bool
    terrain: str
    seed: int
    plant: str
    fell: bool
    fall_time_s: float | None
    steps_completed: int
    distance_m: float
    yaw_deg: float
    com_rms_m: float | None
    """Truth CoM against the pattern's CoM, world frame, m."""
    zmp_rms_m: float | None
    """Truth centre of pressure against the pattern's ZMP, m."""
    zmp_mod_rms_m: float | None
    """Truth centre of pressure against the controller's p^d*, m."""
    foot_err_max_m: float | None
    """Worst landed sole (truth) against its footstep, m."""
    com_max_m: float | None
    start_offset_m: float | None
    """Truth feet against the first pattern's feet at its start, m."""
    est_com_rms_m: float | None
    """The controller's own CoM estimate against its reference (its ground frame), m."""
    est_zmp_rms_m: float | None
    """The controller's measured ZMP against its reference (its ground frame), m."""
    physics_errors: int
    """Times the physics diverged during the run (then ok is False)."""
    ticks: int
    late_ticks: int
    wall_s: float
    realtime_factor: float
    zmp_mod_rms_double_m: float | None = None
    """``zmp_mod_rms_m`` over the double-support ticks, m."""
    zmp_mod_rms_single_m: float | None = None
    """``zmp_mod_rms_m`` over the single-support ticks, m."""
    zmp_mod_model_tp_m: float | None = None
    """What eq. (22)'s model (a lag of the paper's T_p = 50 ms) would score as
    ``zmp_mod_rms_m`` on the same p^d*, m (a model figure, not a measurement)."""
    compute_p50_ms: float | None = None
    compute_p99_ms: float | None = None
    sensor_gaps: int = 0
    """Sensor ticks the controller never received (its count). Lockstep answers
    each with the next tick's reference, so a run with any is not the
    uninterrupted run its seed repeats: rerun it if it has to be reproduced."""
    record: str | None = None
    ok: bool = True
    error: str | None = None
    data: dict[str, Any] | None = None

    def as_dict(self) -> dict[str, Any]:
        d = dict(self.__dict__)
        d.pop("data", None)
        return d


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _spawn(args: list[str], quiet: bool) -> subprocess.Popen:
    """Start a service (``python -m ...``) that stops when this process dies."""
    env = dict(os.environ)
    env.setdefault("PYTHONUNBUFFERED", "1")
    env["LIPTRACK_PARENT_PID"] = str(os.getpid())  # see liptrack.cliargs.PARENT_ENV
    return subprocess.Popen(
        [sys.executable, "-m", *args],
        stdout=subprocess.DEVNULL if quiet else None,
        stderr=subprocess.PIPE if quiet else None,
        env=env,
        start_new_session=True,
    )


def spawn_meeting_sim(
    session: Any, args: list[str], quiet: bool, keys: wire.Keys, timeout: float = 60.0
) -> subprocess.Popen:
    """Start the emulator first and wait until it is up: it owns the meeting
    endpoint, so the controller links to it directly, one hop each way (the
    realtime tools: ``liptrack up``, bench, soak; and every lockstep run,
    :func:`run_scenario`).

    ``session``: the tool's own session, opened with ``listen=False`` (it
    connects, with retry, once the emulator listens). The services started
    afterwards connect to the emulator. Through a separate router process
    each sensor message and each command took a hop more, and in real time
    that hop needed a core while the two tick threads held both: measured
    with ``liptrack up --autostart walk``, 30 s, alternating runs on the
    2-core VM, late commands 219-868 through the router, 73-197 with the
    emulator as the meeting point (three pairs; the VM's own slowdowns varied
    more than that between other pairs)."""
    p = _spawn(args, quiet)
    try:
        _wait_keys(session, {keys.alive_sim}, [p], timeout, keys)
    except RuntimeError:
        stop_procs([p])
        raise
    return p


def stop_procs(procs: list[subprocess.Popen], timeout: float = 3.0) -> None:
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
    t_end = time.monotonic() + timeout
    for p in procs:
        try:
            p.wait(timeout=max(0.1, t_end - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def run_scenario(opts: RunOptions) -> RunResult:
    """Run one scenario; returns the figures (never raises for a fall)."""
    import zenoh

    from liptrack.net import open_session

    if opts.scenario not in SCENARIOS:
        raise ValueError(f"unknown scenario {opts.scenario!r}; one of {', '.join(SCENARIOS)}")
    robot = opts.robot or f"run{os.getpid()}x{int(time.time() * 1000) % 100000}"
    endpoint = opts.endpoint or f"tcp/127.0.0.1:{free_port()}"
    keys = wire.Keys(robot)
    common = ["--robot", robot, "--endpoint", endpoint, "-q"]
    if opts.config:
        common += ["--config", opts.config]
    sim_args = ["simrobot", *common, "--mode", opts.mode, "--terrain", opts.terrain, "--seed", str(opts.seed)]
    if opts.plant is not None:
        sim_args += ["--plant", opts.plant]
    if opts.noise is not None:
        sim_args += ["--noise", str(opts.noise)]
    ctrl_args = ["controller", *common, "--mode", opts.mode, "--stabilizer", "on" if opts.stabilizer else "off"]
    procs: list[subprocess.Popen] = []
    rec = None
    ctrl_p = None
    t_wall0 = time.monotonic()
    net = NetworkConfig(robot=robot, endpoint=endpoint)
    state: dict[str, Any] = {
        "truth": [],
        "truth_full": [],
        "tele": [],
        "events": [],
        "fall": None,
        "t0_tick": None,
        "truth_raw": [],
        "tele_raw": [],
        "patterns": [],
        "plant": opts.plant,
    }
    keep = opts.keep_data
    lock = threading.Lock()
    result_err = None
    try:
        # the emulator owns the meeting point (as in the realtime tools): the
        # controller links to it directly, and this process only connects.
        # Through this process as the router, each sensor message and command
        # took a hop more, and this process's CPU (at most about 10 % of
        # lockstep's speed on the 2-core VM, within its noise: README)
        with open_session(net, listen=False) as session:
            sim_p = spawn_meeting_sim(session, sim_args, opts.quiet, keys)
            procs.append(sim_p)
            if opts.record:
                # the recorder before the controller: the emulator republishes
                # tick 0 until the first command, so the session holds every tick
                from liptrack.session.recorder_proc import spawn_recorder

                rec = spawn_recorder(robot, endpoint, opts.record, opts.quiet, opts.config)
                procs.append(rec)
                _wait_keys(session, {keys.alive_recorder}, procs, 60.0)
            ctrl_p = _spawn(ctrl_args, opts.quiet)
            procs.append(ctrl_p)

            # callbacks only store the bytes: this process shares the cores with
            # the services, so decoding waits until it is needed
            def on_truth(sample: zenoh.Sample) -> None:
                b = sample.payload.to_bytes()
                with lock:
                    state["truth_raw"].append(b)

            def on_tele(sample: zenoh.Sample) -> None:
                b = sample.payload.to_bytes()
                with lock:
                    state["tele_raw"].append(b)

            def on_event(sample: zenoh.Sample) -> None:
                try:
                    m = wire.decode(sample.payload.to_bytes(), wire.Event)
                except wire.WireError:
                    return
                with lock:
                    state["events"].append(m)

            def on_pattern(sample: zenoh.Sample) -> None:
                try:
                    m = wire.decode(sample.payload.to_bytes(), wire.PatternInfo)
                except wire.WireError:
                    return
                with lock:
                    state["patterns"].append(m)

            def on_sim_event(sample: zenoh.Sample) -> None:
                try:
                    m = wire.decode(sample.payload.to_bytes(), wire.Event)
                except wire.WireError:
                    return
                with lock:
                    state["sim_events"].append(m)

            state["sim_events"] = []
            subs = [
                session.declare_subscriber(keys.truth, on_truth),
                session.declare_subscriber(keys.telemetry, on_tele),
                session.declare_subscriber(keys.events, on_event),
                session.declare_subscriber(keys.pattern, on_pattern),
                session.declare_subscriber(keys.sim_events, on_sim_event),
            ]
            _wait_alive(session, keys, procs, timeout=60.0, recorder=rec is not None)
            st = _query(session, keys.sim_control, wire.SimControlRequest(op="status"), wire.SimControlReply)
            if st.status is not None:
                state["plant"] = st.status.plant
            if opts.gains:
                _query_json(session, keys.params, opts.gains)
            reply = _query(
                session,
                keys.ctrl_control,
                wire.CtrlControlRequest(op="start", pattern=opts.scenario, overrides=opts.overrides or None),
                wire.CtrlControlReply,
            )
            if not reply.ok:
                raise RuntimeError(f"controller refused the start: {reply.error}")
            # wait for the walk to begin, then schedule pushes relative to it
            pat_start_tick = None
            pat_duration = None
            deadline = time.monotonic() + opts.timeout_s
            pushes_sent = False
            changes = sorted(opts.param_changes, key=lambda c: c[0])
            end_tick = None
            last_frac = 0.0
            while time.monotonic() < deadline:
                time.sleep(0.02)
                if opts.stop is not None and opts.stop.is_set():
                    raise RuntimeError("stopped")
                for p in procs:
                    if p.poll() is not None and p is not rec:
                        err = p.stderr.read().decode(errors="replace")[-2000:] if p.stderr else ""
                        raise RuntimeError(f"{p.args[2]} exited with code {p.returncode}: {err}")
                with lock:
                    evs = list(state["events"])
                    raw_last = state["truth_raw"][-1] if state["truth_raw"] else None
                truth_last = None
                if raw_last is not None:
                    try:
                        m_ = wire.decode(raw_last, wire.Truth)
                        truth_last = (m_.tick, m_.base_pos, m_.base_quat)
                    except wire.WireError:
                        pass
                if pat_start_tick is None:
                    for e in evs:
                        if e.kind == "pattern_start":
                            pat_start_tick = e.tick
                            pat_duration = float(e.data.get("duration_s", 0.0))
                    if pat_start_tick is not None:
                        state["wall_start"] = time.monotonic()
                        dur = opts.duration if opts.duration is not None else pat_duration + 2.0
                        end_tick = pat_start_tick + int(round(dur / 0.005))
                        state["t0_tick"] = pat_start_tick
                if pat_start_tick is not None and not pushes_sent:
                    for at, f, d in opts.pushes:
                        _query(
                            session,
                            keys.sim_control,
                            wire.SimControlRequest(
                                op="push", force=list(f), duration_s=d, at_s=(pat_start_tick * 0.005) + at
                            ),
                            wire.SimControlReply,
                        )
                    pushes_sent = True
                while (
                    changes
                    and pat_start_tick is not None
                    and truth_last is not None
                    and truth_last[0] >= pat_start_tick + int(round(changes[0][0] / 0.005))
                ):
                    _query_json(session, keys.params, changes.pop(0)[1])
                with lock:
                    diverged = [e for e in state["sim_events"] if e.kind == "physics_error"]
                if diverged:
                    raise RuntimeError(f"the physics diverged: {diverged[0].message}")
                if truth_last is not None and state["fall"] is None and _fallen(truth_last):
                    state["fall"] = _first_fall(state, lock)
                if truth_last is not None and end_tick is not None:
                    if opts.progress is not None:
                        frac = min(1.0, max(0.0, (truth_last[0] - pat_start_tick) / max(1, end_tick - pat_start_tick)))
                        if frac - last_frac > 0.01:
                            opts.progress(frac)
                            last_frac = frac
                    if truth_last[0] >= end_tick:
                        state["wall_end"] = time.monotonic()
                        break
                    if state["fall"] is not None and truth_last[0] > state["fall"] + 200:
                        break  # 1 s after the fall: enough
            else:
                result_err = "timeout"
            # freeze the lockstep loop (no more commands, no more ticks), let the
            # last messages arrive, so this summary and the recording agree
            stop_procs([ctrl_p])
            time.sleep(0.3)
            if keep:
                try:  # the emulator's counters, once nothing more can change them
                    st = _query(session, keys.sim_control, wire.SimControlRequest(op="status"), wire.SimControlReply)
                    state["sim_status"] = st.status
                except RuntimeError:
                    pass
            for s_ in subs:
                s_.undeclare()
    except Exception as e:
        result_err = str(e)
    finally:
        # the recorder last: it drains and finishes its file
        stop_procs([p for p in procs if p is not rec])
        if rec is not None:
            stop_procs([rec], timeout=10.0)
    wall = time.monotonic() - t_wall0
    _decode_all(state, keep)
    res = _summarize(opts, state, wall, result_err, opts.record if rec is not None else None)
    if opts.keep_data:
        res.data = {
            "truth": state["truth_full"],
            "tele": state["tele"],
            "events": state["events"],
            "patterns": state["patterns"],
            "t0_tick": state["t0_tick"],
            "sim_status": state.get("sim_status"),
        }
    return res


def _decode_all(state: dict[str, Any], keep: bool) -> None:
    for b in state["truth_raw"]:
        try:
            m = wire.decode(b, wire.Truth)
        except wire.WireError:
            continue
        state["truth"].append((m.tick, m.base_pos, m.base_quat))
        state["truth_full"].append(m)
    for b in state["tele_raw"]:
        try:
            state["tele"].append(wire.decode(b, wire.Telemetry))
        except wire.WireError:
            continue
    state["truth_raw"] = state["tele_raw"] = []


def _first_fall(state: dict[str, Any], lock: threading.Lock) -> int:
    """Tick of the first truth sample showing a fall (searching back a little)."""
    with lock:
        recent = list(state["truth_raw"][-400:])
    for b in recent:
        try:
            m = wire.decode(b, wire.Truth)
        except wire.WireError:
            continue
        if _fallen((m.tick, m.base_pos, m.base_quat)):
            return m.tick
    m = wire.decode(recent[-1], wire.Truth)
    return m.tick


def _fallen(truth: tuple[int, list[float], list[float]]) -> bool:
    _, pos, quat = truth
    R = quat_to_matrix(quat)
    tilt = math.acos(max(-1.0, min(1.0, R[2, 2])))
    return pos[2] < FALL_HEIGHT_M or tilt > FALL_TILT_RAD


def _summarize(opts: RunOptions, state: dict[str, Any], wall: float, err: str | None, record: str | None) -> RunResult:
    truth = state["truth"]
    tele = state["tele"]
    t0 = state["t0_tick"]
    fall_tick = state["fall"]
    if truth:
        start = next((x for x in truth if t0 is None or x[0] >= t0), truth[0])
        end = truth[-1] if fall_tick is None else next(x for x in truth if x[0] >= fall_tick)
        p0, p1 = np.array(start[1]), np.array(end[1])
        yaw0 = yaw_of(quat_to_matrix(start[2]))
        heading = np.array([math.cos(yaw0), math.sin(yaw0)])
        distance = float((p1[:2] - p0[:2]) @ heading)
        yaw_deg = math.degrees(yaw_of(quat_to_matrix(truth[-1][2])) - yaw0)
        yaw_deg = (yaw_deg + 180.0) % 360.0 - 180.0
        ticks = truth[-1][0] - (t0 or 0)
    else:
        distance, yaw_deg, ticks = 0.0, 0.0, 0
    walking = [m for m in tele if m.state == "walking" and (fall_tick is None or m.tick < fall_tick)]
    figs = tracking_figures(state["truth_full"], tele, state["patterns"], until_tick=fall_tick)
    physics_errors = 0
    if state["truth_full"]:
        physics_errors = state["truth_full"][-1].physics_errors - state["truth_full"][0].physics_errors
    physics_errors = max(physics_errors, len([e for e in state.get("sim_events", []) if e.kind == "physics_error"]))
    if physics_errors and err is None:
        err = "the physics diverged (MuJoCo reset the state): the run is not valid"
    if err is None and t0 is not None and not state["patterns"]:
        err = "the controller did not announce its pattern (ctrl/pattern): no truth figures"
    comp = [m.compute_s for m in tele]
    steps = 0
    for m in state["events"]:
        if m.kind == "pattern_end":
            steps = max(steps, int(m.data.get("steps", 0)))
    if steps == 0 and walking:
        # fell during the pattern: count the landings that happened before
        steps = _steps_from_tele(walking)
    late = tele[-1].late_ticks if tele else 0
    gaps = tele[-1].sensor_gaps if tele else 0
    robot_s = ticks * 0.005
    w0, w1 = state.get("wall_start"), state.get("wall_end")
    loop_wall = (w1 - w0) if (w0 is not None and w1 is not None) else wall
    return RunResult(
        scenario=opts.scenario,
        stabilizer=opts.stabilizer,
        terrain=opts.terrain,
        seed=opts.seed,
        plant=str(state.get("plant") or "unknown"),
        fell=fall_tick is not None,
        fall_time_s=None if fall_tick is None else (fall_tick - (t0 or 0)) * 0.005,
        steps_completed=steps,
        distance_m=distance,
        yaw_deg=yaw_deg,
        com_rms_m=figs["com_rms_m"],
        zmp_rms_m=figs["zmp_rms_m"],
        zmp_mod_rms_m=figs["zmp_mod_rms_m"],
        foot_err_max_m=figs["foot_err_max_m"],
        com_max_m=figs["com_max_m"],
        start_offset_m=figs["start_offset_m"],
        est_com_rms_m=figs["est_com_rms_m"],
        est_zmp_rms_m=figs["est_zmp_rms_m"],
        zmp_mod_rms_double_m=figs["zmp_mod_rms_double_m"],
        zmp_mod_rms_single_m=figs["zmp_mod_rms_single_m"],
        zmp_mod_model_tp_m=figs["zmp_mod_model_tp_m"],
        physics_errors=int(physics_errors),
        ticks=int(ticks),
        late_ticks=int(late),
        wall_s=wall,
        realtime_factor=robot_s / loop_wall if loop_wall > 0 else 0.0,
        compute_p50_ms=float(np.percentile(comp, 50) * 1e3) if comp else None,
        compute_p99_ms=float(np.percentile(comp, 99) * 1e3) if comp else None,
        sensor_gaps=int(gaps),
        record=record,
        ok=err is None,
        error=err,
    )


def _steps_from_tele(walking: list[wire.Telemetry]) -> int:
    n = 0
    prev = None
    for m in walking:
        if prev is not None and prev != "double" and m.support == "double":
            n += 1
        prev = m.support
    return n


def _wait_alive(
    session: Any, keys: wire.Keys, procs: list[subprocess.Popen], timeout: float, recorder: bool = False
) -> None:
    need = {keys.alive_sim, keys.alive_ctrl} | ({keys.alive_recorder} if recorder else set())
    _wait_keys(session, need, procs, timeout, keys)


def _wait_keys(
    session: Any, need: set[str], procs: list[subprocess.Popen], timeout: float, keys: wire.Keys | None = None
) -> None:
    t_end = time.monotonic() + timeout
    if keys is None:
        keys = wire.Keys(next(iter(need)).split("/")[1])
    while time.monotonic() < t_end:
        got = set()
        for r in session.liveliness().get(keys.alive_all, timeout=1.0):
            if r.ok is not None:
                got.add(str(r.ok.key_expr))
        if need <= got:
            return
        for p in procs:
            if p.poll() is not None:
                err = p.stderr.read().decode(errors="replace")[-2000:] if p.stderr else ""
                raise RuntimeError(f"{p.args[2]} exited with code {p.returncode} at start: {err}")
        time.sleep(0.1)
    raise RuntimeError(f"services did not come up within {timeout:.0f} s")


def _query(session: Any, key: str, req: Any, reply_type: type, timeout: float = 10.0) -> Any:
    for r in session.get(key, payload=wire.encode(req), timeout=timeout):
        if r.ok is not None:
            return wire.decode(r.ok.payload.to_bytes(), reply_type)
    raise RuntimeError(f"no reply from {key}")


def _query_json(session: Any, key: str, obj: Any, timeout: float = 10.0) -> dict[str, Any]:
    import msgspec

    for r in session.get(key, payload=msgspec.json.encode(obj), timeout=timeout):
        if r.ok is not None:
            out = msgspec.json.decode(r.ok.payload.to_bytes())
            if isinstance(out, dict) and out.get("ok") is False:
                raise RuntimeError(f"{key}: {out.get('error')}")
            return out
    raise RuntimeError(f"no reply from {key}")


def default_record_path(folder: str = "sessions") -> Path:
    Path(folder).mkdir(parents=True, exist_ok=True)
    return Path(folder) / time.strftime("%Y%m%d-%H%M%S.mcap")
