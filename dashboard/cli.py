"""``liptrack dashboard`` (and ``python -m dashboard``): the web dashboard's command line."""

from __future__ import annotations

import argparse
from dataclasses import replace

from liptrack.cliargs import add_common, config_from_args, stop_on_signals


def _dashboard_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "dashboard",
        help="serve the web dashboard (Viser)",
        description="Serve the browser dashboard: live 3D robot, ZMP/CoM, plots, gain tuning, actions and "
        "session replay. Loopback only unless --host; then actions need the write token.",
    )
    add_common(p)
    p.add_argument("--port", type=int, help="TCP port (default 8080); fails if busy")
    p.add_argument("--host", help="interface to serve on (default 127.0.0.1)")
    p.add_argument("--token", help="write token for actions (or $LIPTRACK_TOKEN / dashboard.token)")
    p.set_defaults(func=_dashboard_run)


def _dashboard_run(args: argparse.Namespace) -> int:
    from dashboard.app import main

    cfg = config_from_args(args)
    d = cfg.dashboard
    if args.port is not None:
        d = replace(d, port=args.port)
    if args.host:
        d = replace(d, host=args.host)
    if args.token:
        d = replace(d, token=args.token)
    d.validate()

    def ready(url: str) -> None:
        print(f"dashboard: {url}", flush=True)

    return main(replace(cfg, dashboard=d), stop_on_signals(), ready)


add_parser = _dashboard_parser
