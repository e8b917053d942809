"""The tick-timing histograms the emulator counts and bench reads
(liptrack.maths.timing_hist): bins, windows between snapshots, percentiles."""

import numpy as np
import pytest

from liptrack.maths import timing_hist as th


def test_edges_rise_and_each_timing_lands_in_its_bin():
    e = np.asarray(th.EDGES_MS)
    assert e[0] == 0.0 and (np.diff(e) > 0).all() and th.N_BINS == len(e)
    h = th.TimingHist()
    for s in (-0.001, 0.0, 0.00004, 0.00006, 0.00188, 0.0031, 0.049, 0.0501, 9.0):
        h.add(s)
    c = h.counts
    assert c[0] == 3  # below 0, 0 and 0.04 ms
    assert c[1] == 1  # 0.06 ms: the second bin
    assert c[list(th.EDGES_MS).index(1.85)] == 1  # 1.88 ms
    assert c[list(th.EDGES_MS).index(3.0)] == 1
    assert c[list(th.EDGES_MS).index(45.0)] == 1  # 49 ms
    assert c[-1] == 2  # beyond 50 ms: overflow
    assert c.sum() == 9


def test_percentiles_of_a_window_between_two_snapshots():
    h = th.TimingHist()
    for _ in range(50):
        h.add(0.010)  # before the window
    before = h.snapshot()
    rng = np.random.default_rng(0)
    xs = rng.uniform(0.0001, 0.0019, 990).tolist() + [0.0042] * 10
    for x in xs:
        h.add(x)
    w = th.window(before, h.snapshot())
    assert w is not None and w.sum() == 1000
    exact = np.percentile(np.asarray(xs) * 1e3, [50, 99.5])
    p50, p995 = th.percentile_ms(w, 50), th.percentile_ms(w, 99.5)
    assert exact[0] <= p50 <= exact[0] + 0.05  # at most one bin high
    assert p995 == 4.5  # the 4.2 ms timings' bin, to its upper edge
    assert th.fraction_above(w, 2.0) == pytest.approx(0.01)


def test_windows_refuse_what_is_not_a_window():
    h = th.TimingHist()
    h.add(0.001)
    a = h.snapshot()
    h.add(0.001)
    b = h.snapshot()
    assert th.window(b, a) is None  # counts went down: another run's
    assert th.window([], b) is None and th.window(a[:-1], b) is None
    assert np.isnan(th.percentile_ms(None, 99))
    assert np.isnan(th.percentile_ms(np.zeros(th.N_BINS, dtype=np.int64), 99))
    h.add(1.0)
    assert th.percentile_ms(th.window(a, h.snapshot()), 99) == float("inf")
    with pytest.raises(ValueError):
        th.fraction_above(th.window(a, h.snapshot()), 0.07)
