"""Zenoh sessions for liptrack services: one place that configures the network.

Topology: every service runs a Zenoh *router*-mode session that tries to
listen on the meeting endpoint (default ``tcp/127.0.0.1:7447``) and connects to
it. The first service started owns the endpoint and routes for the others; if
it stops, another one takes the endpoint over (listen and connect both retry),
so services can start in any order and survive each other's restarts.

Loopback only by default: multicast and gossip scouting are off and nothing
listens on another interface unless ``network.listen`` says so.
"""

from __future__ import annotations

import json
import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any

import zenoh

from liptrack.config import NetworkConfig

log = logging.getLogger(__name__)

LEASE_MS = 3000
"""Zenoh's link lease, ms: a link that hears nothing for this long is closed."""

_RETRY = {"period_init_ms": 100, "period_max_ms": 1000, "period_increase_factor": 2}


def zenoh_config(net: NetworkConfig, *, listen: bool = True) -> zenoh.Config:
    """The Zenoh config of a liptrack service.

    ``listen=False`` makes a pure client of the meeting point (short-lived tools).
    """
    conf = zenoh.Config.from_file(net.zenoh_config) if net.zenoh_config else zenoh.Config()

    def put(key: str, value: Any) -> None:
        conf.insert_json5(key, json.dumps(value))

    put("mode", "router")
    put("scouting/multicast/enabled", False)
    put("scouting/gossip/enabled", False)
    listen_eps = ([net.endpoint] if listen else []) + list(net.listen)
    if listen and net.mesh and is_local(net):
        # one more listener on a free loopback port; the meeting point's
        # router tells each service of the others' (gossip), and they connect
        # directly: sim -> controller in one hop, not two
        listen_eps.append(MESH_LISTEN)
        put("scouting/gossip/enabled", True)
        put("scouting/gossip/multihop", False)
        put("scouting/gossip/autoconnect", {"router": ["router"], "peer": ["router", "peer"]})
    put("listen/endpoints", listen_eps)
    put("listen/exit_on_failure", False)
    put("listen/retry", _RETRY)
    put("connect/endpoints", [net.endpoint, *net.connect])
    put("connect/exit_on_failure", False)
    put("connect/timeout_ms", -1)
    put("connect/retry", _RETRY)
    # a link silent for the lease is closed, and what it carried meanwhile is
    # lost: longer than a stall a loaded host gives a process (this VM's host
    # froze the soak's monitor for over 1 s: 221 sensor messages lost with a
    # 1 s lease; none across a 1.5 s stall with 3 s, tests/interface/
    # test_net_stall.py). A killed peer is noticed at once (its socket closes),
    # a hung one by the services' own timeouts (sensor_timeout_s, watchdog_s)
    put("transport/link/tx/lease", LEASE_MS)
    put("transport/link/tx/keep_alive", 4)
    # deeper queues: a briefly busy subscriber (the recorder) drops nothing
    for prio in ("real_time", "interactive_high", "interactive_low", "data_high", "data", "data_low"):
        put(f"transport/link/tx/queue/size/{prio}", 16)
    put("transport/link/tx/queue/congestion_control/drop/wait_before_drop", 5000)
    if net.lowlatency:
        put("transport/unicast/lowlatency", True)
        put("transport/unicast/qos/enabled", False)
    put("adminspace/enabled", False)
    put("timestamping/enabled", {"router": True, "peer": True, "client": True})
    return conf


MESH_LISTEN = "tcp/127.0.0.1:0"
"""A service's own loopback listener for the direct links (a free port)."""

_LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "[::1]")


def is_local(net: NetworkConfig) -> bool:
    """Every endpoint on loopback and no Zenoh config file: one host, nothing else to reach."""
    if net.zenoh_config:
        return False
    for e in (net.endpoint, *net.connect, *net.listen):
        proto, _, addr = e.partition("/")
        host = addr.rsplit(":", 1)[0]
        if proto not in ("tcp", "udp") or host not in _LOOPBACK_HOSTS:
            return False
    return True


def open_session(net: NetworkConfig, *, listen: bool = True) -> zenoh.Session:
    """Open a session; close it with ``session.close()`` or use it in ``with``."""
    return zenoh.open(zenoh_config(net, listen=listen))


class Fifo:
    """A subscriber callback that queues the samples' payload bytes (oldest
    first, at most ``maxlen``: the oldest is dropped beyond), and wakes a
    waiter. For lockstep, where every message must be answered in order. The
    callback does nothing else (loop-shape rule).

    A payload equal to the newest one still queued is not queued again
    (``repeats`` counts them): lockstep republishes the same message every
    50 ms while it waits, and a reader stalled for longer than ``maxlen``
    republish periods (a pattern being generated, say) would otherwise find
    only copies of the newest tick, the ticks before it pushed out (a
    pipelined emulator is a tick ahead). A copy that comes after the reader
    took the original is queued: to the reader it says that its answer was
    lost."""

    def __init__(self, wake: Callable[[], None] | None = None, maxlen: int = 8) -> None:
        self._q: deque[bytes] = deque(maxlen=maxlen)
        self.count = 0
        self.repeats = 0
        self._wake = wake

    def __call__(self, sample: zenoh.Sample) -> None:
        p = sample.payload.to_bytes()
        self.count += 1
        try:
            repeat = self._q[-1] == p
        except IndexError:  # empty, or emptied by the reader meanwhile
            repeat = False
        if repeat:
            self.repeats += 1
        else:
            self._q.append(p)
        if self._wake is not None:
            self._wake()

    def take(self) -> bytes | None:
        """The oldest queued payload, or None."""
        try:
            return self._q.popleft()
        except IndexError:
            return None

    def take_stamped(self) -> tuple[bytes | None, float]:
        """:meth:`take`, as :meth:`Latest.take_stamped` (a queue keeps no arrival time: 0.0)."""
        return self.take(), 0.0

    def pending(self) -> bool:
        return bool(self._q)

    def put_back(self, payload: bytes) -> None:
        """Return a payload taken too early to the front of the queue."""
        self._q.appendleft(payload)


class Latest:
    """A subscriber callback that keeps only the latest sample's payload bytes
    (and when it came), and wakes a waiter. The callback does nothing else
    (loop-shape rule). A lock keeps a payload that comes while another is taken
    from being cleared with it."""

    def __init__(self, wake: Callable[[], None] | None = None) -> None:
        self.payload: bytes | None = None
        self.arrived = 0.0
        """``time.perf_counter()`` when the held payload came, s."""
        self.count = 0
        self._wake = wake
        self._lock = threading.Lock()

    def __call__(self, sample: zenoh.Sample) -> None:
        p = sample.payload.to_bytes()
        with self._lock:
            self.payload, self.arrived = p, time.perf_counter()
            self.count += 1
        if self._wake is not None:
            self._wake()

    def take(self) -> bytes | None:
        return self.take_stamped()[0]

    def take_stamped(self) -> tuple[bytes | None, float]:
        """The held payload (or None) and when it came (``time.perf_counter()``, s)."""
        with self._lock:
            p, t, self.payload = self.payload, self.arrived, None
        return p, t

    def pending(self) -> bool:
        return self.payload is not None
