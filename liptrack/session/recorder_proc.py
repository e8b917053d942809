"""Starting the recorder as a process (used by ``liptrack run`` and ``liptrack up``)."""

from __future__ import annotations

import os
import subprocess
import sys


def spawn_recorder(
    robot: str, endpoint: str, out: str, quiet: bool = True, config: str | None = None
) -> subprocess.Popen:
    args = [
        sys.executable,
        "-m",
        "liptrack.cli",
        "record",
        "--robot",
        robot,
        "--endpoint",
        endpoint,
        "--out",
        out,
        "-q",
    ]
    if config:
        args += ["--config", config]
    # the recorder stops (and finishes its file) when its supervisor dies: see liptrack.cliargs.PARENT_ENV
    env = dict(os.environ, PYTHONUNBUFFERED="1", LIPTRACK_PARENT_PID=str(os.getpid()))
    return subprocess.Popen(
        args,
        env=env,
        stdout=subprocess.DEVNULL if quiet else None,
        stderr=subprocess.PIPE if quiet else None,
        start_new_session=True,
    )
