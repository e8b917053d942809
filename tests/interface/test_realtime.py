"""Realtime scheduling where the OS permits it (issue 18): without permission
the tick falls back with one warning, never a crash."""

from __future__ import annotations

import logging
import os
import shutil
import subprocess
import sys
import time

import pytest
from helpers import Collector, Net, client, require, services, spawn

from liptrack import realtime, wire


def test_refused_permissions_are_warnings(monkeypatch, caplog):
    def refuse(*_a, **_k):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    monkeypatch.setattr(os, "sched_setaffinity", refuse)
    with caplog.at_level(logging.WARNING, logger="realtime"):
        rep = realtime.tick_thread(80, 1, lock_memory=False)
    assert rep.granted == [] and any("SCHED_FIFO" in r for r in rep.refused)
    assert any("refused" in r.message for r in caplog.records)
    # asking for nothing asks nothing
    assert realtime.tick_thread(0, None, False).refused == []


def test_gc_pause_collects_in_idle_time():
    import gc

    p = realtime.GcPause(threshold=10)
    try:
        assert not gc.isenabled()
        junk = [[i] for i in range(100)]  # allocations pending
        del junk
        before = p.collections
        p.idle()
        assert p.collections == before + 1
    finally:
        p.close()
    assert gc.isenabled()


@pytest.mark.integration
def test_controller_without_root_warns_and_ticks(tmp_path):
    """The controller started as an unprivileged user (setpriv, user nobody) in
    realtime: its SCHED_FIFO and mlockall requests are refused, it says so once,
    and it calibrates and stands as usual."""
    require(None if (shutil.which("setpriv") and os.geteuid() == 0) else "needs root and setpriv to drop to nobody")
    import tempfile

    home = tempfile.mkdtemp(prefix="liptrack-nobody-")  # pytest's tmp_path is private to root
    os.chmod(home, 0o777)
    net = Net()
    env = dict(os.environ, LIPTRACK_CACHE=home, PYTHONUNBUFFERED="1", HOME=home)
    with client(net) as s:
        sim = spawn(["simrobot", *net.args, "--mode", "realtime"])
        ctrl = subprocess.Popen(
            [
                "setpriv",
                "--reuid=65534",
                "--regid=65534",
                "--clear-groups",
                sys.executable,
                "-m",
                "controller",
                *net.args,
                "--mode",
                "realtime",
            ],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=True,
            cwd=home,
        )
        with services(sim, ctrl):
            tele = Collector(s, net.keys.telemetry, wire.Telemetry)
            tele.wait(lambda m: m.state == "standing", timeout=90)
            assert ctrl.poll() is None
        err = ctrl.stderr.read() if ctrl.stderr else ""
    assert "SCHED_FIFO (no permission" in err and "the tick runs without it" in err, err[-2000:]
    assert err.count("SCHED_FIFO (no permission") == 1  # once
    assert "Traceback" not in err
    shutil.rmtree(home, ignore_errors=True)


def _may_use_fifo() -> bool:
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
    except (OSError, AttributeError):
        return False
    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    return True


@pytest.mark.skipif(not _may_use_fifo(), reason="SCHED_FIFO not permitted here (the fallback is tested above)")
def test_io_threads_raise_the_zenoh_callback_threads():
    """The Python threads zenoh-python runs callbacks in get the I/O priority
    (at SCHED_OTHER a busy browser delayed the sensors and held the GIL the
    tick waited for), and the Zenoh runtime's own threads too."""
    import threading

    from liptrack.config import NetworkConfig
    from liptrack.net import Latest, open_session

    net = Net()
    switch = sys.getswitchinterval()
    with open_session(NetworkConfig(robot=net.robot, endpoint=net.endpoint)) as s:
        sub = s.declare_subscriber(net.keys.sensors, Latest())
        rep = realtime.io_threads(7)
        sys.setswitchinterval(switch)
        callbacks = [t for t in threading.enumerate() if "pyo3-closure" in t.name]
        assert callbacks, [t.name for t in threading.enumerate()]
        for t in callbacks:
            assert os.sched_getscheduler(t.native_id) == os.SCHED_FIFO, t.name
            assert os.sched_getparam(t.native_id).sched_priority == 7
        assert any("callback" in g for g in rep.granted), rep
        sub.undeclare()


def _zenoh_threads() -> dict[int, str]:
    """This process's threads whose OS name is one of Zenoh's runtimes'."""
    out = {}
    for tid in os.listdir("/proc/self/task"):
        try:
            with open(f"/proc/self/task/{tid}/comm") as f:
                name = f.read().strip()
        except OSError:
            continue
        if name.split("-")[0] in ("app", "acc", "net", "rx", "tx"):
            out[int(tid)] = name
    return out


@pytest.mark.skipif(not _may_use_fifo(), reason="SCHED_FIFO not permitted here (the fallback is tested above)")
def test_io_threads_raise_every_zenoh_runtime_thread_with_the_acceptors():
    """Every thread of Zenoh's runtimes gets the I/O priority, the acceptor's
    too: on the process that owns the meeting endpoint it reads the links it
    accepted (every command, on the emulator), and at SCHED_OTHER a browser
    delayed commands by tens of ms."""
    from liptrack.config import NetworkConfig
    from liptrack.net import Latest, open_session

    net = Net()
    switch = sys.getswitchinterval()
    cfg = NetworkConfig(robot=net.robot, endpoint=net.endpoint)
    with open_session(cfg) as owner, open_session(cfg, listen=False) as client:
        got = Latest()
        sub = owner.declare_subscriber(net.keys.command, got)
        pub = client.declare_publisher(net.keys.command)
        deadline = time.monotonic() + 10.0
        while got.count == 0 and time.monotonic() < deadline:  # the accepted link carries it
            pub.put(b"x")
            time.sleep(0.05)
        assert got.count > 0
        threads = _zenoh_threads()
        assert any(n.startswith("acc-") for n in threads.values()), threads
        realtime.io_threads(7)
        sys.setswitchinterval(switch)
        for tid, name in threads.items():
            try:
                policy, prio = os.sched_getscheduler(tid), os.sched_getparam(tid).sched_priority
            except OSError:  # ended meanwhile
                continue
            assert (policy, prio) == (os.SCHED_FIFO, 7), name
        sub.undeclare()
        pub.undeclare()
