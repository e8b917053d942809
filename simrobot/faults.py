"""Injected network trouble on the sensor topic (issue 10): drops, delay with
jitter, duplicates and reordering, so the controller's handling of stale and
duplicate data can be exercised. Off by default.

A :class:`FaultyLink` sits between the emulator and its publisher: ``send``
decides, with a seeded random generator, what happens to each message;
delayed messages are published by a small scheduler thread.
"""

from __future__ import annotations

import heapq
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class NetFaults:
    drop: float = 0.0
    """Probability of dropping a message."""
    delay_s: float = 0.0
    """Mean added delay, s."""
    jitter_s: float = 0.0
    """Uniform jitter around the delay (+-), s."""
    duplicate: float = 0.0
    """Probability of sending a message twice."""
    reorder: float = 0.0
    """Probability of holding a message back so that the next one overtakes it."""
    seed: int = 0

    @property
    def active(self) -> bool:
        return any((self.drop, self.delay_s, self.jitter_s, self.duplicate, self.reorder))


class FaultyLink:
    def __init__(self, faults: NetFaults, put: Callable[[bytes], None]) -> None:
        self.f = faults
        self.put = put
        self.rng = np.random.default_rng(faults.seed)
        self.counts = {"sent": 0, "dropped": 0, "duplicated": 0, "reordered": 0, "delayed": 0}
        self._heap: list[tuple[float, int, bytes]] = []
        self._seq = 0
        self._held: bytes | None = None
        self._cv = threading.Condition()
        self._stop = False
        self._thread: threading.Thread | None = None
        if faults.delay_s > 0 or faults.jitter_s > 0:
            self._thread = threading.Thread(target=self._run, name="faulty-link", daemon=True)
            self._thread.start()

    def send(self, data: bytes) -> None:
        f = self.f
        if f.drop and self.rng.random() < f.drop:
            self.counts["dropped"] += 1
            return
        out = [data]
        if f.duplicate and self.rng.random() < f.duplicate:
            out.append(data)
            self.counts["duplicated"] += 1
        if f.reorder:
            if self._held is not None:
                out.append(self._held)  # the held one goes after this newer one
                self._held = None
            elif self.rng.random() < f.reorder:
                self._held = out.pop(0)
                self.counts["reordered"] += 1
        for d in out:
            self._emit(d)

    def _emit(self, data: bytes) -> None:
        f = self.f
        if self._thread is None:
            self.put(data)
            self.counts["sent"] += 1
            return
        delay = f.delay_s + (self.rng.uniform(-f.jitter_s, f.jitter_s) if f.jitter_s else 0.0)
        with self._cv:
            self._seq += 1
            heapq.heappush(self._heap, (time.perf_counter() + max(0.0, delay), self._seq, data))
            self.counts["delayed"] += 1
            self._cv.notify()

    def _run(self) -> None:
        while True:
            with self._cv:
                while not self._heap and not self._stop:
                    self._cv.wait(0.05)
                if self._stop:
                    return
                due, _s, data = self._heap[0]
                now = time.perf_counter()
                if due > now:
                    self._cv.wait(due - now)
                    continue
                heapq.heappop(self._heap)
            self.put(data)
            self.counts["sent"] += 1

    def close(self) -> None:
        with self._cv:
            self._stop = True
            self._cv.notify()
