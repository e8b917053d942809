"""``liptrack soak --minutes M``: the realtime system for a long time, with
periodic walks, pushes and gain changes (issue 10). Reports late ticks per
minute, memory growth of each process, and messages lost at a subscriber.
"""

from __future__ import annotations

import os
import threading
import time
from typing import Any

import msgspec
import numpy as np

from liptrack import wire
from liptrack.config import Config, NetworkConfig
from liptrack.hoststats import cpu_fractions, read_cpu_times
from liptrack.lab.run import _query, _query_json, _spawn, _wait_keys, free_port, spawn_meeting_sim, stop_procs
from liptrack.memstats import rss_kb
from liptrack.net import open_session
from liptrack.realtime import io_priority, io_threads


class _Tick(msgspec.Struct):
    tick: int


def _states(procs: dict[str, Any]) -> str:
    """Each service's state, with the end of its stderr if it has exited."""
    out = []
    for n, p in procs.items():
        if p.poll() is None:
            out.append(f"{n} running")
        else:
            err = p.stderr.read().decode(errors="replace")[-1500:] if p.stderr else ""
            out.append(f"{n} exited with code {p.returncode}: {err}")
    return "; ".join(out)


def soak(minutes: float, progress: Any = None, record: bool = False) -> dict[str, Any]:
    robot = f"soak{os.getpid()}x{int(time.time()) % 100000}"  # unique: several soaks may run at once
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    keys = wire.Keys(robot)
    common = ["--robot", robot, "--endpoint", endpoint, "-q"]
    ticks: list[int] = []
    lock = threading.Lock()
    procs: dict[str, Any] = {}
    samples: list[dict[str, Any]] = []
    actions: list[str] = []
    ctrl_mem: list[dict[str, float]] = []
    fell = 0
    net = NetworkConfig(robot=robot, endpoint=endpoint)
    # the emulator owns the meeting endpoint (spawn_meeting_sim); this
    # process's session only connects, so its callbacks stay off the path
    with open_session(net, listen=False) as s:
        tick_of = msgspec.json.Decoder(_Tick)

        def on_sens(sample: Any) -> None:
            try:
                t = tick_of.decode(sample.payload.to_bytes()).tick  # the tick only: cheap
            except Exception:
                return
            with lock:
                ticks.append(t)

        sub = s.declare_subscriber(keys.sensors, on_sens)
        # this monitor is a subscriber like any other: kept up to speed, so it
        # neither loses messages nor makes the emulator's publisher wait for it
        io_prio = io_priority(Config().controller.rt_priority)
        try:
            procs["sim"] = spawn_meeting_sim(s, ["simrobot", *common, "--mode", "realtime"], True, keys)
            procs["controller"] = _spawn(["controller", *common, "--mode", "realtime"], True)
            if record:
                from liptrack.session.recorder_proc import spawn_recorder

                procs["recorder"] = spawn_recorder(robot, endpoint, f"/tmp/{robot}.mcap")
            _wait_keys(s, {keys.alive_sim, keys.alive_ctrl}, list(procs.values()), 60.0, keys)
            io_threads(io_prio)  # the callback thread exists once a sample has come
            # the first sample once the controller ticks: its tick thread locks
            # its memory (mlockall, where permitted) when it starts, a one-off
            # step in RSS that is not growth
            t_ready = time.monotonic() + 30.0
            while time.monotonic() < t_ready:
                cs = _query(s, keys.ctrl_control, wire.CtrlControlRequest(op="status"), wire.CtrlControlReply)
                if cs.status is not None and cs.status.state == "standing":
                    break
                time.sleep(0.1)
            t0 = time.monotonic()
            cpu0 = read_cpu_times()
            end = t0 + minutes * 60.0
            next_sample = t0
            k = 0
            last_action = t0
            while time.monotonic() < end:
                now = time.monotonic()
                if now >= next_sample:
                    io_threads(io_prio)
                    st = _query(s, keys.sim_control, wire.SimControlRequest(op="status"), wire.SimControlReply)
                    samples.append(
                        {
                            "t": now - t0,
                            "late": st.status.late_commands,
                            "ticks": st.status.ticks_total,
                            **{f"rss_{n}_kb": rss_kb(p.pid) for n, p in procs.items()},
                        }
                    )
                    next_sample = now + 10.0
                if now - last_action > 8.0:
                    last_action = now
                    k += 1
                    cs = _query(s, keys.ctrl_control, wire.CtrlControlRequest(op="status"), wire.CtrlControlReply)
                    state = cs.status.state if cs.status else "?"
                    if cs.status is not None and cs.status.memory:
                        ctrl_mem.append({"t": now - t0, **cs.status.memory})
                    if state == "fallen":
                        fell += 1
                        _query(s, keys.sim_control, wire.SimControlRequest(op="reset"), wire.SimControlReply)
                        _query(s, keys.ctrl_control, wire.CtrlControlRequest(op="reset"), wire.CtrlControlReply)
                        actions.append(f"{now - t0:.0f}s reset after a fall")
                    elif state == "standing":
                        kind = k % 3
                        if kind == 0:
                            _query(
                                s,
                                keys.ctrl_control,
                                wire.CtrlControlRequest(op="start", pattern="walk", overrides={"steps": 4}),
                                wire.CtrlControlReply,
                            )
                            actions.append(f"{now - t0:.0f}s walk")
                        elif kind == 1:
                            _query(
                                s,
                                keys.sim_control,
                                wire.SimControlRequest(op="push", force=[0.0, 40.0, 0.0], duration_s=0.1),
                                wire.SimControlReply,
                            )
                            actions.append(f"{now - t0:.0f}s push 4 N s")
                        else:
                            _query_json(s, keys.params, {"k_c": float(4.0 + (k % 2))})
                            actions.append(f"{now - t0:.0f}s gain k_c")
                if progress:
                    progress((now - t0) / (minutes * 60.0))
                time.sleep(0.2)
            st = _query(s, keys.sim_control, wire.SimControlRequest(op="status"), wire.SimControlReply)
            cpu1 = read_cpu_times()
            samples.append(
                {
                    "t": time.monotonic() - t0,
                    "late": st.status.late_commands,
                    "ticks": st.status.ticks_total,
                    **{f"rss_{n}_kb": rss_kb(p.pid) for n, p in procs.items()},
                }
            )
        except RuntimeError as e:
            # which service stopped answering, and why (a query without reply)
            raise RuntimeError(f"{e}; {_states(procs)}") from e
        finally:
            sub.undeclare()
            stop_procs(list(procs.values()))
    with lock:
        tk = sorted(set(ticks))
    gaps = _gaps(tk)
    lost = sum(n for _, n in gaps)
    first, last = samples[0], samples[-1]
    # from the first sample; and from the one after the first 5 minutes, which
    # leaves out the one-off growth of the start (pattern generation, buffers)
    warm = next((x for x in samples if x["t"] >= 300.0), None)
    mem = {}
    for key in first:
        if key.startswith("rss_") and first[key] and last.get(key):
            mem[key.replace("_kb", "_growth_pct")] = 100.0 * (last[key] - first[key]) / first[key]
            if warm is not None and warm is not last and warm.get(key):
                mem[key.replace("_kb", "_growth_after_5min_pct")] = 100.0 * (last[key] - warm[key]) / warm[key]
    late_rate = []
    for a, b in zip(samples, samples[1:]):
        dt_ = b["ticks"] - a["ticks"]
        late_rate.append((b["late"] - a["late"]) / dt_ if dt_ > 0 else 0.0)
    half = len(late_rate) // 2
    return {
        "minutes": minutes,
        "ticks": last["ticks"] - first["ticks"],
        "late_ticks": last["late"] - first["late"],
        "late_fraction_first_half": float(np.mean(late_rate[:half])) if half else None,
        "late_fraction_second_half": float(np.mean(late_rate[half:])) if late_rate else None,
        "sensor_messages_lost": lost,
        "sensor_messages_seen": len(tk),
        # the longest runs of missing ticks: [first missing tick, how many]
        "sensor_gaps": gaps[:10],
        "sensor_gap_count": len(gaps),
        "falls": fell,
        # the machine's CPU over the soak: a VM's host may take some (steal)
        **cpu_fractions(cpu0, cpu1),
        "memory": mem,
        "controller_memory": _memory_trend(ctrl_mem),
        "samples": samples,
        "actions": actions,
    }


def _gaps(ticks: list[int]) -> list[list[int]]:
    """Runs of missing ticks in a sorted list of distinct ticks, longest first:
    ``[first missing tick, run length]``."""
    if len(ticks) < 2:
        return []
    t = np.asarray(ticks)
    d = np.diff(t)
    at = np.nonzero(d > 1)[0]
    runs = [[int(t[i] + 1), int(d[i] - 1)] for i in at]
    return sorted(runs, key=lambda r: -r[1])


def _memory_trend(rows: list[dict[str, float]]) -> dict[str, Any]:
    """First, last and least-squares slope per hour of each memory figure, from
    the second minute on (the first holds one-off growth: patterns, caches)."""
    rows = [r for r in rows if r["t"] >= 60.0] or rows
    if len(rows) < 2:
        return {}
    t = np.array([r["t"] for r in rows])
    out: dict[str, Any] = {}
    for k in rows[0]:
        if k == "t" or not all(k in r for r in rows):
            continue
        y = np.array([r[k] for r in rows])
        slope = float(np.polyfit(t, y, 1)[0]) * 3600.0 if np.ptp(t) > 0 else 0.0
        out[k] = {"first": float(y[0]), "last": float(y[-1]), "per_hour": slope}
    return out
