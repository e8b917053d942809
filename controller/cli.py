"""``liptrack controller`` (and ``python -m controller``): the stabilizer daemon's command line."""

from __future__ import annotations

import argparse
from dataclasses import replace

from liptrack.cliargs import add_common, config_from_args, stop_on_signals


def _controller_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "controller",
        help="run the stabilizer daemon on Zenoh",
        description="Run the controller daemon: the three-layer stabilizer of Kajita et al. "
        "(2010) answering every sensor tick of the robot with a joint command.",
    )
    add_common(p)
    p.add_argument("--mode", choices=["lockstep", "realtime"], help="lockstep (default) or realtime supervision")
    p.add_argument("--stabilizer", choices=["on", "off"], help="stabilizer on (default) or open loop")
    p.add_argument("--autostart", metavar="PATTERN", help="start this built-in pattern once standing")
    p.set_defaults(func=_controller_run)


def _controller_run(args: argparse.Namespace) -> int:
    from controller.daemon import main

    cfg = config_from_args(args)
    c = cfg.controller
    if args.mode:
        c = replace(c, mode=args.mode)
    if args.stabilizer:
        c = replace(c, gains=replace(c.gains, stabilizer=args.stabilizer == "on"))
    if args.autostart is not None:
        c = replace(c, autostart=args.autostart)
    c.validate()
    return main(replace(cfg, controller=c), stop_on_signals())


add_parser = _controller_parser
