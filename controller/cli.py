"""The ``liptrack`` command: one console script, one subcommand per service or tool.

Each subcommand parses its arguments into a :class:`~controller.config.Config`
(or its own options) and calls the service's ``main(config)``; argument
parsing never lives in ``main`` itself, so tests can call ``main`` directly.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator
from dataclasses import replace
from typing import Any

from .config import Config, ConfigError, NetworkConfig, load_config

log = logging.getLogger("liptrack")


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

    def handler(signum: int, _frame: object) -> None:
        log.info("signal %d: stopping", signum)
        stop.set()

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


# ---------------------------------------------------------------- liptrack sim
def _sim_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sim",
        help="run the robot emulator (MuJoCo) on Zenoh",
        description="Run the HRP-4C-class robot emulator, serving sensors and taking "
        "joint commands over Zenoh at a fixed 5 ms tick.",
    )
    add_common(p)
    p.add_argument("--mode", choices=["lockstep", "realtime"], help="tick mode (default from config: lockstep)")
    p.add_argument("--terrain", help="flat | slope:DEG | rough:AMPLITUDE_M:SEED")
    p.add_argument("--seed", type=int, help="sensor-noise seed")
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
    if args.noise is not None:
        s = replace(s, noise=s.noise.scaled(args.noise))
    if args.watchdog is not None:
        s = replace(s, watchdog_s=args.watchdog)
    if args.no_truth:
        s = replace(s, publish_truth=False)
    if args.push:
        from .config import PushConfig
        from .run import parse_push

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


# -------------------------------------------------------------- liptrack gains
def _gains_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "gains",
        help="LIPM tracking gains K by pole placement (eqs. 25-27)",
        description="Compute the state feedback K = [k1, k2, k3] of eq. (26) that places the poles of "
        "A - B K (eq. 27) for the LIPM with ZMP delay (eq. 25). 'omega' stands for -omega_c = "
        "-sqrt(g/z_c), the pendulum's stable pole.",
    )
    p.add_argument("--zc", type=float, default=0.87, help="CoM height z_c, m (default 0.87)")
    p.add_argument("--tp", type=float, default=0.05, help="ZMP delay T_p, s (default 0.05)")
    p.add_argument("--poles", default="-13,-3,omega", help="three poles, e.g. -13,-3,omega or -3+2j,-3-2j,-10")
    p.add_argument("--g", type=float, default=9.81, help="gravity, m/s^2")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_gains_run)


def _gains_run(args: argparse.Namespace) -> int:
    import json
    import math

    from .lipm import omega
    from .tracking import GainError, closed_loop_poles, parse_poles, tracking_gains

    try:
        if not (math.isfinite(args.zc) and args.zc > 0):
            raise GainError(f"--zc must be a positive number of metres, got {args.zc}")
        if not (math.isfinite(args.tp) and args.tp > 0):
            raise GainError(f"--tp must be a positive number of seconds, got {args.tp}")
        poles = parse_poles(args.poles, args.zc, args.g)
        K = tracking_gains(args.zc, args.tp, poles, args.g)
    except GainError as e:
        print(f"liptrack gains: {e}", file=sys.stderr)
        return 2
    cl = closed_loop_poles(K, args.zc, args.tp, args.g)

    def cj(z: complex) -> float | list[float]:
        return float(z.real) if abs(z.imag) < 1e-12 else [float(z.real), float(z.imag)]

    out = {
        "K": [float(k) for k in K],
        "poles": [cj(p) for p in poles],
        "closed_loop_poles": [cj(p) for p in cl],
        "omega_c": omega(args.zc, args.g),
        "z_c": args.zc,
        "T_p": args.tp,
    }
    if args.json:
        print(json.dumps(out))
    else:
        print(f"z_c = {args.zc} m, T_p = {args.tp} s, omega_c = {out['omega_c']:.4f} rad/s")
        print("poles: " + ", ".join(str(p) for p in out["poles"]))
        print(f"K = [{K[0]:.6g}, {K[1]:.6g}, {K[2]:.6g}]")
    return 0


# --------------------------------------------------------- liptrack controller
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
    from .daemon import main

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


# ---------------------------------------------------------------- liptrack run
def _run_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run",
        help="run one scenario headless (lockstep) and print its figures",
        description="Start the emulator and the controller as separate processes talking over "
        "Zenoh in lockstep, play a scenario, and judge it from the emulator's ground truth.",
    )
    p.add_argument("--scenario", default="walk", choices=["stand", "walk", "turn", "pavement"])
    p.add_argument("--stabilizer", choices=["on", "off"], default="on")
    p.add_argument("--terrain", default="flat", help="flat | slope:DEG | rough:AMPLITUDE_M:SEED")
    p.add_argument(
        "--push",
        action="append",
        default=[],
        metavar="AT_S:FX,FY,FZ:DUR_S",
        help="push the pelvis (N, world) at AT_S s after the pattern starts (repeatable)",
    )
    p.add_argument("--seed", type=int, default=0, help="sensor-noise seed")
    p.add_argument("--duration", type=float, help="robot seconds after the pattern starts (default: pattern + 2 s)")
    p.add_argument("--record", metavar="FILE.mcap", help="record the session to this MCAP file")
    p.add_argument("--steps", type=int, help="number of steps of the walking pattern")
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

    from simrobot.terrain import parse_terrain

    from .run import RunOptions, parse_push, run_scenario

    try:
        parse_terrain(args.terrain)
        pushes = [parse_push(s) for s in args.push]
        gains = parse_set(args.set)
    except ValueError as e:
        print(f"liptrack run: {e}", file=sys.stderr)
        return 2
    opts = RunOptions(
        scenario=args.scenario,
        stabilizer=args.stabilizer == "on",
        terrain=args.terrain,
        pushes=pushes,
        seed=args.seed,
        duration=args.duration,
        record=args.record,
        config=args.config,
        overrides={"steps": args.steps} if args.steps else {},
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


# ------------------------------------------------------------ liptrack pattern
def _pattern_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "pattern",
        help="generate, save and check walking patterns",
        description="Generate a built-in walking pattern (stand, walk, turn, pavement) and write "
        "it in the liptrack-pattern CSV format, or check a pattern file.",
    )
    p.add_argument("name", nargs="?", help="built-in pattern: stand, walk, turn, pavement")
    p.add_argument("--out", metavar="FILE", help="write the pattern here (CSV)")
    p.add_argument("--check", metavar="FILE", help="check this pattern file instead")
    for opt, typ, hlp in (
        ("steps", int, "number of steps"),
        ("step-length", float, "m"),
        ("step-period", float, "s"),
        ("double-support-ratio", float, "0..1"),
        ("step-width", float, "m"),
        ("foot-height", float, "m"),
        ("turn-deg", float, "deg"),
    ):
        p.add_argument(f"--{opt}", type=typ, help=hlp)
    p.add_argument("--duration", type=float, help="stand: length, s")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_pattern_run)


def _pattern_run(args: argparse.Namespace) -> int:
    import json

    from .kinematics import Kinematics
    from .pattern import BUILTIN
    from .pattern_check import check_pattern
    from .pattern_io import PatternFileError, builtin_cached, load_csv, save_csv

    kin = Kinematics()
    if args.check:
        try:
            pat = load_csv(args.check)
        except PatternFileError as e:
            print(f"liptrack pattern: {e}", file=sys.stderr)
            return 2
    else:
        if args.name not in BUILTIN:
            print(f"liptrack pattern: give a built-in name ({', '.join(BUILTIN)}) or --check FILE", file=sys.stderr)
            return 2
        ov = {
            k: getattr(args, k)
            for k in (
                "steps",
                "step_length",
                "step_period",
                "double_support_ratio",
                "step_width",
                "foot_height",
                "turn_deg",
            )
            if getattr(args, k) is not None
        }
        try:
            pat = builtin_cached(args.name, kin, duration_s=args.duration, **ov)
        except ValueError as e:
            print(f"liptrack pattern: {e}", file=sys.stderr)
            return 2
        if args.out:
            save_csv(pat, args.out)
    rep = check_pattern(pat, kin)
    d = rep.as_dict()
    d["duration_s"] = pat.duration
    d["steps"] = len(pat.footsteps)
    if args.out:
        d["file"] = args.out
    if args.json:
        print(json.dumps(d))
    else:
        print(
            f"{pat.name}: {pat.n} samples ({pat.duration:.2f} s), {len(pat.footsteps)} steps"
            + (f", written to {args.out}" if args.out else "")
        )
        print(f"  ZMP margin in the support polygon: {rep.zmp_min_margin_m * 1000:.1f} mm (min)")
        print(f"  LIPM equation error: max {rep.lipm_max_err_m * 1000:.1f} mm, rms {rep.lipm_rms_err_m * 1000:.1f} mm")
        print(
            f"  whole-body ZMP error: max {rep.multibody_max_err_m * 1000:.1f} mm, "
            f"rms {rep.multibody_rms_err_m * 1000:.1f} mm"
        )
        print(f"  lowest sole corner: {rep.floor_min_z_m * 1000:.2f} mm; FK error {rep.fk_max_err:.1e}")
        print("  OK" if rep.ok else "  FAILED: " + "; ".join(rep.failures))
    return 0 if rep.ok else 1


# ------------------------------------------------- record / recover / replay
def _record_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "record",
        help="record the robot's namespace to an MCAP session file",
        description="Subscribe to everything under liptrack/<robot> and write it to MCAP, with "
        "Foxglove 3D channels, metadata and the robot model. Stops on Ctrl-C.",
    )
    add_common(p)
    p.add_argument("--out", metavar="FILE.mcap", help="session file (default: sessions/<start time>.mcap)")
    p.set_defaults(func=_record_run)


def _record_run(args: argparse.Namespace) -> int:
    from .recorder import main

    cfg = config_from_args(args)
    return main(cfg, args.out, stop_on_signals())


def _recover_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "recover",
        help="rebuild a complete MCAP file from one a killed recorder left",
        description="Read every complete chunk of a truncated session file and write a complete, indexed MCAP file.",
    )
    p.add_argument("file")
    p.add_argument("--out", metavar="FILE", help="output (default: FILE with .recovered.mcap)")
    p.set_defaults(func=_recover_run)


def _recover_run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from .recorder import SessionFileError, recover

    out = args.out or str(Path(args.file).with_suffix(".recovered.mcap"))
    try:
        counts = recover(args.file, out)
    except SessionFileError as e:
        print(f"liptrack recover: {e}", file=sys.stderr)
        return 2
    print(f"{out}: {sum(counts.values())} messages on {len(counts)} topics")
    return 0


def _replay_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "replay",
        help="replay a session onto Zenoh, or summarise it",
        description="Republish a recorded session's messages under the same keys (or another "
        "robot namespace) with the original timing, or print its summary.",
    )
    add_common(p)
    p.add_argument("file")
    p.add_argument("--speed", type=float, default=1.0)
    p.add_argument("--start", type=float, help="from this many seconds into the session")
    p.add_argument("--end", type=float, help="up to this many seconds into the session")
    p.add_argument("--namespace", help="publish under liptrack/<NAMESPACE> instead of the recorded robot")
    p.add_argument("--summary", action="store_true", help="print the session's facts instead of replaying")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_replay_run)


def _replay_run(args: argparse.Namespace) -> int:
    import json

    from .recorder import SessionFileError
    from .replay import replay, summary

    try:
        if args.summary:
            d = summary(args.file)
            if args.json:
                print(json.dumps(d))
            else:
                for k, v in d.items():
                    print(f"{k}: {v}")
            return 0
        if not 0 < args.speed < 1000:
            print("liptrack replay: --speed must be in (0, 1000)", file=sys.stderr)
            return 2
        from .net import open_session

        cfg = config_from_args(args)
        stop = stop_on_signals()
        with open_session(cfg.network) as session:
            n = replay(args.file, session, args.speed, args.start, args.end, args.namespace, stop)
        print(f"replayed {n} messages")
        return 0
    except SessionFileError as e:
        print(f"liptrack replay: {e}", file=sys.stderr)
        return 2


def _export_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("export", help="export one topic of a session to CSV")
    p.add_argument("file")
    p.add_argument("--topic", required=True, help="key expression, or its end such as ctrl/telemetry")
    p.add_argument("--csv", required=True, metavar="OUT")
    p.set_defaults(func=_export_run)


def _export_run(args: argparse.Namespace) -> int:
    from .recorder import SessionFileError
    from .replay import export_csv

    try:
        n = export_csv(args.file, args.topic, args.csv)
    except SessionFileError as e:
        print(f"liptrack export: {e}", file=sys.stderr)
        return 2
    print(f"{args.csv}: {n} rows")
    return 0


# ---------------------------------------------------------- liptrack dashboard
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


# ------------------------------------------------------------------ liptrack up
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
    p.add_argument("--terrain", help="flat | slope:DEG | rough:AMPLITUDE_M:SEED")
    p.set_defaults(func=_up_run)


def _up_run(args: argparse.Namespace) -> int:
    from .up import UpOptions, main

    cfg = config_from_args(args)
    if args.autostart:
        from .pattern import BUILTIN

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


# ---------------------------------------------------------- liptrack experiment
def _experiment_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "experiment",
        help="reproduce one of the paper's experiments (lockstep, recorded, plots)",
        description="Run an experiment of the paper in lockstep (emulator and controller processes), "
        "record its sessions under DIR/sessions, write DIR/NAME.json and PNG plots.",
    )
    p.add_argument("name", choices=["step-response", "walk", "turn", "pavement", "push-sweep", "all"])
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--workers", type=int, default=1, metavar="N", help="push-sweep: trials in parallel on this machine (0: none)"
    )
    p.add_argument("--short", action="store_true", help="a quick, rough version (fewer steps, coarse sweep)")
    g = p.add_argument_group(
        "push-sweep on other hosts",
        "Trials also run on every `liptrack worker` found on the Zenoh network, e.g. through a router: "
        "liptrack experiment push-sweep --remote --connect tcp/ROUTER:7447 --workers 0",
    )
    g.add_argument("--remote", action="store_true", help="use the workers on the Zenoh network too")
    add_network(g, "reach the workers through")
    g.add_argument("--min-workers", type=int, default=1, metavar="N", help="wait for N workers before starting")
    g.add_argument("--wait", type=float, default=15.0, metavar="S", help="how long to wait for them, s")
    g.add_argument("--config", metavar="FILE", help="TOML config (network settings)")
    p.set_defaults(func=_experiment_run)


def _experiment_run(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from .experiments import run_experiment

    console = Console(stderr=True)
    with Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        TextColumn("{task.percentage:>3.0f}%"),
        TimeElapsedColumn(),
        console=console,
        transient=args.json,
    ) as prog:
        tasks: dict[str, int] = {}

        def progress(name: str, frac: float) -> None:
            if name not in tasks:
                tasks[name] = prog.add_task(name, total=1.0)
            prog.update(tasks[name], completed=frac)

        try:
            with _trial_pool(args) as pool:
                figs = run_experiment(args.name, Path(args.out), args.seed, progress, args.workers, args.short, pool)
        except (RuntimeError, ValueError) as e:
            print(f"liptrack experiment: {e}", file=sys.stderr)
            return 1
    if args.json:
        print(json.dumps(figs, default=float))
    else:
        _print_figures(args.name, figs)
        print(f"figures and plots in {args.out}")
    return 0


@contextlib.contextmanager
def _trial_pool(args: argparse.Namespace) -> Iterator[Any]:
    """push-sweep's slots: ``--workers`` local pairs, plus the network's workers with ``--remote``."""
    if args.workers < 0:
        raise ValueError("--workers must be >= 0")
    if not args.remote:
        if args.workers == 0:
            raise ValueError("--workers 0 needs --remote (someone has to run the trials)")
        yield None
        return
    from .net import open_session
    from .trials import TrialPool

    net = network_from_args(load_config(args.config), args)
    with open_session(net, listen=False) as session:
        pool = TrialPool(local=args.workers, session=session)
        try:
            n = pool.wait_for_workers(args.min_workers, args.wait)
            if n < args.min_workers:
                raise RuntimeError(
                    f"found {n} worker(s) on the network within {args.wait:.0f} s, wanted {args.min_workers}: "
                    "start `liptrack worker --connect tcp/ROUTER:7447` on the other hosts"
                )
            for w in pool.workers.values():
                print(f"worker {w.name} on {w.host}: {w.slots} slot(s)", file=sys.stderr)
            yield pool
        finally:
            pool.close()


def _print_figures(name: str, figs: dict) -> None:
    from rich.console import Console
    from rich.table import Table

    t = Table(title=f"liptrack experiment {name}")
    t.add_column("figure")
    t.add_column("value", justify="right")

    def add(prefix: str, d: dict) -> None:
        for k, v in d.items():
            if k in ("trials", "data"):
                continue
            if isinstance(v, dict):
                add(f"{prefix}{k}.", v)
            elif isinstance(v, list) and v and isinstance(v[0], dict):
                for i, row in enumerate(v):
                    add(f"{prefix}{k}[{i}].", row)
            else:
                t.add_row(prefix + k, f"{v:.4g}" if isinstance(v, float) else str(v))

    add("", figs)
    Console().print(t)


# ---------------------------------------------------------------- liptrack bench
def _bench_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "bench",
        help="measure compute, emulator cost, lockstep speed, realtime jitter",
        description="Benchmarks, side by side in one run. They never fail on timing.",
    )
    p.add_argument("--seconds", type=float, default=10.0, help="length of each realtime run, s")
    p.add_argument("--short", action="store_true", help="a quick, rough run")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_bench_run)


def _bench_run(args: argparse.Namespace) -> int:
    import json

    from rich.console import Console
    from rich.progress import Progress

    from .bench import run_bench

    with Progress(console=Console(stderr=True), transient=True) as prog:
        task = prog.add_task("bench", total=1.0)

        def progress(name: str, frac: float) -> None:
            prog.update(task, completed=frac, description=name)

        figs = run_bench(args.seconds, args.short, progress)
    if args.json:
        print(json.dumps(figs, default=float))
    else:
        _print_figures("bench", figs)
    return 0


# ---------------------------------------------------------------- liptrack soak
def _soak_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "soak",
        help="run the realtime system for a long time and report its health",
        description="Realtime emulator and controller with periodic walks, pushes and gain "
        "changes; reports late ticks over time, memory growth and lost messages.",
    )
    p.add_argument("--minutes", type=float, default=5.0)
    p.add_argument("--record", action="store_true", help="run the recorder too")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_soak_run)


def _soak_run(args: argparse.Namespace) -> int:
    import json

    from rich.console import Console
    from rich.progress import Progress

    from .soak import soak

    with Progress(console=Console(stderr=True), transient=True) as prog:
        task = prog.add_task("soak", total=1.0)
        res = soak(args.minutes, lambda f: prog.update(task, completed=f), args.record)
    if args.json:
        print(json.dumps(res))
    else:
        _print_figures("soak", {k: v for k, v in res.items() if k not in ("samples", "actions")})
    return 0


# -------------------------------------------------------------- liptrack router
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


def _worker_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "worker",
        help="run batch trials (push-sweep) for other machines",
        description="Join a Zenoh network (normally a router: --connect tcp/ROUTER:7447) and run the "
        "trials that `liptrack experiment push-sweep --remote` sends, each as an emulator+controller "
        "pair on this host. Listens on nothing.",
    )
    add_common(p)
    p.add_argument(
        "--slots", type=int, default=1, metavar="N", help="trials at once (default 1; about one per 2 cores)"
    )
    p.add_argument("--name", help="worker name (default HOSTNAME-PID)")
    p.set_defaults(func=_worker_run)


def _worker_run(args: argparse.Namespace) -> int:
    from .worker import main

    if args.slots < 1:
        print("liptrack worker: --slots must be >= 1", file=sys.stderr)
        return 2
    cfg = config_from_args(args)
    return main(cfg, args.name, args.slots, stop_on_signals())


def _router_run(args: argparse.Namespace) -> int:
    from .router import main

    return main(args.listen or ["tcp/127.0.0.1:7447"], args.connect, stop_on_signals(), args.zenoh_config)


COMMANDS: list[Callable[[argparse._SubParsersAction], None]] = [
    _up_parser,
    _sim_parser,
    _controller_parser,
    _run_parser,
    _experiment_parser,
    _bench_parser,
    _soak_parser,
    _router_parser,
    _worker_parser,
    _record_parser,
    _replay_parser,
    _recover_parser,
    _export_parser,
    _dashboard_parser,
    _pattern_parser,
    _gains_parser,
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="liptrack",
        description="liptrack: the walking stabilizer of Kajita et al. (IROS 2010) on an "
        "HRP-4C-class humanoid in MuJoCo, over Zenoh.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for add in COMMANDS:
        add(sub)
    return parser


def _join_negative_values(argv: list[str]) -> list[str]:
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


VALUE_OPTIONS = {"--poles", "--push", "--terrain", "--k"}


def _terminate(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


PARENT_ENV = "LIPTRACK_PARENT_PID"
"""Set by a supervisor (``liptrack run``, a worker's trial) for the services it
starts: they stop when that process dies, even by SIGKILL (Linux)."""


def _die_with_parent() -> None:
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


def main(argv: list[str] | None = None) -> int:
    _die_with_parent()
    parser = build_parser()
    args = parser.parse_args(_join_negative_values(list(sys.argv[1:] if argv is None else argv)))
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


if __name__ == "__main__":
    sys.exit(main())
