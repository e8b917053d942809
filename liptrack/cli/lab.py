"""``liptrack experiment``, ``bench``, ``soak`` and ``worker``: studies and measurements."""

from __future__ import annotations

import argparse
import contextlib
import sys
from collections.abc import Iterator
from typing import Any

from liptrack.cliargs import add_common, add_network, config_from_args, network_from_args, stop_on_signals
from liptrack.config import load_config


def _experiment_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "experiment",
        help="reproduce one of the paper's experiments (lockstep, recorded, plots)",
        description="Run an experiment of the paper in lockstep (emulator and controller processes), "
        "record its sessions under DIR/sessions, write DIR/NAME.json and PNG plots.",
    )
    p.add_argument("name", choices=["step-response", "walk", "turn", "pavement", "push-sweep", "robustness", "all"])
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--workers",
        type=int,
        default=1,
        metavar="N",
        help="push-sweep, robustness: trials in parallel on this machine (0: none)",
    )
    p.add_argument("--seeds", type=int, default=10, metavar="N", help="robustness: seeds SEED .. SEED+N-1 (default 10)")
    p.add_argument(
        "--plants",
        default="realistic",
        metavar="LIST",
        help="robustness: plants to run, comma-separated: realistic, ideal (default realistic)",
    )
    p.add_argument("--short", action="store_true", help="a quick, rough version (fewer steps, coarse sweep)")
    p.add_argument(
        "--apply",
        action="store_true",
        help="step-response: write the identified T_p into DIR/identified-gains.toml (load with --config) "
        "and plot the model before and after",
    )
    g = p.add_argument_group(
        "push-sweep on other hosts",
        "Trials also run on every `liptrack worker` found on the Zenoh network, e.g. through a router: "
        "liptrack experiment push-sweep --remote --connect tcp/ROUTER:7447 --workers 0",
    )
    g.add_argument("--remote", action="store_true", help="use the workers on the Zenoh network too")
    add_network(g, "reach the workers through")
    g.add_argument("--min-workers", type=int, default=1, metavar="N", help="wait for N workers before starting")
    g.add_argument("--wait", type=float, default=15.0, metavar="S", help="how long to wait for them, s")
    p.add_argument(
        "--config",
        metavar="FILE",
        help="TOML config for every run of the experiment (and the network settings); default config/liptrack.toml",
    )
    p.set_defaults(func=_experiment_run)


def _experiment_run(args: argparse.Namespace) -> int:
    import json
    import os
    from pathlib import Path

    if args.config:
        # every emulator and controller the experiment starts reads it ($LIPTRACK_CONFIG)
        load_config(args.config)  # a bad file is an error now, not in every run
        os.environ["LIPTRACK_CONFIG"] = str(Path(args.config).resolve())

    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from liptrack.lab.experiments import run_experiment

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
                figs = run_experiment(
                    args.name,
                    Path(args.out),
                    args.seed,
                    progress,
                    args.workers,
                    args.short,
                    pool,
                    args.seeds,
                    _plants(args.plants),
                    args.apply,
                )
        except (RuntimeError, ValueError) as e:
            print(f"liptrack experiment: {e}", file=sys.stderr)
            return 1
    if args.json:
        print(json.dumps(figs, default=float))
    else:
        _print_figures(args.name, figs)
        print(f"figures and plots in {args.out}")
    return 0


def _plants(text: str) -> tuple[str, ...]:
    out = tuple(p.strip() for p in text.split(",") if p.strip())
    bad = [p for p in out if p not in ("realistic", "ideal")]
    if bad or not out:
        raise ValueError(f"--plants: expected realistic and/or ideal, got {text!r}")
    return out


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
    from liptrack.lab.trials import TrialPool
    from liptrack.net import open_session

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

    from liptrack.lab.bench import run_bench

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

    from liptrack.lab.soak import soak

    with Progress(console=Console(stderr=True), transient=True) as prog:
        task = prog.add_task("soak", total=1.0)
        res = soak(args.minutes, lambda f: prog.update(task, completed=f), args.record)
    if args.json:
        print(json.dumps(res))
    else:
        _print_figures("soak", {k: v for k, v in res.items() if k not in ("samples", "actions")})
    return 0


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
    from liptrack.lab.worker import main

    if args.slots < 1:
        print("liptrack worker: --slots must be >= 1", file=sys.stderr)
        return 2
    cfg = config_from_args(args)
    return main(cfg, args.name, args.slots, stop_on_signals())


COMMANDS = [_experiment_parser, _bench_parser, _soak_parser, _worker_parser]
