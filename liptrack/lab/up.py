"""``liptrack up``: the whole system on this machine, in real time.

Starts the emulator first (it owns the meeting endpoint: the controller links
to it directly), then the session recorder, the controller and the dashboard,
as separate processes; prints where
the dashboard is; on Ctrl-C stops them, the recorder last so the session file
is complete.
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
from dataclasses import dataclass

from liptrack import wire
from liptrack.config import Config
from liptrack.lab.run import _wait_keys, default_record_path, spawn_meeting_sim, stop_procs
from liptrack.net import open_session


@dataclass
class UpOptions:
    config: str | None = None
    dashboard_port: int = 8080
    autostart: str = ""
    record: str | None = None
    no_record: bool = False
    no_dashboard: bool = False
    terrain: str | None = None


def _spawn(args: list[str]) -> subprocess.Popen:
    # the services stop with `liptrack up`, even if it is killed (liptrack.cliargs.PARENT_ENV)
    env = dict(os.environ, LIPTRACK_PARENT_PID=str(os.getpid()))
    return subprocess.Popen([sys.executable, "-m", "liptrack.cli", *args], start_new_session=True, env=env)


def warm_pattern(name: str, dt: float) -> bool:
    """Generate the built-in pattern ``name`` into the cache unless it is there
    (seconds of CPU on the first run): before the realtime services start, so
    the generation does not compete with their tick and the walk starts as
    soon as the robot stands. Returns True if it was generated now."""
    from controller.motion.pattern_worker import ensure_cached

    def say() -> None:
        print(f"generating the {name} pattern (first run only; about 10 s)...", flush=True)

    return ensure_cached(name, dt, {}, say)


def main(cfg: Config, opts: UpOptions, stop: threading.Event) -> int:
    net = cfg.network
    if opts.autostart:
        warm_pattern(opts.autostart, cfg.controller.dt)
        if stop.is_set():
            return 0
    keys = wire.Keys(net.robot)
    common = ["--robot", net.robot, "--endpoint", net.endpoint]
    for c in net.connect:
        common += ["--connect", c]
    if opts.config:
        common += ["--config", opts.config]
    procs: dict[str, subprocess.Popen] = {}
    # the emulator owns the meeting endpoint: the controller links to it
    # directly; this process only connects
    with open_session(net, listen=False) as session:
        sim = ["sim", *common, "--mode", "realtime", "-q"]
        if opts.terrain:
            sim += ["--terrain", opts.terrain]
        try:
            procs["sim"] = spawn_meeting_sim(session, ["liptrack.cli", *sim], False, keys)
        except RuntimeError as e:
            print(f"liptrack up: the emulator did not start: {e}", file=sys.stderr)
            return 1
        if not opts.no_record:
            out = opts.record or str(default_record_path(cfg.recorder.folder))
            procs["recorder"] = _spawn(["record", *common, "--out", out, "-q"])
            print(f"recording: {out}", flush=True)
            try:
                _wait_keys(session, {keys.alive_recorder}, [procs["recorder"]], 30.0, keys)
            except RuntimeError as e:
                print(f"liptrack up: the recorder did not start: {e}", file=sys.stderr)
        ctrl = ["controller", *common, "--mode", "realtime", "-q"]
        if opts.autostart:
            ctrl += ["--autostart", opts.autostart]
        procs["controller"] = _spawn(ctrl)
        if not opts.no_dashboard:
            procs["dashboard"] = _spawn(["dashboard", *common, "--port", str(opts.dashboard_port), "-q"])
            print(f"dashboard: http://127.0.0.1:{opts.dashboard_port}  (Ctrl-C stops everything)", flush=True)
        code = 0
        while not stop.is_set():
            stop.wait(0.5)
            for name, p in procs.items():
                if p.poll() is not None:
                    print(f"liptrack up: {name} exited with code {p.returncode}; stopping", file=sys.stderr)
                    stop.set()
                    code = 1
        stop_procs([p for n, p in procs.items() if n != "recorder"])
        if "recorder" in procs:
            stop_procs([procs["recorder"]], timeout=10.0)
    return code
