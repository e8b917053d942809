"""The machine's CPU fractions next to bench and soak figures (issue 18)."""

import pytest

from liptrack.hoststats import CpuTimes, HostMeter, cpu_fractions, parse_proc_stat

STAT = """cpu  3524401 896417 483974 2242684 15513 0 50445 269851 0 0
cpu0 1762200 448208 241987 1121342 7756 0 25222 134925 0 0
intr 1 2 3
"""


def test_parse_reads_the_aggregate_line():
    t = parse_proc_stat(STAT)
    assert t == CpuTimes(busy=3524401 + 896417 + 483974 + 0 + 50445, idle=2242684 + 15513, steal=269851)
    assert parse_proc_stat("intr 1 2\n") is None
    # an old kernel's line without steal
    assert parse_proc_stat("cpu 1 2 3 4 5 6 7\n") == CpuTimes(busy=1 + 2 + 3 + 6 + 7, idle=9, steal=0)


def test_fractions_over_an_interval_sum_to_one():
    a = CpuTimes(busy=100, idle=100, steal=0)
    b = CpuTimes(busy=100 + 60, idle=100 + 10, steal=30)  # 100 ticks: 60 busy, 10 idle, 30 stolen
    f = cpu_fractions(a, b)
    assert f == pytest.approx({"host_busy_frac": 0.6, "host_idle_frac": 0.1, "host_steal_frac": 0.3})
    assert cpu_fractions(a, a)["host_steal_frac"] is None  # no time passed
    assert cpu_fractions(None, b)["host_busy_frac"] is None  # no /proc/stat


def test_meter_reads_the_file_at_both_ends(tmp_path):
    p = tmp_path / "stat"
    p.write_text("cpu 10 0 0 10 0 0 0 0\n")
    with HostMeter(p) as h:
        p.write_text("cpu 20 0 0 20 0 0 0 20\n")
    assert h.figures() == pytest.approx({"host_busy_frac": 0.25, "host_idle_frac": 0.25, "host_steal_frac": 0.5})
    with HostMeter(tmp_path / "missing") as h:
        pass
    assert h.figures()["host_steal_frac"] is None
