"""Session recording to MCAP (issue 6).

The recorder is its own process (``liptrack record``): it subscribes to
everything under ``liptrack/<robot>/`` (and the liveliness of the services),
and writes each message, unchanged, on a channel named after its key
expression, with the JSON Schema of its wire type (so Foxglove can plot any
field). It also writes Foxglove's well-known ``foxglove.FrameTransforms`` and
``foxglove.SceneUpdate`` (protobuf, schemas from foxglove-sdk) at
``scene_rate_hz`` so the session opens in Foxglove with a moving robot and
its support polygon, ZMP and CoM. Context goes in as MCAP metadata (version,
configuration, gains at start, model hash, command line, patterns) and the
robot's MJCF as an attachment.

Crash safety: chunks are small and closed at least every ``flush_s``; a
recorder killed with SIGKILL leaves a file without a footer, from which
:func:`recover` (``liptrack recover``) rebuilds a complete, indexed one. A
full disk stops the recording with a clear error; control is another
process and goes on.
"""

from __future__ import annotations

import errno
import json
import logging
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import msgspec

from liptrack import __version__, wire
from liptrack.config import Config, RecorderConfig
from liptrack.configload import to_dict

log = logging.getLogger("recorder")

TOPIC_TYPES: dict[str, type] = {
    "sim/sensors": wire.Sensors,
    "sim/truth": wire.Truth,
    "sim/status": wire.SimStatus,
    "sim/events": wire.Event,
    "ctrl/command": wire.Command,
    "ctrl/telemetry": wire.Telemetry,
    "ctrl/pattern": wire.PatternInfo,
    "ctrl/events": wire.Event,
    "recorder/events": wire.Event,
}
LIVELINESS_SCHEMA = {
    "type": "object",
    "title": "Liveliness",
    "properties": {"key": {"type": "string"}, "alive": {"type": "boolean"}},
    "required": ["key", "alive"],
}


BACKLOG_WARN = 2000
"""Messages waiting for the writer (about 2 s of a session) at which the recorder warns."""
CHANNEL_CAPACITY = 100_000
"""Messages the subscriber's channel holds before Zenoh's receiving thread waits for the writer."""
DRAIN_MAX = 5 * BACKLOG_WARN
"""Messages written before the loop looks at anything else."""
POLL_S = 0.002
"""Sleep when the channel is empty, s: the resolution of the log times."""


class RecorderError(RuntimeError):
    pass


def _compression(name: str) -> Any:
    from mcap.writer import CompressionType

    return {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}[name]


@dataclass
class Item:
    key: str
    data: bytes
    log_ns: int
    pub_ns: int


class SessionWriter:
    """MCAP writing (no networking). Call from one thread."""

    def __init__(self, path: str | Path, rcfg: RecorderConfig, robot: str, scene: bool = True) -> None:
        from mcap.writer import Writer

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.f = open(self.path, "wb")
        self.w = Writer(self.f, chunk_size=rcfg.chunk_size, compression=_compression(rcfg.compression))
        self.w.start(profile="", library=f"liptrack {__version__}")
        self.rcfg = rcfg
        self.ns = f"{wire.PREFIX}/{robot}/"
        self.robot = robot
        self.channels: dict[str, int] = {}
        self.schemas: dict[str, int] = {}
        self.counts: dict[str, int] = {}
        self.seq = 0
        self.last_flush = time.monotonic()
        self.closed = False
        self.scene = None
        self.scene_period_ns = int(1e9 / rcfg.scene_rate_hz) if rcfg.scene_rate_hz > 0 else 0
        self.last_scene_ns = 0
        if scene:
            from liptrack.session.scene import SceneBuilder

            self.scene = SceneBuilder()
            self._scene_topics = {
                "sim/sensors": wire.Sensors,
                "sim/truth": wire.Truth,
                "ctrl/telemetry": wire.Telemetry,
            }
            self._decoders = {t: msgspec.json.Decoder(t) for t in self._scene_topics.values()}
            self._scene_raw: dict[type, bytes | None] = dict.fromkeys(self._decoders)

    # --------------------------------------------------------------- schema
    def _schema_id(self, name: str, encoding: str, data: bytes) -> int:
        sid = self.schemas.get(name)
        if sid is None:
            sid = self.schemas[name] = self.w.register_schema(name=name, encoding=encoding, data=data)
        return sid

    def channel(self, topic: str) -> int:
        cid = self.channels.get(topic)
        if cid is not None:
            return cid
        rel = topic[len(self.ns) :] if topic.startswith(self.ns) else topic
        if rel.startswith("alive"):
            sid = self._schema_id("liptrack.Liveliness", "jsonschema", json.dumps(LIVELINESS_SCHEMA).encode())
            enc = "json"
        elif rel.startswith("viz/"):
            import foxglove.messages as fm

            cls = fm.FrameTransforms if rel == "viz/tf" else fm.SceneUpdate
            s = cls.get_schema()
            sid = self._schema_id(s.name, s.encoding, bytes(s.data))
            enc = "protobuf"
        else:
            t = TOPIC_TYPES.get(rel)
            if t is not None:
                sid = self._schema_id(f"liptrack.{t.__name__}", "jsonschema", json.dumps(wire.json_schema(t)).encode())
            else:
                sid = self._schema_id("liptrack.Any", "jsonschema", b'{"type": "object"}')
            enc = "json"
        cid = self.channels[topic] = self.w.register_channel(topic=topic, message_encoding=enc, schema_id=sid)
        return cid

    # ---------------------------------------------------------------- write
    def write(self, it: Item) -> None:
        if self.closed:
            return
        try:
            cid = self.channel(it.key)
            self.w.add_message(
                channel_id=cid, log_time=it.log_ns, data=it.data, publish_time=it.pub_ns, sequence=self.seq
            )
            self.seq += 1
            self.counts[it.key] = self.counts.get(it.key, 0) + 1
            if self.scene is not None:
                self._scene(it)
            now = time.monotonic()
            if now - self.last_flush >= self.rcfg.flush_s:
                self.w.flush()
                self.last_flush = now
        except OSError as e:
            self._fail(e)

    def _scene(self, it: Item) -> None:
        rel = it.key[len(self.ns) :] if it.key.startswith(self.ns) else it.key
        t = self._scene_topics.get(rel)
        if t is None:
            return
        # the scene shows the latest of each: keep the bytes, decode only when
        # a scene is built (a few times a second, not three messages a tick)
        self._scene_raw[t] = it.data
        if t is not wire.Sensors or it.log_ns - self.last_scene_ns < self.scene_period_ns:
            return
        self.last_scene_ns = it.log_ns
        for typ, raw in self._scene_raw.items():
            if raw is None:
                continue
            self._scene_raw[typ] = None
            try:
                self.scene.update(self._decoders[typ].decode(raw))
            except (msgspec.DecodeError, msgspec.ValidationError):
                continue
        sc = self.scene.build()
        if sc is None:
            return
        from liptrack.session.foxglove_scene import scene_update, transforms

        ts = it.log_ns
        for topic, msg in ((self.ns + "viz/tf", transforms(sc, ts)), (self.ns + "viz/scene", scene_update(sc, ts))):
            cid = self.channel(topic)
            self.w.add_message(channel_id=cid, log_time=it.log_ns, data=msg, publish_time=it.log_ns, sequence=self.seq)
            self.seq += 1
            self.counts[topic] = self.counts.get(topic, 0) + 1

    def metadata(self, name: str, data: dict[str, Any]) -> None:
        if self.closed:
            return
        try:
            self.w.add_metadata(name, {k: v if isinstance(v, str) else json.dumps(v) for k, v in data.items()})
        except OSError as e:
            self._fail(e)

    def attach(self, name: str, media_type: str, data: bytes) -> None:
        if self.closed:
            return
        now = time.time_ns()
        try:
            self.w.add_attachment(create_time=now, log_time=now, name=name, media_type=media_type, data=data)
        except OSError as e:
            self._fail(e)

    def _fail(self, e: OSError) -> None:
        self.closed = True
        why = "the disk is full" if e.errno == errno.ENOSPC else f"write failed: {e}"
        try:
            self.f.close()
        except OSError:
            pass
        raise RecorderError(f"recording to {self.path} stopped: {why}") from None

    def finish(self) -> None:
        if self.closed:
            return
        self.closed = True
        try:
            self.w.finish()
            self.f.close()
        except OSError as e:
            raise RecorderError(f"could not finish {self.path}: {e}") from None


def session_metadata(cfg: Config, argv: list[str] | None = None) -> dict[str, Any]:
    from simrobot.model import model_hash

    return {
        "liptrack_version": __version__,
        "schema_version": wire.SCHEMA_VERSION,
        "robot": cfg.network.robot,
        "model_sha256": model_hash(),
        "command_line": " ".join(argv if argv is not None else sys.argv),
        "config": json.dumps(to_dict(cfg)),
        "started_at": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "joint_names": json.dumps(list(wire.JOINT_NAMES)),
    }


# --------------------------------------------------------------------------
# the service
# --------------------------------------------------------------------------
def main(
    cfg: Config, out: str | Path | None = None, stop: threading.Event | None = None, argv: list[str] | None = None
) -> int:
    """Record the robot's namespace until ``stop`` is set. Returns an exit code
    (1 when the recording had to stop early, e.g. a full disk)."""
    import zenoh

    from liptrack.lab.run import default_record_path
    from liptrack.net import open_session
    from liptrack.realtime import background
    from simrobot import constants as C

    background(cfg.recorder.nice)  # never take the ticks' CPU
    stop = stop or threading.Event()
    path = Path(out) if out else default_record_path(cfg.recorder.folder)
    keys = wire.Keys(cfg.network.robot)
    sw = SessionWriter(path, cfg.recorder, cfg.network.robot)
    sw.metadata("liptrack", session_metadata(cfg, argv))
    sw.attach("robot.xml", "application/xml", C.ROBOT_XML.read_bytes())
    log.info("recording %s to %s", keys.ns, path)

    def data_item(sample: zenoh.Sample, now: int) -> Item:
        ts = sample.timestamp
        pub = int(ts.get_time().timestamp() * 1e9) if ts is not None else now
        return Item(str(sample.key_expr), sample.payload.to_bytes(), now, pub)

    def alive_item(sample: zenoh.Sample, now: int) -> Item:
        body = msgspec.json.encode({"key": str(sample.key_expr), "alive": sample.kind == zenoh.SampleKind.PUT})
        return Item(keys.ns + "/alive", body, now, now)

    def drain(sub: Any, to_item: Callable[[zenoh.Sample, int], Item]) -> int:
        """Write up to DRAIN_MAX messages waiting in ``sub``'s channel; how many."""
        n = 0
        while n < DRAIN_MAX:
            sample = sub.try_recv()
            if sample is None:
                break
            # the log time is when this thread takes it: at most POLL_S after
            # it arrived, and in arrival order
            it = to_item(sample, time.time_ns())
            sw.write(it)
            n += 1
            if it.key.endswith("/ctrl/events"):
                ev = _event(it.data)
                if ev is not None and ev.kind == "pattern_start":
                    patterns.append({"t": ev.t, **ev.data})
        return n

    error: str | None = None
    patterns: list[dict[str, Any]] = []
    gains_done = False
    with open_session(cfg.network) as session:
        pub_ev = session.declare_publisher(f"{keys.ns}/recorder/events")
        # the messages arrive in Zenoh channels that this thread drains in
        # batches: no Python callback, queue and thread switch per message
        # (four a tick), which cost the lockstep loop more CPU than the writing
        data_sub = session.declare_subscriber(keys.all, zenoh.handlers.FifoChannel(CHANNEL_CAPACITY))
        alive_sub = session.liveliness().declare_subscriber(
            keys.alive_all, zenoh.handlers.FifoChannel(CHANNEL_CAPACITY), history=True
        )
        sources = ((data_sub, data_item), (alive_sub, alive_item))
        token = session.liveliness().declare_token(keys.alive_recorder)
        t_gains = 0.0
        backlog_max = 0
        backlog_warned = False
        try:
            while True:
                n = sum(drain(sub, to_item) for sub, to_item in sources)
                # the writer's backlog: what had queued since the last look
                if n > backlog_max:
                    backlog_max = n
                    if n >= BACKLOG_WARN and not backlog_warned:
                        backlog_warned = True
                        log.warning("recorder backlog %d messages: writing falls behind", n)
                if n == 0:
                    if stop.is_set():
                        break
                    time.sleep(POLL_S)
                if not gains_done and time.monotonic() - t_gains > 1.0:
                    t_gains = time.monotonic()
                    g = _gains(session, keys)
                    if g is not None:
                        sw.metadata("gains_at_start", g)
                        gains_done = True
        except RecorderError as e:
            error = str(e)
            log.error("%s", error)
            try:
                pub_ev.put(wire.encode(wire.Event(source="recorder", kind="recorder_error", message=error)))
            except Exception:
                pass
        finally:
            if error is None:
                try:  # what arrived before the stop
                    while sum(drain(sub, to_item) for sub, to_item in sources):
                        pass
                except RecorderError as e:
                    error = str(e)
            for sub, _ in sources:
                sub.undeclare()
            token.undeclare()
            if error is None:
                sw.metadata("patterns", {"patterns": patterns})
                sw.metadata("counts", {"counts": sw.counts, "backlog_max": backlog_max})
                try:
                    sw.finish()
                except RecorderError as e:
                    error = str(e)
    log.info("session %s: %d messages, largest backlog %d", path, sum(sw.counts.values()), backlog_max)
    return 1 if error else 0


def _event(data: bytes) -> wire.Event | None:
    try:
        return wire.decode(data, wire.Event)
    except wire.WireError:
        return None


def _gains(session: Any, keys: wire.Keys) -> dict[str, Any] | None:
    try:
        for r in session.get(keys.params, timeout=0.5):
            if r.ok is not None:
                out = msgspec.json.decode(r.ok.payload.to_bytes())
                return {"params": out.get("params"), "K": out.get("K")}
    except Exception:
        return None
    return None


# --------------------------------------------------------------------------
# recovery
# --------------------------------------------------------------------------
class SessionFileError(ValueError):
    """A file that is not a (readable) MCAP session."""


def recover(src: str | Path, dst: str | Path) -> dict[str, int]:
    """Rewrite a possibly truncated MCAP (no footer: a killed recorder) into a
    complete, indexed file. Returns the messages recovered per topic."""
    from mcap.exceptions import McapError
    from mcap.reader import NonSeekingReader
    from mcap.writer import Writer

    src, dst = Path(src), Path(dst)
    _check_magic(src)
    counts: dict[str, int] = {}
    with open(src, "rb") as fi, open(dst, "wb") as fo:
        w = Writer(fo, chunk_size=1 << 20)
        w.start(profile="", library=f"liptrack {__version__} (recovered)")
        schemas: dict[int, int] = {}
        channels: dict[int, int] = {}
        reader = NonSeekingReader(fi, validate_crcs=False)
        try:
            for schema, channel, message in reader.iter_messages(log_time_order=False):
                if schema is not None and schema.id not in schemas:
                    schemas[schema.id] = w.register_schema(schema.name, schema.encoding, schema.data)
                if channel.id not in channels:
                    channels[channel.id] = w.register_channel(
                        channel.topic, channel.message_encoding, schemas.get(channel.schema_id, 0), channel.metadata
                    )
                w.add_message(
                    channels[channel.id], message.log_time, message.data, message.publish_time, message.sequence
                )
                counts[channel.topic] = counts.get(channel.topic, 0) + 1
        except (McapError, EOFError, ValueError, KeyError, OSError) as e:
            log.info("stopped at the damaged end of %s: %s", src, e)
        # metadata and attachments that made it
        fi.seek(0)
        try:
            from mcap.records import Attachment, Metadata

            for rec in NonSeekingReader(fi, validate_crcs=False, record_size_limit=None).records:
                if isinstance(rec, Metadata):
                    w.add_metadata(rec.name, rec.metadata)
                elif isinstance(rec, Attachment):
                    w.add_attachment(rec.create_time, rec.log_time, rec.name, rec.media_type, rec.data)
        except Exception:
            pass
        w.add_metadata("recovered", {"from": str(src), "messages": json.dumps(sum(counts.values()))})
        w.finish()
    return counts


def _check_magic(path: Path) -> None:
    try:
        with open(path, "rb") as f:
            head = f.read(8)
    except OSError as e:
        raise SessionFileError(f"{path}: cannot read: {e.strerror or e}") from None
    if head != b"\x89MCAP0\r\n":
        raise SessionFileError(f"{path}: not an MCAP file")
