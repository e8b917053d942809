"""``liptrack sim`` (and ``python -m simrobot``): the robot emulator's command line."""

from __future__ import annotations

import argparse
from dataclasses import replace

from liptrack.cliargs import add_common, config_from_args, stop_on_signals
from liptrack.config import ConfigError


def _sim_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sim",
        help="run the robot emulator (MuJoCo) on Zenoh",
        description="Run the HRP-4C-class robot emulator, serving sensors and taking "
        "joint commands over Zenoh at a fixed 5 ms tick.",
    )
    add_common(p)
    p.add_argument("--mode", choices=["lockstep", "realtime"], help="tick mode (default from config: lockstep)")
    p.add_argument("--terrain", help="flat | slope:DEG | cross:DEG | rough:AMPLITUDE_M:SEED")
    p.add_argument("--seed", type=int, help="seed of the sensor noise and of the realistic plant's errors")
    p.add_argument(
        "--plant",
        choices=["realistic", "ideal"],
        help="realistic (default: delay, model mismatch, sensor drift, motor limits) or ideal",
    )
    p.add_argument("--noise", type=float, metavar="K", help="scale all sensor noise by K (0 = noiseless)")
    p.add_argument("--watchdog", type=float, metavar="S", help="command watchdog, s (default 0.1)")
    p.add_argument("--no-truth", action="store_true", help="do not publish ground truth")
    p.add_argument(
        "--push",
        action="append",
        default=[],
        metavar="AT_S:FX,FY,FZ:DUR_S",
        help="push the pelvis at robot time AT_S (repeatable)",
    )
    g = p.add_argument_group("network trouble on the sensor topic (reliability tests)")
    g.add_argument("--net-drop", type=float, metavar="P", help="drop this fraction of sensor messages")
    g.add_argument("--net-delay", type=float, metavar="S", help="delay sensor messages by S seconds")
    g.add_argument("--net-jitter", type=float, metavar="S", help="+- jitter on the delay, s")
    g.add_argument("--net-dup", type=float, metavar="P", help="duplicate this fraction")
    g.add_argument("--net-reorder", type=float, metavar="P", help="reorder this fraction")
    p.set_defaults(func=_sim_run)


def _sim_run(args: argparse.Namespace) -> int:
    from simrobot.service import main

    cfg = config_from_args(args)
    s = cfg.sim
    if args.mode:
        s = replace(s, mode=args.mode)
    if args.terrain:
        s = replace(s, terrain=args.terrain)
    if args.seed is not None:
        s = replace(s, seed=args.seed)
    if args.plant:
        s = replace(s, plant=args.plant)
    if args.noise is not None:
        s = replace(s, noise=s.noise.scaled(args.noise))
    if args.watchdog is not None:
        s = replace(s, watchdog_s=args.watchdog)
    if args.no_truth:
        s = replace(s, publish_truth=False)
    if args.push:
        from liptrack.config import PushConfig, parse_push

        try:
            pushes = [parse_push(p) for p in args.push]
        except ValueError as e:
            raise ConfigError(str(e)) from None
        s = replace(s, pushes=s.pushes + tuple(PushConfig(at_s=a, force_n=f, duration_s=d) for a, f, d in pushes))
    nf = s.net_faults
    for opt, field_ in (
        ("net_drop", "drop"),
        ("net_delay", "delay_s"),
        ("net_jitter", "jitter_s"),
        ("net_dup", "duplicate"),
        ("net_reorder", "reorder"),
    ):
        v = getattr(args, opt)
        if v is not None:
            nf = replace(nf, **{field_: v})
    nf.validate()
    s = replace(s, net_faults=nf)
    s.validate()
    return main(replace(cfg, sim=s), stop_on_signals())


add_parser = _sim_parser
