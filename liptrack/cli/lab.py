"""``liptrack experiment``, ``tune``, ``bench`` and ``soak``: studies and measurements."""

from __future__ import annotations

import argparse
import contextlib
import sys
from collections.abc import Iterator
from typing import Any

from liptrack.config import load_config


def _experiment_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "experiment",
        help="reproduce one of the paper's experiments (lockstep, recorded, plots)",
        description="Run an experiment of the paper in lockstep (emulator and controller processes), "
        "record its sessions under DIR/sessions, write DIR/NAME.json and PNG plots. "
        "foot-loop runs in-process instead (the same controller core and emulator, no network, "
        "no session recorded): its identification input has to reach the tick at the tick.",
    )
    p.add_argument(
        "name",
        choices=[
            "step-response",
            "foot-loop",
            "walk",
            "turn",
            "pavement",
            "push-sweep",
            "robustness",
            "terrain",
            "all",
        ],
    )
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    p.add_argument("--seed", type=int, default=0)
    add_batch(p)
    p.add_argument(
        "--seeds",
        type=int,
        default=10,
        metavar="N",
        help="robustness, terrain: seeds SEED .. SEED+N-1 (default 10; terrain at most 10)",
    )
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
                    pool.slots if pool is not None else 1,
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


def add_batch(p: argparse.ArgumentParser) -> None:
    """--workers and --ray-address: where batch trials run (Ray tasks)."""
    g = p.add_argument_group(
        "batch trials (Ray)",
        "push-sweep, robustness and tune run their trials as Ray tasks: on this machine by default, "
        "or on a Ray cluster (--ray-address or $RAY_ADDRESS; start one with `ray start --head`).",
    )
    g.add_argument(
        "--workers",
        type=int,
        metavar="N",
        help="trials at once on this machine (default: the cores); on a cluster, its CPUs",
    )
    g.add_argument("--ray-address", metavar="ADDR", help="a Ray cluster, e.g. ray://HEAD:10001 or HEAD:6379")


@contextlib.contextmanager
def _trial_pool(args: argparse.Namespace) -> Iterator[Any]:
    """A Ray pool for the experiments that run batches, else None."""
    if args.workers is not None and args.workers < 1:
        raise ValueError("--workers must be >= 1")
    if args.name not in ("push-sweep", "robustness", "terrain", "all"):
        yield None
        return
    from liptrack.lab.batch import RayPool

    with RayPool(workers=args.workers, address=args.ray_address) as pool:
        yield pool


def _print_figures(name: str, figs: dict) -> None:
    from rich.console import Console
    from rich.table import Table

    t = Table(title=f"liptrack experiment {name}")
    t.add_column("figure")
    t.add_column("value", justify="right")

    def add(prefix: str, d: dict) -> None:
        for k, v in d.items():
            if k in ("trials", "data", "curves"):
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
    p.add_argument(
        "--browser",
        action="store_true",
        help="also measure realtime with the dashboard open in headless Chromium (/usr/bin/chromium, Playwright)",
    )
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

        figs = run_bench(args.seconds, args.short, progress, args.browser)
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


COMMANDS = [_experiment_parser, _bench_parser, _soak_parser]
