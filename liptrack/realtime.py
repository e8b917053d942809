"""What a realtime tick needs from the operating system, asked for politely.

:func:`tick_thread` gives the calling thread (the one that runs the 5 ms tick)
SCHED_FIFO priority, locks the process's memory and pins the thread to a CPU,
each where the OS permits it; what is refused is reported once (a warning),
never an error: without root or CAP_SYS_NICE the tick still runs, only less
protected. :func:`background` lowers a helper process (recorder, dashboard) so
it never takes a tick's CPU. :class:`GcPause` keeps the garbage collector off
the tick and collects in idle time.

Linux only for the scheduling calls; elsewhere they are skipped with a warning.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import gc
import logging
import os
import threading
import time
from dataclasses import dataclass, field

log = logging.getLogger("realtime")

MCL_CURRENT = 1
MCL_FUTURE = 2


@dataclass
class RealtimeReport:
    """What was granted and what was refused (for the status and the logs)."""

    granted: list[str] = field(default_factory=list)
    refused: list[str] = field(default_factory=list)

    def as_dict(self) -> dict[str, list[str]]:
        return {"granted": self.granted, "refused": self.refused}


def _libc() -> ctypes.CDLL | None:
    try:
        return ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)
    except OSError:
        return None


def io_priority(tick_priority: int) -> int:
    """The SCHED_FIFO priority of the Zenoh I/O threads beside a tick thread of
    ``tick_priority``: just below it (0: none)."""
    return max(0, tick_priority - 5) if tick_priority else 0


def tick_thread(priority: int = 0, cpu: int | None = None, lock_memory: bool = False) -> RealtimeReport:
    """See below; also gives this process's Zenoh I/O threads :func:`io_priority`."""
    rep = _tick_thread(priority, cpu, lock_memory)
    io = io_threads(io_priority(priority))
    rep.granted += io.granted
    rep.refused += io.refused
    return rep


def _tick_thread(priority: int = 0, cpu: int | None = None, lock_memory: bool = False) -> RealtimeReport:
    """Ask for realtime scheduling of the calling thread.

    ``priority``: SCHED_FIFO priority 1-99 (0: leave the scheduler alone);
    ``cpu``: pin the thread to this CPU (None: not pinned; ignored on one
    core); ``lock_memory``: mlockall(MCL_CURRENT | MCL_FUTURE), so the tick
    never waits for a page fault. Threads created afterwards by this thread
    inherit the policy: create helper threads first, or call
    :func:`normal_thread` in them.
    """
    rep = RealtimeReport()
    if priority:
        if not hasattr(os, "sched_setscheduler"):
            rep.refused.append("SCHED_FIFO (not available on this OS)")
        else:
            try:
                prio = max(1, min(priority, os.sched_get_priority_max(os.SCHED_FIFO)))
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(prio))
                rep.granted.append(f"SCHED_FIFO {prio}")
            except PermissionError:
                rep.refused.append("SCHED_FIFO (no permission: run as root, or give CAP_SYS_NICE / an rtprio limit)")
            except OSError as e:
                rep.refused.append(f"SCHED_FIFO ({e.strerror or e})")
    if cpu is not None:
        n = os.cpu_count() or 1
        if n < 2:
            rep.refused.append("CPU affinity (one core)")
        elif not hasattr(os, "sched_setaffinity"):
            rep.refused.append("CPU affinity (not available on this OS)")
        else:
            try:
                os.sched_setaffinity(0, {cpu % n})
                rep.granted.append(f"CPU {cpu % n}")
            except OSError as e:
                rep.refused.append(f"CPU affinity ({e.strerror or e})")
    if lock_memory:
        libc = _libc()
        if libc is None or not hasattr(libc, "mlockall"):
            rep.refused.append("mlockall (no libc)")
        elif libc.mlockall(MCL_CURRENT | MCL_FUTURE) != 0:
            err = ctypes.get_errno()
            rep.refused.append(f"mlockall ({os.strerror(err)})")
        else:
            rep.granted.append("mlockall")
    for r in rep.refused:
        log.warning("realtime: %s refused; the tick runs without it", r)
    if rep.granted:
        log.info("realtime: %s", ", ".join(rep.granted))
    return rep


ZENOH_THREADS = ("net-", "app-", "rx-", "tx-", "acc-")
"""Name prefixes of the threads of Zenoh's runtimes (zenoh 1.x: application,
network, transmit, receive, acceptor), all of which carry messages. The
acceptor's ("acc-") reads the links the process *accepted*: on the meeting
point (the emulator) every command from the controller went through it. Left at
SCHED_OTHER, a busy browser (Chromium's GPU process runs at nice -8) delayed
it by up to 78 ms: 7.5-12 % of the ticks late with the recorder, the dashboard
and a browser, none once it was raised (``liptrack bench``, 2026-12-20)."""

CALLBACK_THREADS = "pyo3-closure"
"""In the Python name of the threads zenoh-python runs the subscriber and
queryable callbacks in (their OS name is the interpreter's)."""


def io_threads(priority: int) -> RealtimeReport:
    """SCHED_FIFO ``priority`` for this process's Zenoh I/O threads (Linux), so
    a message for the tick is received and delivered before a background
    process gets the CPU. Call after the session is open; below the tick's
    priority. Also shortens CPython's switch interval to 0.5 ms, so a Python
    thread waiting for the GIL (a subscriber callback) waits at most that long."""
    import sys

    rep = RealtimeReport()
    sys.setswitchinterval(0.0005)
    if priority <= 0 or not hasattr(os, "sched_setscheduler"):
        return rep
    try:
        tids = [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        rep.refused.append("I/O threads (no /proc)")
        return rep
    n = 0
    for tid in tids:
        try:
            with open(f"/proc/self/task/{tid}/comm") as f:
                name = f.read().strip()
        except OSError:
            continue
        if name.startswith(ZENOH_THREADS):
            try:
                os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))
                n += 1
            except OSError:
                rep.refused.append(f"SCHED_FIFO for the Zenoh thread {name}")
                break
    # the Python threads running the callbacks: at SCHED_OTHER a busy
    # browser delayed the sensors' delivery by tens of ms, and held the GIL
    # the tick thread waited for (a priority inversion: 48 % of the ticks late)
    for t in threading.enumerate():
        if CALLBACK_THREADS in t.name and t.native_id is not None:
            try:
                os.sched_setscheduler(t.native_id, os.SCHED_FIFO, os.sched_param(priority))
                n += 1
            except OSError:
                rep.refused.append(f"SCHED_FIFO for the callback thread {t.name}")
                break
    if n:
        rep.granted.append(f"SCHED_FIFO {priority} for {n} Zenoh I/O and callback threads")
    return rep


class IoThreadsKeeper:
    """Gives this process's Zenoh I/O and callback threads the I/O priority
    again (:func:`io_threads`) at most every ``period_s``: Zenoh starts threads
    as links come and go (the acceptor's once a process takes the meeting
    endpoint over). Call :meth:`maybe` between ticks; priority 0 does nothing."""

    def __init__(self, priority: int, period_s: float = 2.0) -> None:
        self.priority = priority
        self.period_s = period_s
        self._last = time.perf_counter()

    def maybe(self, now: float) -> None:
        """``now``: ``time.perf_counter()``, s."""
        if self.priority and now - self._last > self.period_s:
            io_threads(self.priority)
            self._last = now


def normal_thread() -> None:
    """Back to SCHED_OTHER for the calling thread (a helper thread started by a
    realtime one); silent if not permitted or not available."""
    if hasattr(os, "sched_setscheduler"):
        try:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        except OSError:
            pass


def background(nice: int) -> None:
    """Lower this whole process (a recorder, a dashboard) by ``nice`` (0: leave it)."""
    if nice <= 0:
        return
    try:
        os.nice(nice)
        log.info("background process: nice +%d", nice)
    except OSError as e:
        log.warning("could not lower the priority (nice %d): %s", nice, e)


class GcPause:
    """The garbage collector off the tick: ``gc.freeze()`` the start-up objects,
    no automatic collection, and a young-generation collection in idle time
    (:meth:`idle`) when enough allocations are pending. Allocation-light hot
    paths make it rare; cycles are still freed."""

    def __init__(self, threshold: int = 700) -> None:
        self.threshold = threshold
        self.collections = 0
        self._was_enabled = gc.isenabled()
        gc.collect()
        gc.freeze()
        gc.disable()
        self._lock = threading.Lock()

    def idle(self) -> None:
        """Call when the tick has nothing to do until its next deadline."""
        if gc.get_count()[0] >= self.threshold:
            gc.collect(0 if self.collections % 10 else 1)
            self.collections += 1

    def close(self) -> None:
        gc.unfreeze()
        if self._was_enabled:
            gc.enable()
