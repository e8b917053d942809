"""Helpers for integration tests: services as subprocesses on a private port and namespace."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import threading
import time
import uuid
from collections.abc import Iterator
from typing import Any

import zenoh

from liptrack import wire
from liptrack.config import NetworkConfig
from liptrack.lab.run import free_port
from liptrack.net import open_session


class Net:
    """A private robot namespace and meeting endpoint for one test."""

    def __init__(self) -> None:
        self.robot = "t" + uuid.uuid4().hex[:8]
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.keys = wire.Keys(self.robot)
        self.args = ["--robot", self.robot, "--endpoint", self.endpoint]
        self.config = NetworkConfig(robot=self.robot, endpoint=self.endpoint)


def spawn(module_args: list[str], quiet: bool = True) -> subprocess.Popen:
    # the service stops when this test process dies, however it dies (liptrack.cliargs.PARENT_ENV)
    env = dict(os.environ, PYTHONUNBUFFERED="1", LIPTRACK_PARENT_PID=str(os.getpid()))
    return subprocess.Popen(
        [sys.executable, "-m", *module_args],
        env=env,
        stdout=subprocess.DEVNULL if quiet else None,
        stderr=subprocess.PIPE if quiet else None,
        start_new_session=True,
    )


def stop(p: subprocess.Popen, sig: int = signal.SIGTERM, timeout: float = 5.0) -> float:
    """Signal a process and wait; returns the seconds it took to exit."""
    t0 = time.monotonic()
    if p.poll() is None:
        p.send_signal(sig)
        try:
            p.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
            raise
    return time.monotonic() - t0


@contextlib.contextmanager
def services(*procs: subprocess.Popen | list[subprocess.Popen]) -> Iterator[None]:
    """Stop these processes on exit; a list given is read then (it may grow inside)."""
    try:
        yield
    finally:
        for p in [q for x in procs for q in (x if isinstance(x, list) else [x])]:
            try:
                stop(p)
            except subprocess.TimeoutExpired:
                pass


class Collector:
    """Subscribes to a key and keeps decoded messages (thread-safe)."""

    def __init__(self, session: zenoh.Session, key: str, type_: type) -> None:
        self.type = type_
        self.items: list[Any] = []
        self.raw: list[bytes] = []
        self.lock = threading.Lock()
        self.sub = session.declare_subscriber(key, self._cb)

    def _cb(self, sample: zenoh.Sample) -> None:
        b = sample.payload.to_bytes()
        try:
            m = wire.decode(b, self.type)
        except wire.WireError:
            return
        with self.lock:
            self.items.append(m)
            self.raw.append(b)

    def snapshot(self) -> list[Any]:
        with self.lock:
            return list(self.items)

    def wait(self, pred, timeout: float = 30.0) -> Any:
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            for m in self.snapshot()[::-1]:
                if pred(m):
                    return m
            time.sleep(0.01)
        raise TimeoutError(f"no message matching on {self.type.__name__} within {timeout} s")


def client(net: Net, listen: bool = True) -> zenoh.Session:
    """The test's own session. Opened first, it owns the meeting endpoint and
    routes for the services, so killing one of them does not cut the others off."""
    return open_session(net.config, listen=listen)


def query(session: zenoh.Session, key: str, payload: bytes | None, timeout: float = 10.0) -> bytes:
    kw = {} if payload is None else {"payload": payload}
    for r in session.get(key, timeout=timeout, **kw):
        if r.ok is not None:
            return r.ok.payload.to_bytes()
    raise TimeoutError(f"no reply from {key}")


def wait_alive(session: zenoh.Session, key: str, timeout: float = 30.0) -> None:
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        for r in session.liveliness().get(key, timeout=1.0):
            if r.ok is not None:
                return
        time.sleep(0.05)
    raise TimeoutError(f"{key} not alive within {timeout} s")


def children(pid: int) -> list[int]:
    """Pids of the direct children of ``pid`` (Linux /proc)."""
    out = []
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/stat") as f:
                    if int(f.read().rsplit(")", 1)[1].split()[1]) == pid:
                        out.append(int(d))
            except (OSError, ValueError, IndexError):
                pass
    return out


def require(missing: str | None) -> None:
    """Skip a test whose tool (a browser, network namespaces...) is missing,
    with the reason; under CI (``$CI`` set) fail instead: CI must provide it."""
    import pytest

    if not missing:
        return
    if os.environ.get("CI"):
        pytest.fail(f"CI must provide this: {missing} (.ci/run installs it)", pytrace=False)
    pytest.skip(missing)
