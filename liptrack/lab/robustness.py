"""``liptrack experiment robustness``: the walks on many realistic robots.

Every seed draws its own robot (model mismatch, sensor biases and drift, see
:mod:`simrobot.plant`) and its own noise; each of the paper's walks (walk,
turn, pavement on a 3 degree slope and on +-1 cm tiles) runs on it with the
stabilizer on and off, judged from the emulator's truth. Trials run side by
side as Ray tasks (:class:`~liptrack.lab.batch.RayPool`), locally or on a cluster.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from liptrack.lab.batch import Pool, RayPool
from liptrack.lab.run import RunOptions, RunResult

SCENARIOS: tuple[tuple[str, str, str], ...] = (
    ("walk", "walk", "flat"),
    ("turn", "turn", "flat"),
    ("pavement slope:3", "pavement", "slope:3"),
    ("pavement rough:0.01", "pavement", "rough:0.01:{terrain_seed}"),
)
"""(label, scenario, terrain); ``{terrain_seed}`` gives each seed its own tiles."""

TURN_DEG = -90.0
TERRAIN_SEED_OFFSET = 1000

Progress = Callable[[str, float], None]


def trial_options(
    scenario: str, terrain: str, seed: int, stabilizer: bool, plant: str, short: bool = False
) -> RunOptions:
    ov: dict[str, float] = {}
    if short:
        ov = {"steps": 3.0, "turn_deg": -30.0} if scenario == "turn" else {"steps": 3.0}
    return RunOptions(
        scenario=scenario,
        terrain=terrain.format(terrain_seed=seed + TERRAIN_SEED_OFFSET),
        seed=seed,
        stabilizer=stabilizer,
        plant=plant,
        overrides=ov,
    )


def _median(xs: list[float | None]) -> float | None:
    v = [x for x in xs if x is not None and math.isfinite(x)]
    return float(np.median(v)) if v else None


def _max(xs: list[float | None]) -> float | None:
    v = [x for x in xs if x is not None and math.isfinite(x)]
    return float(np.max(v)) if v else None


def summarise(label: str, results: list[RunResult], turn_deg: float | None) -> dict[str, Any]:
    """One row of the table: survival and the truth figures over the seeds."""
    ok = [r for r in results if r.ok]
    survived = [r for r in ok if not r.fell]
    row: dict[str, Any] = {
        "scenario": label,
        "plant": results[0].plant if results else None,
        "stabilizer": results[0].stabilizer if results else None,
        "seeds": [r.seed for r in results],
        "n": len(results),
        "survived": len(survived),
        "errors": [{"seed": r.seed, "error": r.error} for r in results if not r.ok],
        "fell_seeds": [r.seed for r in ok if r.fell],
        "com_rms_m_median": _median([r.com_rms_m for r in survived]),
        "com_rms_m_max": _max([r.com_rms_m for r in survived]),
        "zmp_rms_m_median": _median([r.zmp_rms_m for r in survived]),
        "zmp_rms_m_max": _max([r.zmp_rms_m for r in survived]),
        "zmp_mod_rms_m_median": _median([r.zmp_mod_rms_m for r in survived]),
        "zmp_mod_rms_double_m_median": _median([r.zmp_mod_rms_double_m for r in survived]),
        "zmp_mod_rms_single_m_median": _median([r.zmp_mod_rms_single_m for r in survived]),
        "zmp_mod_model_tp_m_median": _median([r.zmp_mod_model_tp_m for r in survived]),
        "foot_err_max_m": _max([r.foot_err_max_m for r in survived]),
        "distance_m_median": _median([r.distance_m for r in survived]),
    }
    if turn_deg is not None:
        row["yaw_err_deg_max"] = _max([abs(r.yaw_deg - turn_deg) for r in survived])
    return row


def robustness(
    out: Path,
    seed: int = 0,
    progress: Progress | None = None,
    workers: int = 1,
    short: bool = False,
    seeds: int = 10,
    plants: tuple[str, ...] = ("realistic",),
    pool: Pool | None = None,
) -> dict[str, Any]:
    """Seeds ``seed .. seed + seeds - 1`` of each scenario, stabilizer on and
    off, on each plant. Writes ``robustness.md`` and ``robustness.png``."""
    if seeds < 1:
        raise ValueError("--seeds must be >= 1")
    if pool is None:
        with RayPool(workers=max(1, workers)) as own:
            return robustness(out, seed, progress, workers, short, seeds, plants, own)
    jobs = [
        (label, sc, terrain, s, stab, plant)
        for plant in plants
        for label, sc, terrain in SCENARIOS
        for stab in (True, False)
        for s in range(seed, seed + seeds)
    ]
    done = 0

    def one(job: tuple[str, str, str, int, bool, str]) -> RunResult:
        nonlocal done
        _label, sc, terrain, s, stab, plant = job
        res = pool.run(trial_options(sc, terrain, s, stab, plant, short))
        done += 1
        if progress:
            progress("robustness", done / len(jobs))
        return res

    with ThreadPoolExecutor(max_workers=max(1, pool.slots)) as ex:
        results = list(ex.map(one, jobs))  # in the order of the jobs, whatever finished first
    table = []
    for plant in plants:
        for label, sc, _terrain in SCENARIOS:
            for stab in (True, False):
                rs = [r for j, r in zip(jobs, results) if j[0] == label and j[4] == stab and j[5] == plant]
                table.append(summarise(label, rs, TURN_DEG if sc == "turn" and not short else None))
    figs: dict[str, Any] = {
        "table": table,
        "seeds": list(range(seed, seed + seeds)),
        "plants": list(plants),
        "trials": [r.as_dict() for r in results],
        "plot": "robustness.png",
    }
    (out / "robustness.md").write_text(markdown(figs))
    plot(figs, out / "robustness.png")
    return figs


def _mm(x: float | None) -> str:
    return "-" if x is None else f"{x * 1000:.1f}"


def markdown(figs: dict[str, Any]) -> str:
    s0, s1 = figs["seeds"][0], figs["seeds"][-1]
    L = [
        f"# Robustness: seeds {s0}-{s1}, each its own robot (model mismatch, sensor errors)",
        "",
        "Figures from the emulator's truth over the seeds that did not fall (medians, and the worst seed).",
        "",
        "| scenario | plant | stabilizer | survived | CoM rms (median / worst) mm | ZMP rms mm | "
        "CoP vs p^d* rms mm (double / single support) | eq. (22) model, T_p 50 ms, mm | "
        "worst foot error mm | yaw error max deg | fell (seeds) | errors |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in figs["table"]:
        yaw = r.get("yaw_err_deg_max")
        L.append(
            f"| {r['scenario']} | {r['plant']} | {'on' if r['stabilizer'] else 'off'} | {r['survived']}/{r['n']} | "
            f"{_mm(r['com_rms_m_median'])} / {_mm(r['com_rms_m_max'])} | "
            f"{_mm(r['zmp_rms_m_median'])} / {_mm(r['zmp_rms_m_max'])} | {_mm(r['zmp_mod_rms_m_median'])} "
            f"({_mm(r.get('zmp_mod_rms_double_m_median'))} / {_mm(r.get('zmp_mod_rms_single_m_median'))}) | "
            f"{_mm(r.get('zmp_mod_model_tp_m_median'))} | "
            f"{_mm(r['foot_err_max_m'])} | {'-' if yaw is None else f'{yaw:.1f}'} | "
            f"{', '.join(map(str, r['fell_seeds'])) or '-'} | {len(r['errors']) or '-'} |"
        )
    return "\n".join(L) + "\n"


def plot(figs: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = list(figs["table"])
    labels = [f"{r['scenario']}\n{r['plant'][:4]} {'on' if r['stabilizer'] else 'off'}" for r in rows]
    xs = np.arange(len(rows))
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(max(8, len(rows) * 0.9), 7), sharex=True)
    a1.bar(
        xs,
        [r["survived"] / max(1, r["n"]) * 100 for r in rows],
        color=["C0" if r["stabilizer"] else "C3" for r in rows],
    )
    a1.set_ylabel("survived [% of seeds]")
    a1.set_ylim(0, 105)
    a1.set_title(f"Robustness over seeds {figs['seeds'][0]}-{figs['seeds'][-1]} (truth)")
    trials = figs["trials"]
    for i, r in enumerate(rows):
        v = [
            t["com_rms_m"] * 1000
            for t in trials
            if t["plant"] == r["plant"]
            and t["stabilizer"] == r["stabilizer"]
            and t["seed"] in r["seeds"]
            and _label_of(t) == r["scenario"]
            and t["ok"]
            and not t["fell"]
            and t["com_rms_m"] is not None
        ]
        if v:
            a2.plot([i] * len(v), v, "k.", alpha=0.6)
    a2.set_ylabel("CoM rms vs pattern [mm]")
    a2.set_xticks(xs, labels, fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _label_of(t: dict[str, Any]) -> str:
    if t["scenario"] != "pavement":
        return t["scenario"]
    return "pavement slope:3" if t["terrain"].startswith("slope") else "pavement rough:0.01"
