"""The dashboard's data side, without Viser or Zenoh: the latest messages, rolling
histories for the plots, the parameter form logic and the replay timeline.

Everything here is plain Python and unit-tested; :mod:`dashboard.app` wires it
to Zenoh and to Viser's handles.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from liptrack import wire
from liptrack.maths import timing_hist

PLOTS: dict[str, tuple[str, list[tuple[str, str]]]] = {
    # plot -> (title, [(series label, telemetry path)]); paths index Telemetry fields
    "sagittal": (
        "CoM and ZMP, sagittal (Fig. 12-13) [m]",
        [
            ("CoM", "com.0"),
            ("CoM ref", "com_ref.0"),
            ("ZMP", "zmp_meas.0"),
            ("ZMP ref", "zmp_ref.0"),
            ("ZMP p^d*", "zmp_mod.0"),
        ],
    ),
    "lateral": (
        "CoM and ZMP, lateral (Fig. 12-13) [m]",
        [
            ("CoM", "com.1"),
            ("CoM ref", "com_ref.1"),
            ("ZMP", "zmp_meas.1"),
            ("ZMP ref", "zmp_ref.1"),
            ("ZMP p^d*", "zmp_mod.1"),
        ],
    ),
    "posture": (
        "Chest and pelvis roll/pitch (Fig. 16) [rad]",
        [
            ("chest roll", "chest_rpy.0"),
            ("chest pitch", "chest_rpy.1"),
            ("pelvis roll", "pelvis_rpy.0"),
            ("pelvis pitch", "pelvis_rpy.1"),
            ("pattern roll", "pelvis_rpy_ref.0"),
            ("pattern pitch", "pelvis_rpy_ref.1"),
        ],
    ),
    "damping": (
        "Ankle damping outputs (Fig. 18b) [rad]",
        [("R roll", "foot_r.0"), ("R pitch", "foot_r.1"), ("L roll", "foot_l.0"), ("L pitch", "foot_l.1")],
    ),
}


def pick(msg: Any, path: str) -> float:
    """A number from a message by a dotted path (``com.0``), NaN if absent."""
    obj = msg
    for part in path.split("."):
        if obj is None:
            return math.nan
        obj = obj[int(part)] if part.isdigit() else getattr(obj, part, None)
    return float(obj) if isinstance(obj, int | float) else math.nan


class History:
    """Rolling window of telemetry for the plots."""

    def __init__(self, window_s: float = 8.0, dt: float = 0.005, decimate: int = 4) -> None:
        self.n = int(window_s / (dt * decimate)) + 1
        self.decimate = decimate
        self.t: deque[float] = deque(maxlen=self.n)
        self.cols: dict[str, deque[float]] = {}
        self._k = 0
        for _title, series in PLOTS.values():
            for _label, path in series:
                self.cols[path] = deque(maxlen=self.n)

    def add(self, tele: wire.Telemetry) -> None:
        self._k += 1
        if self._k % self.decimate:
            return
        self.t.append(tele.t)
        for path, col in self.cols.items():
            col.append(pick(tele, path))

    def clear(self) -> None:
        self.t.clear()
        for c in self.cols.values():
            c.clear()

    def series(self, plot: str) -> tuple[np.ndarray, ...]:
        _title, series = PLOTS[plot]
        t = np.array(self.t, dtype=float)
        return (t, *[np.array(self.cols[p], dtype=float) for _l, p in series])


JITTER_P99_MAX_MS = 0.5
"""The emulator's publish lag after the deadline, p99 over the window, above
which the tick counts as degraded (issue 18's jitter target), ms."""


class TickHealth:
    """The 5 ms tick's health over the last few seconds, from the emulator's
    status (about 10 Hz): the tick rate, the share of late ticks, the ticks
    that ran without a command and, from the emulator's own timing
    histograms, its publish jitter and command latency (p99). Degraded (red)
    when the rate is off by more than 5 %, more than 0.1 % of the ticks are
    late, any ran without a command, or the jitter p99 exceeds
    :data:`JITTER_P99_MAX_MS`, in realtime."""

    def __init__(self, window_s: float = 5.0) -> None:
        self.window_s = window_s
        self.samples: deque = deque()

    def update(self, st: wire.SimStatus, now: float) -> None:
        if self.samples and st.ticks_total < self.samples[-1][1].ticks_total:
            self.samples.clear()  # a restarted emulator
        self.samples.append((now, st))
        while self.samples and now - self.samples[0][0] > self.window_s:
            self.samples.popleft()

    def summary(self) -> tuple[str, bool]:
        """(text, degraded)."""
        if len(self.samples) < 2:
            return "tick health: (waiting for the emulator)", False
        (t0, a), (t1, b) = self.samples[0], self.samples[-1]
        ticks = b.ticks_total - a.ticks_total
        rate = ticks / (t1 - t0) if t1 > t0 else 0.0
        late = (b.late_commands - a.late_commands) / ticks if ticks > 0 else 0.0
        without = b.ticks_without_command - a.ticks_without_command
        mode, dt = b.mode, b.dt
        if mode != "realtime":
            return f"tick: lockstep, {rate:.0f} ticks/s", False
        jitter = timing_hist.percentile_ms(timing_hist.window(a.publish_lag_hist, b.publish_lag_hist), 99)
        latency = timing_hist.percentile_ms(timing_hist.window(a.command_latency_hist, b.command_latency_hist), 99)
        degraded = abs(rate * dt - 1.0) > 0.05 or late > 0.001 or without > 0 or jitter > JITTER_P99_MAX_MS
        mark = "\U0001f534 DEGRADED" if degraded else "\U0001f7e2 ok"
        timing = "" if math.isnan(jitter) else f" · jitter p99 {jitter:.2f} ms · latency p99 {latency:.1f} ms"
        return (
            f"tick: {mark} · {rate:.0f} Hz · late {100 * late:.2f} % · without a command: {without}{timing} "
            f"(last {self.window_s:.0f} s)",
            degraded,
        )


@dataclass
class Live:
    """The latest of everything, written by Zenoh callbacks, read by the UI loop."""

    sensors: wire.Sensors | None = None
    truth: wire.Truth | None = None
    tele: wire.Telemetry | None = None
    sim_status: wire.SimStatus | None = None
    events: deque = field(default_factory=lambda: deque(maxlen=50))
    alive: dict[str, bool] = field(default_factory=dict)
    robots: set[str] = field(default_factory=set)
    tick_times: deque = field(default_factory=lambda: deque(maxlen=400))
    trail_com: deque = field(default_factory=lambda: deque(maxlen=600))
    trail_zmp: deque = field(default_factory=lambda: deque(maxlen=600))
    lock: threading.Lock = field(default_factory=threading.Lock)
    history: History = field(default_factory=History)
    recording: str | None = None
    health: TickHealth = field(default_factory=TickHealth)

    def on_tele(self, m: wire.Telemetry) -> None:
        with self.lock:
            self.tele = m
            self.history.add(m)
            self.tick_times.append(time.monotonic())

    def tick_rate(self) -> float:
        with self.lock:
            if len(self.tick_times) < 2:
                return 0.0
            span = self.tick_times[-1] - self.tick_times[0]
            return (len(self.tick_times) - 1) / span if span > 0 else 0.0


def status_markdown(live: Live) -> str:
    te, ss = live.tele, live.sim_status
    lines = []
    state = te.state if te else "(no controller telemetry)"
    if te and te.reason:
        state += f": {te.reason}"
    lines.append(f"**Controller:** {state}")
    if te:
        lines.append(
            f"pattern: {te.pattern or '-'}" + (f" {te.pattern_t:.1f}/{te.pattern_duration:.1f} s" if te.pattern else "")
        )
        lines.append(f"stabilizer: {'on' if te.stabilizer else 'OFF'} · support: {te.support}")
        lines.append(
            f"compute: {te.compute_s * 1e3:.2f} ms · latency: {te.latency_s * 1e3:.2f} ms · "
            f"late: {te.late_ticks} · gaps: {te.sensor_gaps}"
        )
    lines.append(f"tick rate: {live.tick_rate():.0f} Hz (telemetry seen here)")
    if ss:
        lines.append(
            f"**Emulator:** {ss.state} ({ss.mode}, {ss.plant}, {ss.terrain}) · late commands: {ss.late_commands}"
        )
    text, bad = live.health.summary()
    lines.append(f"**{text}**" if bad else text)
    alive = ", ".join(f"{k}: {'up' if v else 'down'}" for k, v in sorted(live.alive.items()))
    lines.append(f"services: {alive or '-'}")
    lines.append(f"recording: {live.recording or '-'}")
    return "  \n".join(lines)


# ------------------------------------------------------------------ params form
class ParamForm:
    """Values shown in the tuning panel, what an Apply sends, and Undo."""

    def __init__(self) -> None:
        self.current: dict[str, Any] = {}
        self.describe: dict[str, Any] = {}
        self.undo_stack: list[dict[str, Any]] = []
        self.message = ""
        self.implied: dict[str, Any] = {}

    def load(self, reply: dict[str, Any]) -> None:
        """A reply of the controller's params queryable."""
        self.current = dict(reply.get("params") or {})
        if "describe" in reply:
            self.describe = reply["describe"]
        for k in ("K", "closed_loop_poles"):
            if reply.get(k) is not None:
                self.implied[k] = reply[k]

    def omega_pole(self) -> float:
        """-omega_c = -sqrt(g / z_c) for the current z_c (what "omega" stands for)."""
        return -math.sqrt(9.81 / float(self.current.get("z_c") or 0.87))

    def shown(self, name: str) -> Any:
        """The value a control shows: K in force when K follows the poles (not
        zeros), poles with "omega" as its number."""
        v = self.current.get(name)
        if name == "K" and v is None:
            return list(self.implied.get("K") or [0.0, 0.0, 0.0])
        if name == "poles" and isinstance(v, list):
            return [self.omega_pole() if x == "omega" else x for x in v]
        return v

    def label_note(self, name: str) -> str:
        """What to add to a control's label: K following the poles, omega poles."""
        v = self.current.get(name)
        if name == "K" and v is None:
            return " (follows the poles)"
        if name == "poles" and isinstance(v, list) and "omega" in v:
            return " (omega = -sqrt(g/z_c), follows z_c)"
        return ""

    def changes(self, edited: dict[str, Any]) -> dict[str, Any]:
        """The set to send: the edited values that differ from the current ones
        (K and omega poles compared with what is shown, so an untouched control
        sends nothing, and an untouched omega pole stays "omega")."""
        out = {}
        for k, v in edited.items():
            cur = self.current.get(k)
            if k == "K" and cur is None:
                shown = self.shown("K")
                if isinstance(v, list) and any(abs(float(a) - float(b)) > 1e-9 for a, b in zip(v, shown)):
                    out[k] = [float(x) for x in v]
                continue
            if k == "poles" and isinstance(v, list) and isinstance(cur, list):
                shown = self.shown("poles")
                if any(abs(float(a) - float(b)) > 1e-9 for a, b in zip(v, shown)):
                    out[k] = [
                        c if c == "omega" and abs(float(a) - float(b)) <= 1e-9 else float(a)
                        for a, b, c in zip(v, shown, cur)
                    ]
                continue
            if isinstance(v, list) and isinstance(cur, list):
                if any(abs(float(a) - float(b)) > 1e-12 for a, b in zip(v, cur)):
                    out[k] = [float(x) for x in v]
            elif isinstance(v, float) and isinstance(cur, int | float) and not isinstance(cur, bool):
                if abs(v - cur) > 1e-12 * max(1.0, abs(cur)):
                    out[k] = v
            elif v != cur:
                out[k] = v
        return out

    def applied(self, sent: dict[str, Any], reply: dict[str, Any]) -> bool:
        """Record the controller's answer to ``sent``; True if accepted."""
        before = dict(self.current)
        self.load(reply)
        if reply.get("ok"):
            self.undo_stack.append({k: before.get(k) for k in sent})
            self.message = "applied: " + ", ".join(sorted(sent))
            return True
        self.message = f"rejected: {reply.get('error')}"
        return False

    def undo_set(self) -> dict[str, Any] | None:
        return self.undo_stack.pop() if self.undo_stack else None


def identified_t_p_of(path: str) -> tuple[float | None, str]:
    """The T_p in a ``step-response.json`` (``liptrack experiment step-response``),
    or None and why not."""
    import json

    try:
        d = json.loads(Path(path).read_text())
    except (OSError, ValueError) as e:
        return None, f"cannot read {path}: {e}"
    if not isinstance(d, dict) or "identified_T_p_s" not in d:
        return None, f"{path} is not a step-response.json"
    if d["identified_T_p_s"] is None:
        return None, str(d.get("identified_from") or "nothing identified")
    return float(d["identified_T_p_s"]), str(d.get("identified_from", ""))


def poles_text(implied: dict[str, Any]) -> str:
    p = implied.get("closed_loop_poles") or []
    K = implied.get("K") or []

    def f(z: Any) -> str:
        return f"{z[0]:.2f}{z[1]:+.2f}j" if isinstance(z, list) else f"{z:.2f}"

    return f"K = [{', '.join(f'{k:.3f}' for k in K)}] · closed-loop poles: {', '.join(f(z) for z in p)}"


# ----------------------------------------------------------------------- replay
class Timeline:
    """A loaded session for scrubbing: per-tick messages and marks."""

    def __init__(self, path: str) -> None:
        import msgspec

        from liptrack.session.replay import open_messages, session_info

        self.path = path
        info = session_info(path)
        robot = info["metadata"].get("liptrack", {}).get("robot") or ""
        ns = f"{wire.PREFIX}/{robot}/"
        dec = {
            "sim/sensors": msgspec.json.Decoder(wire.Sensors),
            "sim/truth": msgspec.json.Decoder(wire.Truth),
            "ctrl/telemetry": msgspec.json.Decoder(wire.Telemetry),
            "ctrl/events": msgspec.json.Decoder(wire.Event),
        }
        self.frames: list[dict[str, Any]] = []  # one per sensor tick: sensors, truth, tele
        cur: dict[str, Any] = {}
        self.marks: list[tuple[float, str]] = []
        t0 = None
        for topic, _enc, lt, _pt, data in open_messages(path):
            rel = topic[len(ns) :] if topic.startswith(ns) else None
            d = dec.get(rel or "")
            if d is None:
                continue
            try:
                m = d.decode(data)
            except Exception:
                continue
            if t0 is None:
                t0 = lt
            if rel == "ctrl/events":
                if m.kind in ("params", "pattern_start", "state", "push"):
                    self.marks.append(((lt - t0) / 1e9, f"{m.kind}: {m.message}"))
                continue
            key = {"sim/sensors": "sensors", "sim/truth": "truth", "ctrl/telemetry": "tele"}[rel]
            cur[key] = m
            if key == "sensors":
                self.frames.append({**cur, "t": (lt - t0) / 1e9})
        self.duration = self.frames[-1]["t"] if self.frames else 0.0

    def index_at(self, t: float) -> int:
        lo, hi = 0, len(self.frames) - 1
        while lo < hi:
            mid = (lo + hi + 1) // 2
            if self.frames[mid]["t"] <= t:
                lo = mid
            else:
                hi = mid - 1
        return lo
