"""The subscriber stores: Latest (realtime: only the newest matters) and Fifo
(lockstep: every sensor tick answered, in order)."""

import json
from types import SimpleNamespace

import pytest

from liptrack.config import NetworkConfig
from liptrack.net import MESH_LISTEN, Fifo, Latest, zenoh_config


def sample(b: bytes) -> SimpleNamespace:
    return SimpleNamespace(payload=SimpleNamespace(to_bytes=lambda: b))


def test_latest_keeps_only_the_newest_and_wakes():
    woken = []
    s = Latest(lambda: woken.append(1))
    assert not s.pending() and s.take() is None
    s(sample(b"a"))
    s(sample(b"b"))
    assert s.pending() and s.count == 2 and len(woken) == 2
    assert s.take() == b"b" and s.take() is None and not s.pending()


def test_latest_says_when_the_payload_it_holds_came(monkeypatch):
    import liptrack.net as net

    clock = iter([10.0, 11.0])
    monkeypatch.setattr(net.time, "perf_counter", lambda: next(clock))
    s = Latest()
    s(sample(b"a"))
    s(sample(b"b"))
    assert s.take_stamped() == (b"b", 11.0)
    assert s.take_stamped()[0] is None


def test_fifo_gives_every_payload_in_order_and_bounds_its_queue():
    woken = []
    s = Fifo(lambda: woken.append(1), maxlen=3)
    for b in (b"1", b"2", b"3", b"4"):
        s(sample(b))
    assert len(woken) == 4 and s.count == 4
    assert s.take() == b"2"  # beyond maxlen the oldest went
    s.put_back(b"2")  # taken too early: first again
    assert [s.take(), s.take(), s.take()] == [b"2", b"3", b"4"]
    assert s.take() is None and not s.pending()


def test_fifo_keeps_each_tick_when_a_stalled_reader_is_sent_copies():
    """Lockstep republishes its newest message while it waits. A reader stalled
    through many copies still finds every distinct message, in order (the copies
    would otherwise push the older ticks out), and a copy that comes after the
    original was taken is queued again (it tells the reader its answer was lost)."""
    s = Fifo(maxlen=3)
    s(sample(b"tick 801"))
    for _ in range(10):  # a pipelined emulator a tick ahead, republishing
        s(sample(b"tick 802"))
    assert s.count == 11 and s.repeats == 9
    assert [s.take(), s.take(), s.take()] == [b"tick 801", b"tick 802", None]
    s(sample(b"tick 802"))  # after the reader took it: a resend request
    assert s.take() == b"tick 802"
    s(sample(b"tick 803"))
    s(sample(b"tick 802"))  # not the newest queued: kept, in order
    assert [s.take(), s.take()] == [b"tick 803", b"tick 802"]


def _conf(net: NetworkConfig, listen: bool = True) -> dict:
    return json.loads(str(zenoh_config(net, listen=listen)))


@pytest.mark.parametrize(
    "kw, mesh",
    [
        ({"mesh": True}, True),
        ({"mesh": True, "endpoint": "tcp/localhost:7999", "listen": ("tcp/127.0.0.1:8000",)}, True),
        ({}, False),  # off by default
        ({"mesh": True, "connect": ("tcp/10.0.0.2:7447",)}, False),  # another host: the star through the router
        ({"mesh": True, "listen": ("tcp/0.0.0.0:7448",)}, False),
        ({"mesh": True, "endpoint": "tls/127.0.0.1:7447"}, False),
    ],
)
def test_mesh_only_on_one_host(kw, mesh):
    """network.mesh: gossip and a loopback listener of its own only where every
    endpoint is loopback; a service reaching another host keeps gossip off."""
    c = _conf(NetworkConfig(**kw))
    assert c["scouting"]["gossip"]["enabled"] is mesh
    assert (MESH_LISTEN in c["listen"]["endpoints"]) is mesh
    assert c["scouting"]["multicast"]["enabled"] is False
    # a short-lived client listens on nothing and stays out of the mesh
    lc = _conf(NetworkConfig(**kw), listen=False)
    assert lc["listen"]["endpoints"] == list(kw.get("listen", ())) and lc["scouting"]["gossip"]["enabled"] is False
