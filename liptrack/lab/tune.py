"""``liptrack tune``: the stabilizer's gains searched for robustness (Optuna, TPE).

Each Optuna trial is a gain set. It is judged on the *training* seeds over the
walks that matter (walk, turn, pavement on 3 degrees and on +-1 cm tiles, a
push while walking), each run a Ray task (:class:`~liptrack.lab.batch.RayPool`)
on the default (realistic) plant, from truth:

    loss = 10 x (falls and failed runs) + mean over the runs that stood of
           (zmp_rms_m / 5 cm + com_rms_m / 2 cm)

so survival comes first, then the truth ZMP and CoM errors. The *test* seeds
never enter the objective: the best gains and today's defaults are run on them
afterwards, side by side.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from liptrack.lab.batch import RayPool
from liptrack.lab.run import RunOptions, RunResult
from liptrack.params import SPECS

FAIL_COST = 10.0
ZMP_SCALE_M = 0.05
COM_SCALE_M = 0.02
PUSH = (0.0, 80.0, 0.0)
"""The push while walking: 8 N s sideways over 0.1 s (about 3/4 of the walking
limit push-sweep finds for that phase), in the middle of the second single support."""
PUSH_AT_S = 1.0 + 1.1 + 0.5 * 0.88


@dataclass(frozen=True)
class Range:
    lo: float
    hi: float
    log: bool = False


SPACE: dict[str, Range] = {
    "pole1": Range(-20.0, -6.0),
    "pole2": Range(-5.0, -1.5),
    "foot_d": Range(60.0, 300.0, log=True),
    "foot_t": Range(0.1, 2.0, log=True),
    "force_d": Range(5000.0, 80000.0, log=True),
    "force_t": Range(0.05, 1.0, log=True),
    "k_c": Range(0.0, 15.0),
    "t_c": Range(0.3, 5.0, log=True),
}
"""The search space. ``pole1``, ``pole2`` are the first two poles of eq. (27)
(the third stays -omega_c); ``foot_d``, ``foot_t`` set D and T of both feet on
both axes (eqs. 14-17); ``force_d``, ``force_t`` eq. (18); ``k_c``, ``t_c``
eqs. (1)-(2)."""

_TARGETS = {
    "pole1": ("poles",),
    "pole2": ("poles",),
    "foot_d": tuple(f"foot_d_{s}_{a}" for s in "rl" for a in ("roll", "pitch")),
    "foot_t": tuple(f"foot_t_{s}_{a}" for s in "rl" for a in ("roll", "pitch")),
    "force_d": ("force_d",),
    "force_t": ("force_t",),
    "k_c": ("k_c",),
    "t_c": ("t_c",),
}


def check_space() -> None:
    """Every range lies inside the parameter table's (raises ValueError)."""
    for name, r in SPACE.items():
        for target in _TARGETS[name]:
            spec = SPECS[target]
            if not (spec.lo <= r.lo < r.hi <= spec.hi):
                raise ValueError(f"tune range {name} [{r.lo}, {r.hi}] outside {target}'s [{spec.lo}, {spec.hi}]")


def gains_of(x: dict[str, float]) -> dict[str, Any]:
    """A point of the space as a parameter set (names of :data:`liptrack.params.SPECS`)."""
    g: dict[str, Any] = {"poles": [x["pole1"], x["pole2"], "omega"]}
    for name in ("foot_d", "foot_t"):
        for target in _TARGETS[name]:
            g[target] = x[name]
    for name in ("force_d", "force_t", "k_c", "t_c"):
        g[name] = x[name]
    return g


def parse_seeds(text: str, what: str) -> list[int]:
    """``A..B`` (inclusive) or ``A`` -> the seeds; an empty or inverted range is refused."""
    try:
        if ".." in text:
            a, b = (int(v) for v in text.split("..", 1))
        else:
            a = b = int(text)
    except ValueError:
        raise ValueError(f"{what}: expected A..B (e.g. 0..4) or one seed, got {text!r}") from None
    if b < a:
        raise ValueError(f"{what}: {text!r} is an empty range (B < A)")
    return list(range(a, b + 1))


SCENARIO_KEYS = {
    "walk": "walk",
    "turn": "turn",
    "slope": "pavement slope:3",
    "rough": "pavement rough:0.01",
    "push": "walk + push",
}
"""``--scenarios`` names: the runs each gain set is judged on (default: all)."""


def parse_scenarios(text: str | None) -> list[str] | None:
    """``walk,push`` -> their labels; None or "" -> all. ValueError names the unknown one."""
    if not text:
        return None
    out = []
    for k in (x.strip() for x in text.split(",")):
        if k not in SCENARIO_KEYS:
            raise ValueError(f"--scenarios: unknown {k!r}; choose from {', '.join(SCENARIO_KEYS)}")
        out.append(SCENARIO_KEYS[k])
    return out


def scenarios(seed: int, short: bool, only: list[str] | None = None) -> list[tuple[str, RunOptions]]:
    """The runs one gain set is judged on, for one seed (``only``: these labels)."""
    return [(label, o) for label, o in _scenarios(seed, short) if only is None or label in only]


def _scenarios(seed: int, short: bool) -> list[tuple[str, RunOptions]]:
    n = 3.0 if short else 6.0
    return [
        ("walk", RunOptions(scenario="walk", seed=seed, overrides={"steps": n})),
        ("turn", RunOptions(scenario="turn", seed=seed, overrides={"steps": 3.0, "turn_deg": -30.0} if short else {})),
        ("pavement slope:3", RunOptions(scenario="pavement", terrain="slope:3", seed=seed, overrides={"steps": n})),
        (
            "pavement rough:0.01",
            RunOptions(scenario="pavement", terrain=f"rough:0.01:{seed + 1000}", seed=seed, overrides={"steps": n}),
        ),
        (
            "walk + push",
            RunOptions(scenario="walk", seed=seed, overrides={"steps": 4.0}, pushes=[(PUSH_AT_S, PUSH, 0.1)]),
        ),
    ]


def loss_of(results: list[RunResult]) -> float:
    bad = [r for r in results if not r.ok or r.fell]
    good = [r for r in results if r.ok and not r.fell]
    err = [(r.zmp_rms_m or 0.0) / ZMP_SCALE_M + (r.com_rms_m or 0.0) / COM_SCALE_M for r in good]
    return FAIL_COST * len(bad) + (float(np.mean(err)) if err else 0.0)


def evaluate(
    pool: RayPool,
    gains: dict[str, Any],
    seeds: list[int],
    short: bool,
    on_error: Callable[[str], None],
    only: list[str] | None = None,
) -> tuple[float, list[tuple[str, RunResult]]]:
    return evaluate_many(pool, [gains], seeds, short, on_error, only)[0]


def evaluate_many(
    pool: RayPool,
    gain_sets: list[dict[str, Any]],
    seeds: list[int],
    short: bool,
    on_error: Callable[[str], None],
    only: list[str] | None = None,
) -> list[tuple[float, list[tuple[str, RunResult]]]]:
    """Each gain set's loss and runs; all the runs in one batch, so the
    workers stay busy across the sets."""
    jobs = [(label, o) for s in seeds for label, o in scenarios(s, short, only)]
    runs = [RunOptions(**{**o.__dict__, "gains": dict(g)}) for g in gain_sets for _, o in jobs]
    results = pool.run_many(runs)
    out = []
    for i, g in enumerate(gain_sets):
        rs = results[i * len(jobs) : (i + 1) * len(jobs)]
        for (label, o), r in zip(jobs, rs):
            if not r.ok:
                on_error(f"run failed ({label}, seed {o.seed}, gains {json.dumps(g)}): {r.error}")
        out.append((loss_of(rs), [(label, r) for (label, _), r in zip(jobs, rs)]))
    return out


def table(pairs: list[tuple[str, RunResult]]) -> list[dict[str, Any]]:
    rows = []
    for label in dict.fromkeys(lbl for lbl, _ in pairs):
        rs = [r for lbl, r in pairs if lbl == label]
        ok = [r for r in rs if r.ok and not r.fell]

        def med(key: str, ok: list[RunResult] = ok) -> float | None:
            v = [getattr(r, key) for r in ok if getattr(r, key) is not None]
            return float(np.median(v)) if v else None

        rows.append(
            {
                "scenario": label,
                "survived": len(ok),
                "n": len(rs),
                "com_rms_m": med("com_rms_m"),
                "zmp_rms_m": med("zmp_rms_m"),
                "zmp_mod_rms_m": med("zmp_mod_rms_m"),
            }
        )
    return rows


def tune(
    out: Path,
    trials: int,
    train_seeds: list[int],
    test_seeds: list[int],
    pool: RayPool,
    short: bool = False,
    progress: Callable[[str, float], None] | None = None,
    log: Callable[[str], None] = print,
    sampler_seed: int = 0,
    only: list[str] | None = None,
) -> dict[str, Any]:
    """Run the study; write ``best-gains.toml``, ``tune.json``, ``tune.md`` and
    the plots into ``out``. Returns the figures."""
    import optuna

    check_space()
    if trials < 1:
        raise ValueError("--trials must be >= 1")
    overlap = set(train_seeds) & set(test_seeds)
    if overlap:
        raise ValueError(f"the test seeds must not be training seeds (both: {sorted(overlap)})")
    out.mkdir(parents=True, exist_ok=True)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(direction="minimize", sampler=optuna.samplers.TPESampler(seed=sampler_seed))
    errors: list[str] = []

    def on_error(msg: str) -> None:
        errors.append(msg)
        log(msg)

    def objective(t: optuna.Trial) -> float:
        x = {n: t.suggest_float(n, r.lo, r.hi, log=r.log) for n, r in SPACE.items()}
        loss, pairs = evaluate(pool, gains_of(x), train_seeds, short, on_error, only)
        t.set_user_attr("survived", sum(1 for _, r in pairs if r.ok and not r.fell))
        t.set_user_attr("runs", len(pairs))
        if progress:
            progress("tune", (t.number + 1) / trials)
        return loss

    # today's defaults are the first point: the search starts from them
    from liptrack.params import Gains

    d = Gains()
    study.enqueue_trial(
        {
            "pole1": float(d.poles[0]),
            "pole2": float(d.poles[1]),
            "foot_d": d.foot_d_r_pitch,
            "foot_t": d.foot_t_r_pitch,
            "force_d": d.force_d,
            "force_t": d.force_t,
            "k_c": d.k_c,
            "t_c": d.t_c,
        }
    )
    study.optimize(objective, n_trials=trials)
    best = gains_of(study.best_params)
    # the test seeds, never seen by the objective: best against the defaults
    # one batch; when the defaults won (trial 0 is them), the same runs once
    sets = [best] if study.best_trial.number == 0 else [best, {}]
    res = evaluate_many(pool, sets, test_seeds, short, on_error, only)
    (best_loss, best_pairs), (def_loss, def_pairs) = res[0], res[-1]
    overlay = out / "best-gains.toml"
    overlay.write_text(toml_overlay(best, study, train_seeds))
    figs: dict[str, Any] = {
        "trials": trials,
        "train_seeds": train_seeds,
        "test_seeds": test_seeds,
        "scenarios": only or list(SCENARIO_KEYS.values()),
        "best_gains": best,
        "best_train_loss": float(study.best_value),
        "default_train_loss": float(study.trials[0].value) if study.trials[0].value is not None else None,
        "test": {
            "best": {"loss": best_loss, "table": table(best_pairs)},
            "default": {"loss": def_loss, "table": table(def_pairs)},
        },
        "history": [
            {"number": t.number, "loss": t.value, "params": t.params, **t.user_attrs}
            for t in study.trials
            if t.value is not None
        ],
        "errors": errors,
        "overlay": str(overlay),
        "plots": plots(study, out),
    }
    (out / "tune.json").write_text(json.dumps(figs, indent=1, default=float))
    (out / "tune.md").write_text(markdown(figs))
    return figs


def toml_overlay(gains: dict[str, Any], study: Any, train_seeds: list[int]) -> str:
    lines = [
        "# Written by `liptrack tune`: the gains that did best on the training seeds",
        f"# {train_seeds[0]}..{train_seeds[-1]} ({len(study.trials)} trials, loss {study.best_value:.3f}).",
        "# Load with --config (an overlay on the defaults).",
        "[controller.gains]",
    ]
    for k, v in gains.items():
        if isinstance(v, list):
            items = ", ".join(f'"{x}"' if isinstance(x, str) else f"{x:.6g}" for x in v)
            lines.append(f"{k} = [{items}]")
        else:
            lines.append(f"{k} = {v:.6g}")
    return "\n".join(lines) + "\n"


def plots(study: Any, out: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from optuna.visualization.matplotlib import plot_optimization_history, plot_param_importances

    names = []
    ax = plot_optimization_history(study)
    ax.figure.tight_layout()
    ax.figure.savefig(out / "tune-history.png", dpi=100)
    plt.close(ax.figure)
    names.append("tune-history.png")
    if len([t for t in study.trials if t.value is not None]) >= 3:
        try:
            ax = plot_param_importances(study)
            ax.figure.tight_layout()
            ax.figure.savefig(out / "tune-importances.png", dpi=100)
            plt.close(ax.figure)
            names.append("tune-importances.png")
        except (ValueError, RuntimeError) as e:  # e.g. every trial scored the same
            (out / "tune-importances.txt").write_text(f"no parameter importances: {e}\n")
    return names


def _mm(x: float | None) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{x * 1000:.1f}"


def markdown(figs: dict[str, Any]) -> str:
    tr, te = figs["train_seeds"], figs["test_seeds"]
    L = [
        f"# liptrack tune: {figs['trials']} trials, trained on seeds {tr[0]}..{tr[-1]}, tested on {te[0]}..{te[-1]}",
        "",
        f"Training loss: best {figs['best_train_loss']:.3f}, today's defaults {figs['default_train_loss']:.3f}.",
        f"Test loss (seeds never in the objective): best {figs['test']['best']['loss']:.3f}, "
        f"defaults {figs['test']['default']['loss']:.3f}.",
        "",
        "| scenario | gains | survived | CoM rms mm | ZMP rms mm | CoP vs p^d* rms mm |",
        "|---|---|---|---|---|---|",
    ]
    for which in ("best", "default"):
        for r in figs["test"][which]["table"]:
            L.append(
                f"| {r['scenario']} | {which} | {r['survived']}/{r['n']} | {_mm(r['com_rms_m'])} | "
                f"{_mm(r['zmp_rms_m'])} | {_mm(r['zmp_mod_rms_m'])} |"
            )
    L += ["", "Best gains:", "", "```", json.dumps(figs["best_gains"], indent=1), "```", ""]
    return "\n".join(L)
