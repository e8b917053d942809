"""``liptrack tune``: search the stabilizer's gains for robustness (Optuna over Ray)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def add_parser(sub: argparse._SubParsersAction) -> None:
    from liptrack.cli.lab import add_batch

    p = sub.add_parser(
        "tune",
        help="search the stabilizer's gains for robustness (Optuna TPE, trials as Ray tasks)",
        description="Search the poles, foot torque D/T, force difference D/T, k_C and T_C for robustness "
        "on the training seeds (walk, turn, pavement 3 deg and +-1 cm, a push while walking; from truth), "
        "then run the best gains and today's defaults on the test seeds. Writes DIR/best-gains.toml "
        "(load it with --config), DIR/tune.json, DIR/tune.md and plots.",
    )
    p.add_argument("--trials", type=int, default=40, metavar="N", help="gain sets to try (default 40)")
    p.add_argument("--train-seeds", default="0..1", metavar="A..B", help="seeds the objective uses (default 0..1)")
    p.add_argument("--test-seeds", default="100..104", metavar="C..D", help="seeds for the report (default 100..104)")
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--short", action="store_true", help="3-step patterns: a quick, rough study")
    p.add_argument(
        "--scenarios",
        metavar="A,B",
        help="judge the gains on these runs only: walk, turn, slope, rough, push (default: all five)",
    )
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")
    add_batch(p)
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from liptrack.lab.batch import BatchError, RayPool
    from liptrack.lab.tune import parse_scenarios, parse_seeds, tune

    try:
        train = parse_seeds(args.train_seeds, "--train-seeds")
        test = parse_seeds(args.test_seeds, "--test-seeds")
        only = parse_scenarios(args.scenarios)
        if args.trials < 1:
            raise ValueError("--trials must be >= 1")
        both = sorted(set(train) & set(test))
        if both:
            raise ValueError(f"the test seeds must not be training seeds (both: {both})")
        if args.workers is not None and args.workers < 1:
            raise ValueError("--workers must be >= 1")
    except ValueError as e:
        print(f"liptrack tune: {e}", file=sys.stderr)
        return 2
    console = Console(stderr=True)
    try:
        with RayPool(workers=args.workers, address=args.ray_address) as pool:
            with Progress(
                TextColumn("{task.description}"),
                BarColumn(),
                TextColumn("{task.percentage:>3.0f}%"),
                TimeElapsedColumn(),
                console=console,
                transient=args.json,
            ) as prog:
                task = prog.add_task("tune", total=1.0)
                figs = tune(
                    Path(args.out),
                    args.trials,
                    train,
                    test,
                    pool,
                    args.short,
                    lambda _n, f: prog.update(task, completed=f),
                    lambda msg: console.print(f"[yellow]{msg}[/yellow]"),
                    only=only,
                )
    except BatchError as e:
        print(f"liptrack tune: {e}", file=sys.stderr)
        return 2
    except ValueError as e:
        print(f"liptrack tune: {e}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(figs, default=float))
    else:
        print((Path(args.out) / "tune.md").read_text())
    return 0
