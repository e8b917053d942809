"""``liptrack experiment terrain``: where the robot walks and where it falls.

The flat-ground pavement pattern (Section V-C: 0.2 m steps, 1.2 s) on slopes
along the walk and across it from -6 to +6 degrees, and on paving tiles of 0 to
3 cm amplitude, several seeds each (each seed its own realistic robot and, on
tiles, its own pavement), stabilizer on, judged from truth. The survival table
and a map (``terrain.png``) are written to the output folder. Trials are Ray
tasks (:class:`~liptrack.lab.batch.RayPool`).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from liptrack.lab.batch import Pool, RayPool
from liptrack.lab.run import RunOptions, RunResult

SLOPES_DEG = (-6.0, -5.0, -4.0, -3.0, -2.0, 2.0, 3.0, 4.0, 5.0, 6.0)
TILES_M = (0.01, 0.02, 0.03)
TERRAIN_SEED_OFFSET = 2000

Progress = Callable[[str, float], None]


def grounds(short: bool = False) -> list[tuple[str, str, float]]:
    """(family, spec template, value): flat once, slopes along and across, tiles."""
    slopes = (-5.0, 5.0) if short else SLOPES_DEG
    tiles_m = (0.02,) if short else TILES_M
    out = [("flat", "flat", 0.0)]
    out += [("along", f"slope:{d:g}", d) for d in slopes]
    out += [("across", f"cross:{d:g}", d) for d in slopes]
    out += [("tiles", f"rough:{a:g}:{{seed}}", a) for a in tiles_m]
    return out


def terrain_sweep(
    out: Path,
    seed: int = 0,
    progress: Progress | None = None,
    workers: int = 1,
    short: bool = False,
    seeds: int = 3,
    pool: Pool | None = None,
) -> dict[str, Any]:
    if pool is None:
        with RayPool(workers=max(1, workers)) as own:
            return terrain_sweep(out, seed, progress, workers, short, seeds, own)
    seed_list = list(range(seed, seed + (1 if short else seeds)))
    jobs = []
    for family, spec, value in grounds(short):
        for s in seed_list:
            jobs.append(
                (
                    family,
                    value,
                    s,
                    RunOptions(
                        scenario="pavement",
                        terrain=spec.format(seed=s + TERRAIN_SEED_OFFSET),
                        seed=s,
                        overrides={"steps": 4.0} if short else {},
                    ),
                )
            )
    done = 0

    def tick(n: int, total: int, _r: RunResult) -> None:
        nonlocal done
        done = n
        if progress:
            progress("terrain", n / total)

    run_many = getattr(pool, "run_many", None)
    results = run_many([j[3] for j in jobs], tick) if run_many else [pool.run(j[3]) for j in jobs]
    table = []
    for family, spec, value in grounds(short):
        rs = [r for (f, v, _s, _o), r in zip(jobs, results) if f == family and v == value]
        ok = [r for r in rs if r.ok and not r.fell]
        table.append(
            {
                "family": family,
                "terrain": spec.format(seed="SEED"),
                "value": value,
                "survived": len(ok),
                "n": len(rs),
                "fell_seeds": [r.seed for r in rs if r.ok and r.fell],
                "errors": [{"seed": r.seed, "error": r.error} for r in rs if not r.ok],
                "distance_m_median": float(np.median([r.distance_m for r in rs])) if rs else None,
            }
        )
    figs = {
        "seeds": seed_list,
        "table": table,
        "trials": [r.as_dict() for r in results],
        "plot": "terrain.png",
    }
    (out / "terrain.md").write_text(markdown(figs))
    plot(figs, out / "terrain.png")
    return figs


def markdown(figs: dict[str, Any]) -> str:
    s = figs["seeds"]
    L = [
        f"# Where the robot walks: the flat pavement pattern, stabilizer on, seeds {s[0]}-{s[-1]} (truth)",
        "",
        "| ground | survived | fell (seeds) | median distance m |",
        "|---|---|---|---|",
    ]
    for r in figs["table"]:
        L.append(
            f"| {r['terrain']} | {r['survived']}/{r['n']} | {', '.join(map(str, r['fell_seeds'])) or '-'} | "
            f"{r['distance_m_median']:.2f} |"
        )
    return "\n".join(L) + "\n"


def plot(figs: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = figs["table"]
    flat = next(r for r in rows if r["family"] == "flat")
    fig, axes = plt.subplots(1, 2, figsize=(12, 4), gridspec_kw={"width_ratios": [2, 1]})
    ax = axes[0]
    for y, family in ((1, "along"), (0, "across")):
        rs = sorted([r for r in rows if r["family"] == family] + [flat], key=lambda r: r["value"])
        xs = [r["value"] for r in rs]
        fr = [r["survived"] / max(1, r["n"]) for r in rs]
        ax.scatter(xs, [y] * len(xs), c=fr, cmap="RdYlGn", vmin=0, vmax=1, s=900, marker="s", edgecolors="k")
        for x, r in zip(xs, rs):
            ax.annotate(f"{r['survived']}/{r['n']}", (x, y), ha="center", va="center", fontsize=8)
    ax.set_yticks([0, 1], ["across (cross:DEG)", "along (slope:DEG)"])
    ax.set_xlabel("slope [deg] (positive: uphill / rising to the left)")
    ax.set_ylim(-0.7, 1.7)
    ax.set_xlim(min(SLOPES_DEG) - 1.0, max(SLOPES_DEG) + 1.0)
    ax.set_title("survived / seeds")
    ax = axes[1]
    rs = [flat, *sorted([r for r in rows if r["family"] == "tiles"], key=lambda r: r["value"])]
    xs = [r["value"] * 100 for r in rs]
    fr = [r["survived"] / max(1, r["n"]) for r in rs]
    ax.scatter(xs, [0] * len(xs), c=fr, cmap="RdYlGn", vmin=0, vmax=1, s=900, marker="s", edgecolors="k")
    for x, r in zip(xs, rs):
        ax.annotate(f"{r['survived']}/{r['n']}", (x, 0), ha="center", va="center", fontsize=8)
    ax.set_yticks([])
    ax.set_xlim(min(xs) - 0.5, max(xs) + 0.5)
    ax.set_xlabel("paving tiles: amplitude [cm] (rough:A)")
    ax.set_title("pavement")
    fig.suptitle(f"Where the robot walks (pavement pattern, seeds {figs['seeds'][0]}-{figs['seeds'][-1]}, truth)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
