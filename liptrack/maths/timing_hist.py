"""Fixed-bin histograms of tick timings, so a process can count every tick's
timing cheaply and another can take percentiles of any window (the difference
of two cumulative snapshots). Pure: numpy only, no I/O.

The bins (:data:`EDGES_MS`) are 0.05 ms wide up to 2 ms, 0.5 ms up to 10 ms,
5 ms up to 50 ms, and one overflow bin beyond; a percentile is read as the
upper edge of the bin it falls in (so at most one bin width high).
"""

from __future__ import annotations

from bisect import bisect_right

import numpy as np

EDGES_MS: tuple[float, ...] = tuple(
    [round(0.05 * i, 2) for i in range(41)] + [2.5 + 0.5 * i for i in range(16)] + [15.0 + 5.0 * i for i in range(8)]
)
"""Bin edges, ms: bin i holds values in [EDGES_MS[i], EDGES_MS[i + 1]); values
below 0 fall in bin 0, values from the last edge on in the overflow bin."""

N_BINS = len(EDGES_MS)
"""Bins, the overflow bin included (one per edge)."""

_EDGES_S = tuple(e * 1e-3 for e in EDGES_MS)


class TimingHist:
    """Cumulative counts of timings, in the bins of :data:`EDGES_MS`."""

    __slots__ = ("counts",)

    def __init__(self) -> None:
        self.counts = np.zeros(N_BINS, dtype=np.int64)

    def add(self, seconds: float) -> None:
        """Count one timing, s (no allocation; a bisection of the edges)."""
        i = bisect_right(_EDGES_S, seconds) - 1
        self.counts[i if i > 0 else 0] += 1

    def snapshot(self) -> list[int]:
        """The counts so far, for a wire message."""
        return self.counts.tolist()


def window(before: list[int] | None, after: list[int] | None) -> np.ndarray | None:
    """Counts between two snapshots (None if either is missing or malformed)."""
    if not before or not after or len(before) != N_BINS or len(after) != N_BINS:
        return None
    d = np.asarray(after, dtype=np.int64) - np.asarray(before, dtype=np.int64)
    return None if (d < 0).any() else d


def percentile_ms(counts: np.ndarray | None, q: float) -> float:
    """The ``q``-th percentile (0-100) of the counted timings, ms: the upper
    edge of the bin it falls in; inf in the overflow bin; nan if none."""
    if counts is None or counts.sum() == 0:
        return float("nan")
    c = np.cumsum(counts)
    i = int(np.searchsorted(c, q / 100.0 * c[-1], side="left"))
    return float(EDGES_MS[i + 1]) if i + 1 < N_BINS else float("inf")


def fraction_above(counts: np.ndarray | None, ms: float) -> float:
    """The fraction of counted timings at or above ``ms`` (an edge of
    :data:`EDGES_MS`); nan if none."""
    if counts is None or counts.sum() == 0:
        return float("nan")
    if ms not in EDGES_MS:
        raise ValueError(f"{ms} ms is not a bin edge")
    return float(counts[EDGES_MS.index(ms) :].sum() / counts.sum())
