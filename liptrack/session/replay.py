"""Reading sessions back (issue 6): replay onto Zenoh, summary figures, CSV export."""

from __future__ import annotations

import csv
import json
import math
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import msgspec
import numpy as np

from liptrack import wire
from liptrack.session.recorder import TOPIC_TYPES, SessionFileError, _check_magic


def _reader(f: Any) -> Any:
    from mcap.reader import make_reader

    return make_reader(f)


def open_messages(
    path: str | Path, topics: list[str] | None = None, start_ns: int | None = None, end_ns: int | None = None
) -> Iterator[tuple[str, str, int, int, bytes]]:
    """(topic, encoding, log_time ns, publish_time ns, data) in log-time order.

    Raises SessionFileError for a missing, non-MCAP, truncated or corrupt file.
    """
    from mcap.exceptions import McapError

    p = Path(path)
    _check_magic(p)
    try:
        with open(p, "rb") as f:
            r = _reader(f)
            try:
                r.get_summary()
            except (McapError, EOFError, ValueError, OSError) as e:
                raise SessionFileError(f"{p}: incomplete or damaged MCAP ({e}); try `liptrack recover {p}`") from None
            for _schema, ch, m in r.iter_messages(topics=topics, starting_at=start_ns, ending_before=end_ns):
                yield ch.topic, ch.message_encoding, m.log_time, m.publish_time, m.data
    except (McapError, EOFError, OSError) as e:
        raise SessionFileError(f"{p}: cannot read: {e}") from None


def session_info(path: str | Path) -> dict[str, Any]:
    """Metadata, attachments' names, topics with counts, time range."""
    from mcap.exceptions import McapError

    p = Path(path)
    _check_magic(p)
    try:
        with open(p, "rb") as f:
            r = _reader(f)
            summ = r.get_summary()
            if summ is None:
                raise SessionFileError(f"{p}: no summary (killed recorder?); try `liptrack recover {p}`")
            meta = {m.name: dict(m.metadata) for m in r.iter_metadata()}
            att = [a.name for a in r.iter_attachments()]
    except (McapError, EOFError, ValueError, OSError) as e:
        raise SessionFileError(f"{p}: incomplete or damaged MCAP ({e}); try `liptrack recover {p}`") from None
    st = summ.statistics
    topics = {summ.channels[cid].topic: n for cid, n in (st.channel_message_counts or {}).items()}
    return {
        "metadata": meta,
        "attachments": att,
        "topics": topics,
        "start_ns": st.message_start_time,
        "end_ns": st.message_end_time,
        "duration_s": (st.message_end_time - st.message_start_time) / 1e9 if st.message_count else 0.0,
        "messages": st.message_count,
    }


def summary(path: str | Path) -> dict[str, Any]:
    """The session's facts and the same evaluation figures as ``liptrack run --json``."""
    from liptrack.lab.run import _fallen
    from liptrack.lab.truth_figures import tracking_figures

    info = session_info(path)
    robot = info["metadata"].get("liptrack", {}).get("robot")
    ns = f"{wire.PREFIX}/{robot}/" if robot else None
    truth, tele, events, patterns = [], [], [], []
    status = None
    dec_p = msgspec.json.Decoder(wire.PatternInfo)
    dec_s = msgspec.json.Decoder(wire.SimStatus)
    dec_t = msgspec.json.Decoder(wire.Truth)
    dec_te = msgspec.json.Decoder(wire.Telemetry)
    dec_e = msgspec.json.Decoder(wire.Event)
    for topic, _enc, _lt, _pt, data in open_messages(path):
        rel = topic[len(ns) :] if ns and topic.startswith(ns) else topic.split("/", 2)[-1]
        try:
            if rel == "sim/truth":
                truth.append(dec_t.decode(data))
            elif rel == "ctrl/telemetry":
                tele.append(dec_te.decode(data))
            elif rel in ("ctrl/events", "sim/events", "recorder/events"):
                events.append(dec_e.decode(data))
            elif rel == "ctrl/pattern":
                patterns.append(dec_p.decode(data))
            elif rel == "sim/status" and status is None:
                status = dec_s.decode(data)
        except (msgspec.DecodeError, msgspec.ValidationError):
            continue
    fall_t = None
    for m in truth:
        if _fallen((m.tick, m.base_pos, m.base_quat)):
            fall_t = m.t
            break
    starts = [e for e in events if e.kind == "pattern_start"]
    t0 = starts[0].t if starts else (truth[0].t if truth else 0.0)
    from liptrack.maths.rotations import quat_to_matrix, yaw_of

    d = yaw = 0.0
    if truth:
        a = next((m for m in truth if m.t >= t0), truth[0])
        b = truth[-1] if fall_t is None else next(m for m in truth if m.t >= fall_t)
        y0 = yaw_of(quat_to_matrix(a.base_quat))
        d = float((np.array(b.base_pos[:2]) - np.array(a.base_pos[:2])) @ np.array([math.cos(y0), math.sin(y0)]))
        yaw = (math.degrees(yaw_of(quat_to_matrix(truth[-1].base_quat)) - y0) + 180) % 360 - 180
    fall_tick = next((m.tick for m in truth if m.t >= fall_t), None) if fall_t is not None else None
    figs = tracking_figures(truth, tele, patterns, until_tick=fall_tick)
    physics_errors = (truth[-1].physics_errors - truth[0].physics_errors) if truth else 0
    steps = max([int(e.data.get("steps", 0)) for e in events if e.kind == "pattern_end"], default=0)
    gains = [{"t": e.t, "set": e.data.get("set")} for e in events if e.kind == "params"]
    falls = [
        {"t": e.t, "reason": e.data.get("reason")}
        for e in events
        if e.kind == "state" and e.data.get("state") == "fallen"
    ]
    ticks = (truth[-1].tick - (truth[0].tick if truth else 0)) if truth else 0
    return {
        "file": str(path),
        "duration_s": info["duration_s"],
        "messages": info["messages"],
        "topics": info["topics"],
        "robot": robot,
        "falls": falls,
        "gain_changes": gains,
        "patterns": [{"t": e.t, **e.data} for e in starts],
        "fell": fall_t is not None,
        "fall_time_s": None if fall_t is None else fall_t - t0,
        "steps_completed": steps,
        "distance_m": d,
        "yaw_deg": yaw,
        **figs,
        "plant": status.plant if status is not None else None,
        "physics_errors": int(physics_errors),
        "ticks": int(ticks),
        "late_ticks": int(tele[-1].late_ticks) if tele else 0,
    }


def replay(
    path: str | Path,
    session: Any,
    speed: float = 1.0,
    start_s: float | None = None,
    end_s: float | None = None,
    namespace: str | None = None,
    stop: threading.Event | None = None,
    progress: Any = None,
) -> int:
    """Republish the recorded messages under the same keys (or with the robot
    namespace replaced by ``namespace``) with the original timing scaled by
    ``speed``. Returns the number of messages published."""
    info = session_info(path)
    t0 = info["start_ns"]
    s_ns = None if start_s is None else t0 + int(start_s * 1e9)
    e_ns = None if end_s is None else t0 + int(end_s * 1e9)
    robot = info["metadata"].get("liptrack", {}).get("robot")
    old = f"{wire.PREFIX}/{robot}/" if robot else None
    new = f"{wire.PREFIX}/{namespace}/" if namespace else None
    pubs: dict[str, Any] = {}
    n = 0
    wall0 = time.perf_counter()
    first = None
    total = (e_ns or info["end_ns"]) - (s_ns or t0)
    for topic, enc, lt, _pt, data in open_messages(path, start_ns=s_ns, end_ns=e_ns):
        if stop is not None and stop.is_set():
            break
        if enc != "json" or "/viz/" in topic:
            continue  # Foxglove-only channels are derived data
        if first is None:
            first = lt
        due = (lt - first) / 1e9 / speed
        delay = due - (time.perf_counter() - wall0)
        if delay > 0:
            time.sleep(delay)
        key = topic
        if old and new and key.startswith(old):
            key = new + key[len(old) :]
        if "/alive" in key:
            continue
        pub = pubs.get(key)
        if pub is None:
            pub = pubs[key] = session.declare_publisher(key)
        pub.put(data)
        n += 1
        if progress is not None and total > 0 and n % 200 == 0:
            progress((lt - first) / total)
    return n


def export_csv(path: str | Path, topic: str, out: str | Path) -> int:
    """Write one topic's JSON messages as CSV (nested arrays flattened: ``com_0``,
    ``com_1``...). Returns the number of rows."""
    rows: list[dict[str, Any]] = []
    found = False
    info = session_info(path)
    cands = [t for t in info["topics"] if t == topic or t.endswith("/" + topic)]
    if not cands:
        raise SessionFileError(f"{path}: no topic {topic!r}; topics: {', '.join(sorted(info['topics']))}")
    topic = cands[0]
    for _t, enc, lt, _pt, data in open_messages(path, topics=[topic]):
        found = True
        if enc != "json":
            raise SessionFileError(f"{topic} is {enc}, not JSON: not exportable to CSV")
        obj = msgspec.json.decode(data)
        row: dict[str, Any] = {"log_time_s": lt / 1e9}
        _flatten("", obj, row)
        rows.append(row)
    if not found:
        raise SessionFileError(f"{path}: no messages on {topic}")
    cols: list[str] = []
    for r in rows:
        for k in r:
            if k not in cols:
                cols.append(k)
    with open(out, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols)
        w.writeheader()
        w.writerows(rows)
    return len(rows)


def _flatten(prefix: str, obj: Any, row: dict[str, Any]) -> None:
    if isinstance(obj, dict):
        for k, v in obj.items():
            _flatten(k if not prefix else f"{prefix}_{k}", v, row)
    elif isinstance(obj, list) and all(not isinstance(v, dict | list) for v in obj):
        for i, v in enumerate(obj):
            row[f"{prefix}_{i}"] = v
    elif isinstance(obj, list):
        row[prefix] = json.dumps(obj)
    else:
        row[prefix] = obj


__all__ = ["TOPIC_TYPES", "export_csv", "open_messages", "replay", "session_info", "summary"]
