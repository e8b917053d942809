"""How much CPU the machine itself got while a measurement ran (issue 18).

On a virtual machine the host can take the CPUs away: the kernel counts that
time as *steal* in ``/proc/stat``. A realtime figure taken while the host stole
a third of the CPU says more about the host than about the code, so `liptrack
bench` and `liptrack soak` report, next to each figure, the fractions of CPU
time the machine spent busy, idle and stolen over the same interval.

``parse_proc_stat`` is pure (the text of ``/proc/stat`` in, counters out);
``HostMeter`` reads the file at the start and end of an interval. Where there
is no ``/proc/stat`` (not Linux) the figures are None.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

PROC_STAT = Path("/proc/stat")


@dataclass(frozen=True)
class CpuTimes:
    """The aggregate ``cpu`` line of ``/proc/stat``, in clock ticks (USER_HZ)
    summed over all CPUs since boot."""

    busy: int
    """user + nice + system + irq + softirq (guest time is inside user and nice)."""
    idle: int
    """idle + iowait."""
    steal: int
    """Time this (virtual) machine was runnable but the host ran something else."""

    @property
    def total(self) -> int:
        return self.busy + self.idle + self.steal


def parse_proc_stat(text: str) -> CpuTimes | None:
    """The ``cpu`` line of ``/proc/stat``'s text; None if it has none.

    Fields: user nice system idle iowait irq softirq steal [guest guest_nice];
    kernels before 2.6.11 have no steal (0 then)."""
    for line in text.splitlines():
        parts = line.split()
        if parts and parts[0] == "cpu":
            user, nice, system, idle, iowait, irq, softirq, steal = ([int(x) for x in parts[1:9]] + [0] * 8)[:8]
            return CpuTimes(busy=user + nice + system + irq + softirq, idle=idle + iowait, steal=steal)
    return None


def read_cpu_times(path: Path = PROC_STAT) -> CpuTimes | None:
    try:
        return parse_proc_stat(path.read_text())
    except OSError:
        return None


def cpu_fractions(a: CpuTimes | None, b: CpuTimes | None) -> dict[str, float | None]:
    """Fractions of all CPUs' time between samples ``a`` and ``b`` spent busy,
    idle and stolen by the host (they sum to 1); None where unknown or the
    interval is empty."""
    keys = ("host_busy_frac", "host_idle_frac", "host_steal_frac")
    if a is None or b is None or b.total <= a.total:
        return dict.fromkeys(keys, None)
    n = b.total - a.total
    return dict(zip(keys, ((b.busy - a.busy) / n, (b.idle - a.idle) / n, (b.steal - a.steal) / n), strict=True))


class HostMeter:
    """``with HostMeter() as h: ...`` then ``h.figures()``: the machine's CPU
    fractions over the block (``cpu_fractions``)."""

    def __init__(self, path: Path = PROC_STAT) -> None:
        self.path = path
        self.start: CpuTimes | None = None
        self.end: CpuTimes | None = None

    def __enter__(self) -> HostMeter:
        self.start = read_cpu_times(self.path)
        return self

    def __exit__(self, *exc: object) -> None:
        self.end = read_cpu_times(self.path)

    def figures(self) -> dict[str, float | None]:
        return cpu_fractions(self.start, self.end)
