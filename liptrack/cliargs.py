"""The command-line conventions every service shares, and the process entry.

Each service (``controller``, ``simrobot``, ``dashboard``) declares its own
subcommand with these helpers (``--config``, ``--robot``, ``--endpoint``,
``--connect``, ``--zenoh-config``, ``-v``/``-q``), builds a
:class:`~liptrack.config.Config` with :func:`config_from_args`, and calls its
``main(config, stop)``; argument parsing never lives in ``main``, so tests can
call ``main`` directly. :func:`run_command` is the process entry of the
``liptrack`` command and of ``python -m controller|simrobot|dashboard``.
"""

from __future__ import annotations

import argparse
import logging
import os
import signal
import sys
import threading
from collections.abc import Callable, Sequence
from dataclasses import replace

from liptrack.config import Config, ConfigError, NetworkConfig, load_config

log = logging.getLogger("liptrack")

AddParser = Callable[[argparse._SubParsersAction], None]
"""A command family: adds its subcommand(s), each with ``set_defaults(func=...)``."""

PARENT_ENV = "LIPTRACK_PARENT_PID"
"""Set by a supervisor (``liptrack run``, a batch trial on Ray) for the services it
starts: they stop when that process dies, even by SIGKILL (Linux)."""

VALUE_OPTIONS = {"--poles", "--push", "--terrain", "--k"}
"""Options whose value may start with '-' (``--poles -13,-3,omega``)."""


def setup_logging(verbose: int = 0) -> None:
    level = logging.DEBUG if verbose > 1 else logging.INFO if verbose >= 0 else logging.WARNING
    logging.basicConfig(
        level=level,
        format="%(asctime)s %(name)s %(levelname)s %(message)s",
        datefmt="%H:%M:%S",
        stream=sys.stderr,
    )


def stop_on_signals() -> threading.Event:
    """An event set by SIGINT or SIGTERM (the services poll it)."""
    stop = threading.Event()
    fired: list[int] = []

    def handler(signum: int, _frame: object) -> None:
        # The handler runs in the main thread between two bytecodes, possibly
        # while that thread holds the event's lock (in stop.wait) or inside an
        # earlier handler's stop.set(): setting it here could deadlock on the
        # event's non-reentrant lock. Set it from a thread of its own instead.
        # (Logging here could also meet the main thread inside a write.)
        # A burst of signals runs handlers nested in this one, at its own
        # bytecodes: the first claims the stop at once with a plain flag, so
        # the others return before they start threads of their own (they did,
        # up to a RecursionError, while the first one's thread was starting).
        if fired or stop.is_set():
            return
        fired.append(signum)

        def set_stop() -> None:
            if not stop.is_set():
                log.info("signal %d: stopping", signum)
                stop.set()

        threading.Thread(target=set_stop, name="stop-on-signal", daemon=True).start()

    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)
    return stop


def add_network(p: argparse.ArgumentParser | argparse._ArgumentGroup, what: str = "also connect to") -> None:
    """--connect and --zenoh-config: how to reach other hosts (see :func:`network_from_args`)."""
    p.add_argument(
        "--connect",
        metavar="LOCATOR",
        action="append",
        default=[],
        help=f"{what} this Zenoh endpoint, e.g. tcp/HOST:7447 (repeatable; or $LIPTRACK_CONNECT)",
    )
    p.add_argument("--zenoh-config", metavar="FILE", help="a Zenoh JSON5 config (TLS, access control) applied first")


def add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", metavar="FILE", help="TOML config (default: config/liptrack.toml)")
    p.add_argument("--robot", help="robot name: keys under liptrack/<robot>")
    p.add_argument("--endpoint", metavar="LOCATOR", help="Zenoh meeting endpoint (default tcp/127.0.0.1:7447)")
    add_network(p)
    p.add_argument("-v", "--verbose", action="count", default=0)
    p.add_argument("-q", "--quiet", action="store_true")


def network_from_args(cfg: Config, args: argparse.Namespace) -> NetworkConfig:
    """The config's network with the command line's --robot, --endpoint,
    --connect and --zenoh-config (those the command has) applied, validated."""
    net = cfg.network
    if getattr(args, "robot", None):
        net = replace(net, robot=args.robot)
    if getattr(args, "endpoint", None):
        net = replace(net, endpoint=args.endpoint)
    if args.connect:
        net = replace(net, connect=net.connect + tuple(args.connect))
    if getattr(args, "zenoh_config", None):
        net = replace(net, zenoh_config=args.zenoh_config)
    net.validate()
    return net


def config_from_args(args: argparse.Namespace) -> Config:
    cfg = load_config(args.config)
    return replace(cfg, network=network_from_args(cfg, args))


def build_parser(families: Sequence[AddParser]) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="liptrack",
        description="liptrack: the walking stabilizer of Kajita et al. (IROS 2010) on an "
        "HRP-4C-class humanoid in MuJoCo, over Zenoh.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for add in families:
        add(sub)
    return parser


def join_negative_values(argv: list[str]) -> list[str]:
    """Let ``--poles -13,-3,omega`` through argparse (a value starting with '-')."""
    out: list[str] = []
    i = 0
    while i < len(argv):
        a = argv[i]
        if a in VALUE_OPTIONS and i + 1 < len(argv) and argv[i + 1].startswith("-"):
            out.append(f"{a}={argv[i + 1]}")
            i += 2
            continue
        out.append(a)
        i += 1
    return out


def _terminate(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def die_with_parent() -> None:
    """With ``$LIPTRACK_PARENT_PID`` set: stop (SIGTERM) when that parent dies (Linux)."""
    want = os.environ.pop(PARENT_ENV, None)
    if not want or not sys.platform.startswith("linux"):
        return
    import ctypes

    PR_SET_PDEATHSIG = 1
    try:
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
    except (OSError, AttributeError):
        return
    if str(os.getppid()) != want:  # the parent died before prctl
        os.kill(os.getpid(), signal.SIGTERM)


def run_command(families: Sequence[AddParser], argv: list[str] | None = None) -> int:
    """Parse ``argv`` (default ``sys.argv[1:]``) with these command families and
    run the chosen command: exit status 2 on a config error, 130 on Ctrl-C."""
    die_with_parent()
    parser = build_parser(families)
    args = parser.parse_args(join_negative_values(list(sys.argv[1:] if argv is None else argv)))
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    setup_logging(-1 if getattr(args, "quiet", False) else getattr(args, "verbose", 0))
    # SIGTERM as Ctrl-C, so that every command stops the processes it started
    # (services replace this with their own stop event)
    signal.signal(signal.SIGTERM, _terminate)
    try:
        return int(args.func(args) or 0)
    except ConfigError as e:
        print(f"liptrack: config error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
