"""``liptrack run`` (one headless scenario), ``up`` (the whole system) and ``router``."""

from __future__ import annotations

import argparse
import math
import sys

from liptrack.cliargs import add_common, config_from_args, stop_on_signals


def _run_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run",
        help="run one scenario headless (lockstep) and print its figures",
        description="Start the emulator and the controller as separate processes talking over "
        "Zenoh in lockstep, play a scenario, and judge it from the emulator's ground truth.",
    )
    p.add_argument("--scenario", default="walk", choices=["stand", "walk", "turn", "pavement"])
    p.add_argument("--stabilizer", choices=["on", "off"], default="on")
    p.add_argument("--terrain", default="flat", help="flat | slope:DEG | cross:DEG | rough:AMPLITUDE_M:SEED")
    p.add_argument(
        "--push",
        action="append",
        default=[],
        metavar="AT_S:FX,FY,FZ:DUR_S",
        help="push the pelvis (N, world) at AT_S s after the pattern starts (repeatable)",
    )
    p.add_argument(
        "--seed", type=int, default=0, help="seed of the sensor noise and of the realistic plant's model mismatch"
    )
    p.add_argument(
        "--plant",
        choices=["realistic", "ideal"],
        help="robot emulator's plant (default from config: realistic)",
    )
    p.add_argument("--duration", type=float, help="robot seconds after the pattern starts (default: pattern + 2 s)")
    p.add_argument("--record", metavar="FILE.mcap", help="record the session to this MCAP file")
    p.add_argument("--steps", type=int, help="number of steps of the walking pattern")
    p.add_argument(
        "--gait",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="walking-pattern parameter before the start, e.g. --gait double_support_ratio=0.3 "
        "(repeatable; names: " + ", ".join(_gait_names()) + ")",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="controller parameter before the start, e.g. --set k_c=3 (repeatable)",
    )
    p.add_argument("--config", metavar="FILE")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("-v", "--verbose", action="count", default=0)
    p.set_defaults(func=_run_run, quiet=True)


def _gait_names() -> list[str]:
    """The numeric fields of the walking pattern's GaitParams (what --gait accepts)."""
    from dataclasses import fields

    from controller.motion.footsteps import GaitParams

    return [f.name for f in fields(GaitParams) if f.type in ("float", "int", float, int)]


def parse_gait(items: list[str], scenario: str, steps: int | None = None) -> dict[str, float]:
    """``--gait NAME=VALUE`` items (and ``--steps``) as the pattern's overrides,
    checked against the scenario's gait as the controller checks a start
    (:func:`controller.motion.pattern.gait_overrides`): ValueError naming the field."""
    from controller.motion.pattern import gait_overrides

    names = _gait_names()
    out: dict[str, float] = {}
    for it in items:
        if "=" not in it:
            raise ValueError(f"--gait {it!r}: expected NAME=VALUE")
        k, v = (x.strip() for x in it.split("=", 1))
        if k not in names:
            raise ValueError(f"--gait {k}: unknown pattern parameter; accepted: {', '.join(names)}")
        try:
            x = float(v)
        except ValueError:
            raise ValueError(f"--gait {k}: expected a number, got {v!r}") from None
        if not math.isfinite(x) or (k == "steps" and x != int(x)):
            raise ValueError(f"--gait {k}: expected a finite {'whole ' if k == 'steps' else ''}number, got {v!r}")
        out[k] = x
    if steps is not None:
        if "steps" in out:
            raise ValueError("give the number of steps once (--steps or --gait steps=N)")
        out["steps"] = float(steps)
    try:
        gait_overrides(scenario, out)  # the controller's own check
    except ValueError as e:
        raise ValueError(f"--gait: {e}") from None
    return out


def parse_set(items: list[str]) -> dict[str, object]:
    import json

    out: dict[str, object] = {}
    for it in items:
        if "=" not in it:
            raise ValueError(f"--set {it!r}: expected NAME=VALUE")
        k, v = it.split("=", 1)
        try:
            out[k.strip()] = json.loads(v)
        except json.JSONDecodeError:
            out[k.strip()] = v
    return out


def _run_run(args: argparse.Namespace) -> int:
    import json

    from liptrack.config import parse_push
    from liptrack.lab.run import RunOptions, run_scenario
    from liptrack.terrain_spec import parse_terrain

    try:
        parse_terrain(args.terrain)
        pushes = [parse_push(s) for s in args.push]
        gains = parse_set(args.set)
        overrides = parse_gait(args.gait, args.scenario, args.steps)
    except ValueError as e:
        print(f"liptrack run: {e}", file=sys.stderr)
        return 2
    opts = RunOptions(
        scenario=args.scenario,
        stabilizer=args.stabilizer == "on",
        terrain=args.terrain,
        pushes=pushes,
        seed=args.seed,
        plant=args.plant,
        duration=args.duration,
        record=args.record,
        config=args.config,
        overrides=overrides,
        gains=gains,
        quiet=args.verbose == 0,
    )
    res = run_scenario(opts)
    d = res.as_dict()
    if args.json:
        print(json.dumps(d))
    else:
        from rich.console import Console
        from rich.table import Table

        t = Table(title=f"liptrack run: {res.scenario}, stabilizer {'on' if res.stabilizer else 'off'}, {res.terrain}")
        t.add_column("figure")
        t.add_column("value", justify="right")
        for k, v in d.items():
            t.add_row(k, f"{v:.4g}" if isinstance(v, float) else str(v))
        Console().print(t)
    return 0 if res.ok else 1


def _up_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "up",
        help="start emulator, controller, recorder and dashboard (realtime)",
        description="Start the whole system on loopback in real time: emulator, controller, session "
        "recorder and dashboard, as separate processes. Ctrl-C stops them all.",
    )
    add_common(p)
    p.add_argument("--dashboard-port", type=int, default=8080)
    p.add_argument("--autostart", default="", help="built-in pattern to start once standing (e.g. walk)")
    p.add_argument("--record", metavar="FILE.mcap", help="session file (default sessions/<time>.mcap)")
    p.add_argument("--no-record", action="store_true")
    p.add_argument("--no-dashboard", action="store_true")
    p.add_argument("--terrain", help="flat | slope:DEG | cross:DEG | rough:AMPLITUDE_M:SEED")
    p.set_defaults(func=_up_run)


def _up_run(args: argparse.Namespace) -> int:
    from liptrack.lab.up import UpOptions, main

    cfg = config_from_args(args)
    if args.autostart:
        from controller.motion.pattern import BUILTIN

        if args.autostart not in BUILTIN:
            print(f"liptrack up: --autostart must be one of {', '.join(BUILTIN)}", file=sys.stderr)
            return 2
    opts = UpOptions(
        config=args.config,
        dashboard_port=args.dashboard_port,
        autostart=args.autostart,
        record=args.record,
        no_record=args.no_record,
        no_dashboard=args.no_dashboard,
        terrain=args.terrain,
    )
    return main(cfg, opts, stop_on_signals())


def _router_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "router",
        help="run a Zenoh router (where zenohd is not installed)",
        description="A Zenoh router from the Zenoh library: point services at it with "
        "--connect tcp/HOST:PORT or $LIPTRACK_CONNECT. Loopback only by default.",
    )
    p.add_argument(
        "--listen",
        action="append",
        default=[],
        metavar="LOCATOR",
        help="listen endpoint (default tcp/127.0.0.1:7447; repeatable)",
    )
    p.add_argument("--connect", action="append", default=[], metavar="LOCATOR", help="another router to join")
    p.add_argument("--zenoh-config", metavar="FILE", help="a Zenoh JSON5 config (TLS, access control) applied first")
    p.add_argument("-v", "--verbose", action="count", default=0)
    p.add_argument("-q", "--quiet", action="store_true")
    p.set_defaults(func=_router_run)


def _router_run(args: argparse.Namespace) -> int:
    from liptrack.router import main

    return main(args.listen or ["tcp/127.0.0.1:7447"], args.connect, stop_on_signals(), args.zenoh_config)


COMMANDS = [_up_parser, _run_parser, _router_parser]
