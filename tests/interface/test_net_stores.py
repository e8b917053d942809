"""The subscriber stores: Latest (realtime: only the newest matters) and Fifo
(lockstep: every sensor tick answered, in order)."""

from types import SimpleNamespace

from liptrack.net import Fifo, Latest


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
