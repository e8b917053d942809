"""The paper's experiments, one command each (issue 8): lockstep runs of the
whole system (emulator and controller processes over Zenoh), recorded, with
JSON figures and PNG plots that read like the paper's figures.

``liptrack experiment NAME --out DIR [--json] [--seed N]``, NAME one of
step-response, walk, turn, pavement, push-sweep, all.
"""

from __future__ import annotations

import json
import math
import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from controller.com_zmp.lipm import discretize, omega, simulate
from controller.com_zmp.tracking import step_response_matrices
from liptrack import wire
from liptrack.lab.batch import Pool, RayPool
from liptrack.lab.run import RunOptions, RunResult, run_scenario

EXPERIMENTS = ("step-response", "foot-loop", "walk", "turn", "pavement", "push-sweep", "robustness", "terrain")
DT = 0.005
MASS = 43.0
Z_C = 0.87

Progress = Callable[[str, float], None]


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _run(opts: RunOptions, out: Path, name: str, progress: Progress | None) -> RunResult:
    (out / "sessions").mkdir(parents=True, exist_ok=True)
    opts = replace(
        opts,
        record=str(out / "sessions" / f"{name}.mcap"),
        keep_data=True,
        progress=(lambda f: progress(name, f)) if progress else None,
    )
    res = run_scenario(opts)
    if not res.ok:
        raise RuntimeError(f"{name}: {res.error}")
    return res


# ----------------------------------------------------------------- step-response
def _model_response(tp: float, zc: float, n: int, kp: float, kd: float, paux: float) -> np.ndarray:
    """States [x, x', p] (m, m/s, m) for n ticks after a p_aux step: eqs. (22)-(23)
    closed by eq. (24) with gains k_p (1) and k_d (s)."""
    A, B = step_response_matrices(zc, tp, kp, kd)
    Ad, Bd = discretize(A, B, DT)
    return simulate(Ad, Bd, np.zeros(3), np.full(n, paux))[1:]


# fit bounds: T_p (s), realised k_d (s), z_c (m)
TP_BOUNDS = (0.003, 0.6)
KD_BOUNDS = (-8.0, 2.0)
ZC_BOUNDS = (0.4, 1.5)


def fit_step_response(
    t: np.ndarray, x: np.ndarray, p: np.ndarray, kp: float, kd: float, paux: float
) -> dict[str, float]:
    """Fit eqs. (22)-(23), closed by eq. (24), to a measured step response (CoM x
    and ZMP p relative to their values before the step, m; ``t`` in s):

    1. the paper's model as it stands: T_p, with z_c = 0.87 m and the
       commanded k_p, k_d (``T_p_s``);
    2. T_p with the realised velocity gain free (``T_p_damped_s``,
       ``k_d_realised_s``). The foot torque damping of eqs. (14)-(17) lets the
       ankles yield at a rate proportional to the torque error, so while the
       body leans the realised ZMP carries an extra term proportional to the
       CoM velocity (about D / (m g z_c) per unit of velocity, D the feet's
       summed damping): an effective k_d. ``extra_velocity_gain_s`` = k_d -
       k_d_realised is that term;
    3. as 2. with z_c free as well (the check of z_c, ``z_c_fit_m``).
    """
    from scipy.optimize import least_squares

    n = len(t)

    def fit(fun: Callable[[np.ndarray], np.ndarray], x0s: list[list[float]], lb: list[float], ub: list[float]):
        def resid(v: np.ndarray) -> np.ndarray:
            m = fun(v)
            return np.concatenate([m[:, 0] - x, 0.5 * (m[:, 2] - p)])

        best = None
        for x0 in x0s:
            r = least_squares(resid, x0=x0, bounds=(lb, ub))
            if best is None or r.cost < best.cost:
                best = r
        assert best is not None
        return best.x, fun(best.x)

    starts = [0.02, 0.05, 0.1, 0.2]
    v1, m1 = fit(
        lambda v: _model_response(v[0], Z_C, n, kp, kd, paux), [[s] for s in starts], [TP_BOUNDS[0]], [TP_BOUNDS[1]]
    )
    v2, m2 = fit(
        lambda v: _model_response(v[0], Z_C, n, kp, v[1], paux),
        [[s, k] for s in starts for k in (kd, kd - 1.0)],
        [TP_BOUNDS[0], KD_BOUNDS[0]],
        [TP_BOUNDS[1], KD_BOUNDS[1]],
    )
    v3, m3 = fit(
        lambda v: _model_response(v[0], v[2], n, kp, v[1], paux),
        [[v2[0], v2[1], Z_C]],
        [TP_BOUNDS[0], KD_BOUNDS[0], ZC_BOUNDS[0]],
        [TP_BOUNDS[1], KD_BOUNDS[1], ZC_BOUNDS[1]],
    )

    def rms(a: np.ndarray) -> float:
        return float(np.sqrt(np.mean(a**2)))

    return {
        "T_p_s": float(v1[0]),
        "fit_rms_com_m": rms(m1[:, 0] - x),
        "fit_rms_zmp_m": rms(m1[:, 2] - p),
        "T_p_damped_s": float(v2[0]),
        "k_d_realised_s": float(v2[1]),
        "extra_velocity_gain_s": float(kd - v2[1]),
        "fit_rms_com_damped_m": rms(m2[:, 0] - x),
        "fit_rms_zmp_damped_m": rms(m2[:, 2] - p),
        "z_c_fit_m": float(v3[2]),
        "T_p_z_c_fit_s": float(v3[0]),
        "fit_rms_com_z_c_m": rms(m3[:, 0] - x),
        "steady_com_m": float(np.mean(x[-100:])),
        "model_steady_com_m": paux / (-kp - 1),
    }


def fit_zmp_lag(pd: np.ndarray, p: np.ndarray, dt: float = DT) -> dict[str, float]:
    """Eq. (22) identified alone: the lag from the commanded ZMP p^d* to the
    realised one, whatever moves p^d* (here the closed loop of eq. 24). Fits
    p = p^d* / (1 + s T_p), delayed by a whole number of ticks, to the two
    series (relative to their first values, m). Returns T_p (s), the delay (s)
    and the fit's rms (m)."""
    from scipy.optimize import least_squares

    pd = np.asarray(pd, dtype=float) - pd[0]
    p = np.asarray(p, dtype=float) - p[0]
    ok = np.isfinite(p)

    def sim(tp: float, delay: int) -> np.ndarray:
        a = math.exp(-dt / tp)
        u = np.concatenate([np.zeros(delay), pd[: len(pd) - delay]]) if delay else pd
        y = np.empty_like(u)
        acc = 0.0
        for k, uk in enumerate(u):
            acc = a * acc + (1.0 - a) * uk
            y[k] = acc
        return y

    best: tuple[float, float, int] | None = None
    for delay in range(0, 5):
        r = least_squares(lambda v, d=delay: (sim(v[0], d) - p)[ok], x0=[0.05], bounds=([0.002], [0.6]))
        if best is None or r.cost < best[0]:
            best = (float(r.cost), float(r.x[0]), delay)
    assert best is not None
    _, tp, delay = best
    res = (sim(tp, delay) - p)[ok]
    return {"T_p_s": tp, "delay_s": delay * dt, "fit_rms_m": float(np.sqrt(np.mean(res**2)))}


def _at_bound(v: float, bounds: tuple[float, float]) -> bool:
    span = bounds[1] - bounds[0]
    return not bounds[0] + 1e-3 * span < v < bounds[1] - 1e-3 * span


def step_time(ts: np.ndarray, params_version: np.ndarray, t_nominal: float) -> float:
    """When the p_aux step took effect: the first telemetry sample at or after
    ``t_nominal - 0.5`` s whose parameter version is newer than before it.

    The parameter request travels over the bus, so the controller applies it a
    few ticks after the nominal time (about 60 ms in lockstep); fitting from
    the nominal time would add that to the identified delay. Falls back to
    ``t_nominal`` when no new version is seen. ``ts`` in s.
    """
    win = np.flatnonzero(ts >= t_nominal - 0.5)
    if len(win) == 0:
        return t_nominal
    v0 = params_version[win[0]]
    newer = win[params_version[win] > v0]
    return float(ts[newer[0]]) if len(newer) else t_nominal


def analyse_step_axis(
    tele: list[wire.Telemetry],
    truth: list[wire.Truth],
    t0_tick: int,
    i: int,
    t_step: float,
    kp: float,
    kd: float,
    paux: float,
) -> tuple[dict[str, float], dict[str, np.ndarray]]:
    """Fit one axis (0 sagittal, 1 lateral) of a recorded step response from the
    emulator's truth: CoM and centre of pressure in the world (the robot stands
    facing +x). The telemetry only says when the p_aux step took effect.
    Returns the fit's figures and the series to plot (t s, CoM m, CoM speed
    m/s, ZMP m, relative to before the step)."""
    tt_ = np.array([(m.tick - t0_tick) * DT for m in tele])
    t_applied = step_time(tt_, np.array([m.params_version for m in tele]), t_step)
    tr = [m for m in truth if m.cop is not None]
    ts = np.array([(m.tick - t0_tick) * DT for m in tr])
    x = np.array([m.com[i] for m in tr])
    v = np.array([m.com_vel[i] for m in tr])
    p = np.array([m.cop[i] for m in tr])  # type: ignore[index]
    before = (ts > t_applied - 0.5) & (ts < t_applied)
    after = ts >= t_applied
    if before.sum() < 10 or after.sum() < 200:
        raise RuntimeError("step response: too little data around the step")
    x0, p0 = x[before].mean(), p[before].mean()
    tt = ts[after] - t_applied
    fit = fit_step_response(tt, x[after] - x0, p[after] - p0, kp, kd, paux)
    fit["step_applied_after_s"] = t_applied - t_step
    fit.update(_loop_figures(tele, tr, tt_, ts, t_applied, i))
    fit["at_bounds"] = bool(_at_bound(fit["T_p_s"], TP_BOUNDS))
    fit["damped_at_bounds"] = bool(
        _at_bound(fit["T_p_damped_s"], TP_BOUNDS) or _at_bound(fit["k_d_realised_s"], KD_BOUNDS)
    )
    return fit, {"t": tt, "x": x[after] - x0, "v": v[after], "p": p[after] - p0}


def _loop_figures(
    tele: list[wire.Telemetry], tr: list[wire.Truth], t_tele: np.ndarray, t_truth: np.ndarray, t_applied: float, i: int
) -> dict[str, float | None]:
    """The loops inside the step response, each on its own (issue 17):

    * eq. (22) alone: the lag from p^d* (telemetry) to the truth centre of
      pressure, from 0.2 s before the step for 1.5 s (``zmp_lag_*``);
    * the force difference loop of eq. (18): how far the target difference of
      the vertical foot forces f_Lz - f_Rz (eqs. 4-5, 7) and the measured one
      moved, from the 0.5 s before the step to the last second
      (``est_force_diff_*``: the controller's F/T sensors, not truth).
    """
    by_tick = {m.tick: m for m in tele}
    win = [(m, by_tick.get(m.tick)) for m, t in zip(tr, t_truth) if t_applied - 0.2 <= t < t_applied + 1.5]
    win = [(m, e) for m, e in win if e is not None]
    out: dict[str, float | None] = {"zmp_lag_T_s": None, "zmp_lag_delay_s": None, "zmp_lag_fit_rms_m": None}
    if len(win) > 50:
        f = fit_zmp_lag(np.array([e.zmp_mod[i] for _, e in win]), np.array([m.cop[i] for m, _ in win]))  # type: ignore[index]
        out.update(zmp_lag_T_s=f["T_p_s"], zmp_lag_delay_s=f["delay_s"], zmp_lag_fit_rms_m=f["fit_rms_m"])

    # f_Lz - f_Rz, target and measured, on the ticks that have a target (double support)
    has = np.array([m.f_ref_l is not None and m.f_ref_r is not None for m in tele])
    target = np.array([m.f_ref_l[2] - m.f_ref_r[2] if h else np.nan for m, h in zip(tele, has)])  # type: ignore[index]
    measured = np.array([m.f_l[2] - m.f_r[2] for m in tele])
    before = has & (t_tele > t_applied - 0.5) & (t_tele < t_applied)
    late = has & (t_tele >= t_tele.max() - 1.0)
    for key, v in (("est_force_diff_target_step_n", target), ("est_force_diff_realised_step_n", measured)):
        out[key] = float(v[late].mean() - v[before].mean()) if before.any() and late.any() else None
    return out


def identified_t_p(figs: dict[str, Any]) -> tuple[float | None, str]:
    """The T_p to apply from a step response's figures, and why: the paper's
    model of eqs. (22)-(24) with the commanded k_p, k_d, fitted on both axes off
    the bounds. A T_p fitted with the realised k_d freed belongs to that other
    k_d and would not describe the robot in the tracking design (eq. 25), so
    it is never applied."""
    axes = ("sagittal", "lateral")
    bad = [a for a in axes if figs[a]["at_bounds"]]
    if not bad:
        return float(np.mean([figs[a]["T_p_s"] for a in axes])), "the paper's model with the commanded k_p, k_d"
    return None, (
        f"the paper's model with the commanded k_p, k_d fits only at its T_p bound ({', '.join(bad)}): the "
        "robot's realised ZMP is not a first-order lag of p^d*, nothing to apply (see docs/equations.md)"
    )


def step_response(out: Path, seed: int = 0, progress: Progress | None = None, apply: bool = False) -> dict[str, Any]:
    """Section IV-B, Fig. 9: stand with eq. (24), k_p = -2.67, k_d = -0.34, a 2 cm
    p_aux, judged from truth. With ``apply`` the identified T_p is written into
    the gains (``DIR/identified-gains.toml``) and the responses of the model
    before and after go in one plot (``DIR/step-response-apply.png``)."""
    kp, kd, paux, t_step, t_after = -2.67, -0.34, 0.02, 2.0, 4.0
    figs: dict[str, Any] = {"k_p": kp, "k_d": kd, "p_aux_m": paux}
    series = {}
    for axis, key in (("sagittal", "p_aux_x"), ("lateral", "p_aux_y")):
        res = _run(
            RunOptions(
                scenario="stand",
                seed=seed,
                duration=t_step + t_after,
                gains={"law": "step_response", "k_p": kp, "k_d": kd},
                param_changes=[(t_step, {key: paux})],
            ),
            out,
            f"step-response-{axis}",
            progress,
        )
        i = 0 if axis == "sagittal" else 1
        figs[axis], series[axis] = analyse_step_axis(
            res.data["tele"], res.data["truth"], res.data["t0_tick"], i, t_step, kp, kd, paux
        )
    plot_step_response(figs, series, out / "step-response.png")
    figs["fit_at_bounds"] = [a for a in ("sagittal", "lateral") if figs[a]["at_bounds"]]
    tp, source = identified_t_p(figs)
    figs["identified_T_p_s"] = tp
    figs["identified_from"] = source
    # a fit stuck on a bound identifies nothing: keep the paper's value then
    figs["suggested_T_p_s"] = 0.05 if tp is None else tp
    figs["source"] = "emulator truth (CoM, centre of pressure)"
    figs["plot"] = "step-response.png"
    if apply:
        figs["applied"] = apply_t_p(figs, series, out)
    return figs


def plot_step_response(figs: dict[str, Any], series: dict[str, dict[str, np.ndarray]], path: Path) -> None:
    """Fig. 9 layout: CoM and ZMP (upper), CoM speed (lower), experiment
    (bold) against the models (thin), sagittal and lateral."""
    plt = _plt()
    kp, kd, paux = figs["k_p"], figs["k_d"], figs["p_aux_m"]
    fig, axes = plt.subplots(2, 2, figsize=(11, 6.5), sharex=True)
    for col, axis in enumerate(("sagittal", "lateral")):
        f, s = figs[axis], series[axis]
        tt = s["t"]
        m = _model_response(f["T_p_damped_s"], Z_C, len(tt), kp, f["k_d_realised_s"], paux)
        m0 = _model_response(f["T_p_s"], Z_C, len(tt), kp, kd, paux)
        ax = axes[0, col]
        ax.plot(tt, s["x"] * 100, "k", lw=2, label="CoM (experiment)")
        ax.plot(tt, s["p"] * 100, "r", lw=1.5, label="ZMP (experiment)")
        ax.plot(
            tt,
            m[:, 0] * 100,
            "k",
            lw=0.8,
            label=f"CoM model (T_p={f['T_p_damped_s'] * 1000:.0f} ms, realised k_d={f['k_d_realised_s']:.2f} s)",
        )
        ax.plot(tt, m[:, 2] * 100, "r--", lw=0.8, label="ZMP model")
        label0 = f"CoM model, commanded k_d (T_p={f['T_p_s'] * 1000:.0f} ms)"
        ax.plot(tt, m0[:, 0] * 100, color="0.6", lw=0.8, label=label0)
        ax.set_title(f"{axis}: step response, k_p={kp}, k_d={kd}, p_aux=2 cm")
        ax.set_ylabel("cm")
        ax.legend(fontsize=7)
        ax = axes[1, col]
        ax.plot(tt, s["v"] * 100, "k", lw=2, label="CoM speed (experiment)")
        ax.plot(tt, m[:, 1] * 100, "k", lw=0.8, label="model")
        ax.set_xlabel("time after the step [s]")
        ax.set_ylabel("cm/s")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def apply_t_p(figs: dict[str, Any], series: dict[str, dict[str, np.ndarray]], out: Path) -> dict[str, Any]:
    """``step-response --apply``: write the identified T_p into the gains as a
    TOML overlay (``liptrack ... --config DIR/identified-gains.toml``), give K
    before and after (the configured poles, eq. 27), and plot the responses of
    eqs. (22)-(24) with the old and the new T_p against the measured ones."""
    from controller.com_zmp.tracking import parse_poles, tracking_gains
    from liptrack.config import load_config

    tp = figs["identified_T_p_s"]
    if tp is None:
        raise RuntimeError(f"step-response --apply: {figs['identified_from']}; no T_p to apply")
    g = load_config().controller.gains
    poles = parse_poles(list(g.poles), g.z_c)
    K0 = tracking_gains(g.z_c, g.t_p, poles).tolist()
    K1 = tracking_gains(g.z_c, tp, poles).tolist()
    overlay = out / "identified-gains.toml"
    overlay.write_text(
        "# Written by `liptrack experiment step-response --apply`: the ZMP delay T_p of\n"
        f"# eq. (22) identified from truth ({figs['identified_from']}).\n"
        "# Load it with --config (an overlay on the defaults); K follows from the poles (eq. 27).\n"
        "[controller.gains]\n"
        f"t_p = {tp:.4f}\n"
    )
    plt = _plt()
    kp, kd, paux = figs["k_p"], figs["k_d"], figs["p_aux_m"]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    for ax, axis in zip(axes, ("sagittal", "lateral")):
        s_ = series[axis]
        tt = s_["t"]
        before = _model_response(g.t_p, Z_C, len(tt), kp, kd, paux)
        after = _model_response(tp, Z_C, len(tt), kp, kd, paux)
        ax.plot(tt, s_["x"] * 100, "k", lw=2, label="CoM (truth)")
        ax.plot(tt, s_["p"] * 100, "r", lw=1.2, alpha=0.7, label="ZMP (truth)")
        ax.plot(tt, before[:, 0] * 100, "b--", lw=1, label=f"model CoM, T_p {g.t_p * 1000:.0f} ms (before)")
        ax.plot(tt, after[:, 0] * 100, "g", lw=1, label=f"model CoM, T_p {tp * 1000:.0f} ms (after)")
        ax.plot(tt, after[:, 2] * 100, "g:", lw=1, label="model ZMP (after)")
        ax.set_title(f"{axis}: step response before / after --apply")
        ax.set_xlabel("time [s]")
        ax.legend(fontsize=7)
    axes[0].set_ylabel("[cm]")
    fig.suptitle(f"K before [{', '.join(f'{k:.3f}' for k in K0)}], after [{', '.join(f'{k:.3f}' for k in K1)}]")
    fig.tight_layout()
    fig.savefig(out / "step-response-apply.png", dpi=110)
    plt.close(fig)
    return {"t_p_s": tp, "overlay": str(overlay), "K_before": K0, "K_after": K1, "plot": "step-response-apply.png"}


# -------------------------------------------------------------------- walking
def truth_series(res: RunResult) -> dict[str, np.ndarray]:
    """The walk from truth, tick by tick while the first pattern plays: time (s
    from its start), truth CoM and centre of pressure, and the pattern's CoM
    and ZMP placed in the world (as :mod:`liptrack.lab.truth_figures` does)."""
    from liptrack.lab.truth_figures import place

    pats = res.data.get("patterns") or []
    if not pats:
        return {}
    pi = pats[0]
    by_tick = {(m.reset_count, m.tick): m for m in res.data["truth"]}
    com_p = place(pi.world_from_pattern, np.asarray(pi.com)[:, :2])
    zmp_p = place(pi.world_from_pattern, np.asarray(pi.zmp))
    rows = []
    fall = res.fall_time_s
    for i in range(len(pi.com)):
        tr = by_tick.get((pi.reset_count, pi.tick + i * pi.stride))
        if tr is None:
            continue
        t = i * pi.stride * pi.dt
        if fall is not None and t >= fall:
            break
        cop = tr.cop if tr.cop is not None else (np.nan, np.nan)
        rows.append((t, tr.com[0], tr.com[1], cop[0], cop[1], *com_p[i], *zmp_p[i]))
    a = np.array(rows, dtype=float).reshape(-1, 9)
    return {"t": a[:, 0], "com": a[:, 1:3], "cop": a[:, 3:5], "com_ref": a[:, 5:7], "zmp_ref": a[:, 7:9]}


def _walk_like(
    name: str,
    out: Path,
    opts: RunOptions,
    progress: Progress | None,
    title: str,
    extra: Callable[[Any, RunResult], None] | None = None,
) -> dict[str, Any]:
    """Run it and plot it like Figs. 12-13 and 15, from truth: the realised CoM
    and centre of pressure against the pattern's, in the world."""
    res = _run(opts, out, name, progress)
    figs = res.as_dict()
    ser = truth_series(res)
    if not ser or not len(ser["t"]):
        return figs
    plt = _plt()
    ts, com, com_r, zr, zm = ser["t"], ser["com"], ser["com_ref"], ser["zmp_ref"], ser["cop"]
    fig = plt.figure(figsize=(12, 8))
    ax = fig.add_subplot(3, 1, 1)
    ax.plot(com_r[:, 0], com_r[:, 1], "k", lw=0.8, label="CoM (pattern)")
    ax.plot(zr[:, 0], zr[:, 1], "r", lw=0.8, label="ZMP (pattern)")
    ax.plot(com[:, 0], com[:, 1], "k", lw=2, label="CoM (truth)")
    ax.plot(zm[:, 0], zm[:, 1], "r", lw=1.2, alpha=0.6, label="CoP (truth)")
    ax.set_aspect("equal")
    ax.set_title(f"{title}: top view, world [m], from the emulator's truth")
    ax.legend(fontsize=7, ncol=4)
    for k, lbl in ((0, "sagittal (x)"), (1, "lateral (y)")):
        ax = fig.add_subplot(3, 1, 2 + k)
        ax.plot(ts, com_r[:, k], "k", lw=0.8, label="CoM pattern")
        ax.plot(ts, zr[:, k], "r", lw=0.8, label="ZMP pattern")
        ax.plot(ts, com[:, k], "k", lw=2, label="CoM (truth)")
        ax.plot(ts, zm[:, k], "r", lw=1, alpha=0.6, label="CoP (truth)")
        ax.set_ylabel(f"{lbl} [m]")
        ax.legend(fontsize=7, ncol=4)
    ax.set_xlabel("time [s]")
    fig.tight_layout()
    fig.savefig(out / f"{name}.png", dpi=110)
    plt.close(fig)
    figs["plot"] = f"{name}.png"
    ok = ~np.isnan(zm[:, 0])
    figs["zmp_max_m"] = float(np.linalg.norm(zm[ok] - zr[ok], axis=1).max()) if ok.any() else None
    if extra is not None:
        extra(figs, res)
    return figs


def walk(out: Path, seed: int = 0, progress: Progress | None = None, short: bool = False) -> dict[str, Any]:
    """Fig. 11-13: 0.265 m steps, 1.1 s."""
    ov = {"steps": 3} if short else {}
    return _walk_like(
        "walk", out, RunOptions(scenario="walk", seed=seed, overrides=ov), progress, "walk 0.265 m / 1.1 s (Fig. 12-13)"
    )


def turn(out: Path, seed: int = 0, progress: Progress | None = None, short: bool = False) -> dict[str, Any]:
    """Fig. 14-16: the 90 degree clockwise turn; chest and pelvis roll/pitch/yaw."""

    def posture(figs: dict[str, Any], res: RunResult) -> None:
        plt = _plt()
        tele = [m for m in res.data["tele"] if m.state == "walking"]
        t0 = res.data["t0_tick"]
        ts = np.array([(m.tick - t0) * DT for m in tele])
        fig, axes = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
        yaw0 = tele[0].pelvis_rpy[2]
        for i, name in enumerate(("roll", "pitch", "yaw")):
            ax = axes[i]
            ch = np.degrees([m.chest_rpy[i] for m in tele])
            chr_ = np.degrees([m.chest_rpy_ref[i] for m in tele])
            pe = np.degrees([m.pelvis_rpy[i] for m in tele])
            per = np.degrees([m.pelvis_rpy_ref[i] for m in tele])
            if name == "yaw":  # the estimate's yaw is relative (unobservable): align its start
                ch = np.degrees(np.unwrap(np.radians(ch))) - math.degrees(yaw0) + chr_[0]
                pe = np.degrees(np.unwrap(np.radians(pe))) - math.degrees(yaw0) + per[0]
                chr_ = np.degrees(np.unwrap(np.radians(chr_)))
                per = np.degrees(np.unwrap(np.radians(per)))
            ax.plot(ts, ch, "k", lw=2, label="chest")
            ax.plot(ts, chr_, "k", lw=0.8, label="chest pattern")
            ax.plot(ts, pe, "b--", lw=2, label="pelvis")
            ax.plot(ts, per, "b--", lw=0.8, label="pelvis pattern")
            ax.set_ylabel(f"{name} [deg]")
            ax.legend(fontsize=7, ncol=4)
        axes[-1].set_xlabel("time [s]")
        fig.suptitle("Posture during the 90 degree turn (Fig. 16)")
        fig.tight_layout()
        fig.savefig(out / "turn-posture.png", dpi=110)
        plt.close(fig)
        figs["posture_plot"] = "turn-posture.png"
        ch_err = [math.hypot(m.chest_rpy[0] - m.chest_rpy_ref[0], m.chest_rpy[1] - m.chest_rpy_ref[1]) for m in tele]
        figs["chest_rms_deg"] = float(np.degrees(np.sqrt(np.mean(np.square(ch_err)))))

    ov = {"steps": 3, "turn_deg": -30.0} if short else {}
    return _walk_like(
        "turn",
        out,
        RunOptions(scenario="turn", seed=seed, overrides=ov),
        progress,
        "90 degree clockwise turn (Fig. 15)",
        posture,
    )


def pavement(
    out: Path, seed: int = 0, progress: Progress | None = None, rough_amp: float = 0.01, short: bool = False
) -> dict[str, Any]:
    """Fig. 17-18: the flat-ground pattern (0.2 m, 1.2 s) on a 3 degree slope and on rough ground."""
    figs: dict[str, Any] = {}
    plt = _plt()
    fig, axes = plt.subplots(2, 2, figsize=(13, 7), sharex="col")
    for col, terrain in enumerate(("slope:3", f"rough:{rough_amp}:{seed + 1}")):
        name = "pavement-slope" if col == 0 else "pavement-rough"
        ov = {"steps": 3} if short else {}
        res = _run(RunOptions(scenario="pavement", terrain=terrain, seed=seed, overrides=ov), out, name, progress)
        d = res.as_dict()
        tele = [m for m in res.data["tele"] if m.state == "walking"]
        t0 = res.data["t0_tick"]
        ts = np.array([(m.tick - t0) * DT for m in tele])
        ser = truth_series(res)
        if tele and ser:
            ax = axes[0, col]
            ax.plot(ser["t"], ser["com"][:, 0], "k", lw=2, label="CoM (truth)")
            ax.plot(ser["t"], ser["cop"][:, 0], "r", lw=1, alpha=0.7, label="CoP (truth)")
            ax.plot(ser["t"], ser["zmp_ref"][:, 0], "r", lw=0.6, ls="--", label="ZMP pattern")
            ax.set_title(f"{terrain}: walking direction, world [m] (Fig. 18a)")
            ax.legend(fontsize=7)
            ax = axes[1, col]
            ax.plot(ts, np.degrees([m.foot_r[1] for m in tele]), label="right ankle pitch control")
            ax.plot(ts, np.degrees([m.foot_l[1] for m in tele]), label="left ankle pitch control")
            ax.set_ylabel("deg (eq. 17)")
            ax.set_xlabel("time [s]")
            ax.legend(fontsize=7)
            d["ankle_pitch_mean_deg"] = float(np.degrees(np.mean([m.foot_r[1] + m.foot_l[1] for m in tele]) / 2))
        figs["slope" if col == 0 else "rough"] = d
    fig.tight_layout()
    fig.savefig(out / "pavement.png", dpi=110)
    plt.close(fig)
    figs["plot"] = "pavement.png"
    return figs


# ----------------------------------------------------------------- push-sweep
PUSH_DIRS = {
    "forward": (1.0, 0.0),
    "backward": (-1.0, 0.0),
    "left": (0.0, 1.0),
    "right": (0.0, -1.0),
    "sideways": (0.0, 1.0),  # = left (earlier sweeps)
}
PUSH_DURATION = 0.1
WALK_STEPS = 4
PHASES: dict[str, tuple[float, str]] = {
    "walking": (1.0 + 1.1 + 0.5 * 0.88, "middle of the second single support (right foot in support)"),
    "walking-double": (1.0 + 0.88 + 0.11, "middle of the first double support"),
    "walking-early": (1.0 + 1.1 + 0.25 * 0.88, "early in the second single support (a quarter in)"),
    "walking-late": (1.0 + 1.1 + 0.75 * 0.88, "late in the second single support (three quarters in)"),
}
"""Walking conditions: (push time from the pattern's start in s, description),
on the 4-step walk (0.265 m, 1.1 s, 20 % double support)."""
WALK_PUSH_PHASE = PHASES["walking"][1]
STAND_PUSH_AT = 0.5


def ankle_limit(direction: str, condition: str = "standing") -> float:
    """Impulse (N s) that puts the capture point on the edge of the support
    polygon (LIPM, ankle strategy): an impulse I moves the capture point by
    I / (M omega), so the limit is M omega d, d the distance from the
    pattern's capture point at the push to the polygon's edge in the push's
    direction (the feet the pattern stands on then)."""
    pat, k = _pushed_pattern(condition)
    return MASS * omega(Z_C) * _edge_distance(pat, k, PUSH_DIRS[direction])


def _pushed_pattern(condition: str) -> tuple[Any, int]:
    """The pattern a push sweep's condition runs, and the sample of its push."""
    from controller.motion.pattern_io import builtin_cached

    kin = _kin()
    if condition == "standing":
        pat = builtin_cached("stand", kin, duration_s=1.0)
        k = 0
    else:
        pat = builtin_cached("walk", kin, steps=WALK_STEPS)
        k = int(round(PHASES[condition][0] / pat.dt))
    return pat, k


def ankle_limit_over_pattern(direction: str, condition: str = "standing") -> float:
    """Impulse (N s) beyond which no ankle strategy survives the push on the
    pattern's own footholds and timing (LIPM, liptrack/maths/capture.py): the
    distance from the pattern's ZMP to the edge of the supports it stands on,
    in the push's direction, averaged over the future with the pendulum's time
    constant, for a push of :data:`PUSH_DURATION`. Unlike :func:`ankle_limit`
    it counts the feet the pattern lifts and lands after the push."""
    from liptrack.maths.capture import ankle_impulse_limit

    pat, k = _pushed_pattern(condition)
    margins = _support_margins(pat, k, PUSH_DIRS[direction])
    return ankle_impulse_limit(margins, pat.dt, omega(Z_C), MASS, PUSH_DURATION)


def _support_margins(pat: Any, k: int, d: tuple[float, float]) -> np.ndarray:
    """For each sample from ``k`` on: how far (m) the ZMP could move from the
    pattern's along ``d`` within the soles the pattern stands on then (the
    support function of those soles' corners in ``d``, less the pattern ZMP's)."""
    dv = np.asarray(d, dtype=float)
    out = np.empty(pat.n - k)
    for j in range(k, pat.n):
        reach = float((np.asarray(_support_corners(pat, j)) @ dv).max())
        out[j - k] = reach - float(np.asarray(pat.zmp[j][:2]) @ dv)
    return out


def _support_corners(pat: Any, j: int) -> list[tuple[float, float]]:
    """The corners (x, y, m) of the soles the pattern stands on at sample ``j``."""
    from liptrack.maths.geometry import rectangle_pts
    from liptrack.maths.rotations import yaw_of
    from simrobot.constants import SOLE_X_RANGE, SOLE_Y_RANGE

    sup = pat.support_name(j)
    pts: list[tuple[float, float]] = []
    for side, key, p in (("right", "r", pat.p_r[j]), ("left", "l", pat.p_l[j])):
        if sup in ("double", side):
            pts += rectangle_pts(p[0], p[1], yaw_of(pat.rotations(key)[j]), SOLE_X_RANGE, SOLE_Y_RANGE)
    return pts


_KIN: Any = None


def _kin() -> Any:
    global _KIN
    if _KIN is None:
        from controller.motion.kinematics import Kinematics

        _KIN = Kinematics()
    return _KIN


def _edge_distance(pat: Any, k: int, d: tuple[float, float]) -> float:
    """Distance (m) from the pattern's capture point at sample ``k`` to the edge
    of its support polygon along ``d`` (0 if the capture point is outside)."""
    from liptrack.maths.geometry import contains, convex_hull_pts

    hull = np.array(convex_hull_pts(_support_corners(pat, k)))
    w = omega(Z_C)
    cp = np.asarray(pat.com[k][:2]) + np.asarray(pat.com_vel[k][:2]) / w
    if not contains(hull, cp):
        return 0.0
    lo, hi = 0.0, 1.0
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if contains(hull, cp + mid * np.asarray(d)):
            lo = mid
        else:
            hi = mid
    return lo


_interrupted = threading.Event()


def _survives(impulse: float, direction: str, condition: str, stabilizer: bool, seed: int, pool: Pool) -> bool:
    if _interrupted.is_set():
        raise RuntimeError("interrupted")
    dx, dy = PUSH_DIRS[direction]
    f = impulse / PUSH_DURATION
    if condition != "standing":
        at = PHASES[condition][0]
        opts = RunOptions(
            scenario="walk",
            overrides={"steps": WALK_STEPS},
            seed=seed,
            stabilizer=stabilizer,
            pushes=[(at, (dx * f, dy * f, 0.0), PUSH_DURATION)],
        )
    else:
        opts = RunOptions(
            scenario="stand",
            seed=seed,
            stabilizer=stabilizer,
            duration=4.0,
            pushes=[(STAND_PUSH_AT, (dx * f, dy * f, 0.0), PUSH_DURATION)],
        )
    res = pool.run(opts)
    if not res.ok:
        raise RuntimeError(res.error)
    return not res.fell


def bisect_impulse(
    direction: str,
    walking: bool | str,
    stabilizer: bool,
    seed: int,
    pool: Pool | None = None,
    hi: float = 40.0,
    tol: float = 1.0,
) -> dict[str, Any]:
    """Largest survivable impulse by bisection on [0, hi] (N s). The trials run
    on ``pool`` (default: a local Ray instance with one worker)."""
    own = pool is None
    pool = pool or RayPool(workers=1)
    condition = walking if isinstance(walking, str) else ("walking" if walking else "standing")
    lo = 0.0
    trials = []
    if not _survives(0.0, direction, condition, stabilizer, seed, pool):
        return {"max_impulse_ns": 0.0, "trials": [(0.0, False)]}
    trials.append((0.0, True))
    if _survives(hi, direction, condition, stabilizer, seed, pool):
        return {"max_impulse_ns": hi, "trials": [*trials, (hi, True)], "capped": True}
    trials.append((hi, False))
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        ok = _survives(mid, direction, condition, stabilizer, seed, pool)
        trials.append((mid, ok))
        lo, hi = (mid, hi) if ok else (lo, mid)
    if own:
        pool.close()  # type: ignore[attr-defined]
    return {"max_impulse_ns": lo, "trials": trials}


def push_sweep(
    out: Path,
    seed: int = 0,
    progress: Progress | None = None,
    workers: int = 1,
    directions: tuple[str, ...] = ("forward", "backward", "left", "right"),
    tol: float = 1.0,
    hi: float = 40.0,
    pool: Pool | None = None,
    conditions: tuple[str, ...] = ("standing", "walking-double", "walking-early", "walking-late"),
) -> dict[str, Any]:
    """Largest survivable push per condition (standing, or walking at a phase of
    :data:`PHASES`), direction and stabilizer on/off, against the LIPM ankle
    limit of that condition. The bisections run side by side; their trials are
    Ray tasks on ``pool`` (default: a local Ray instance with ``workers`` trials
    at once; see :class:`~liptrack.lab.batch.RayPool` for a cluster)."""
    jobs = [(d, w, s) for w in conditions for d in directions for s in (True, False)]
    done = 0
    results: dict[str, Any] = {}
    own = pool is None
    pool = pool or RayPool(workers=max(1, workers))

    def one(job: tuple[str, str, bool]) -> tuple[tuple[str, str, bool], dict[str, Any]]:
        d, w, s = job
        return job, bisect_impulse(d, w, s, seed, pool, hi=hi, tol=tol)

    # one thread per bisection: the pool's free slots set how many trials run at once
    ex = ThreadPoolExecutor(max_workers=len(jobs))
    _interrupted.clear()
    try:
        for job, r in ex.map(one, jobs):
            d, w, s = job
            key = f"{w}/{d}/{'on' if s else 'off'}"
            results[key] = r
            done += 1
            if progress:
                progress("push-sweep", done / len(jobs))
    except BaseException:
        # interrupted: drop the trials not started; running ones end after their trial
        _interrupted.set()
        raise
    finally:
        ex.shutdown(wait=True, cancel_futures=True)
        if own:
            pool.close()  # type: ignore[attr-defined]
    table = []
    for w in conditions:
        for d in directions:
            if f"{w}/{d}/on" not in results:
                continue
            on = results[f"{w}/{d}/on"]["max_impulse_ns"]
            off = results[f"{w}/{d}/off"]["max_impulse_ns"]
            lim = ankle_limit(d, w)
            lim_p = ankle_limit_over_pattern(d, w)
            table.append(
                {
                    "condition": w,
                    "phase": "standing, double support" if w == "standing" else PHASES[w][1],
                    "direction": d,
                    "stabilizer_on_ns": on,
                    "stabilizer_off_ns": off,
                    "ankle_limit_ns": lim,
                    "on_over_limit": on / lim if lim > 0 else None,
                    "off_over_limit": off / lim if lim > 0 else None,
                    "pattern_limit_ns": lim_p,
                    "on_over_pattern_limit": on / lim_p if lim_p > 0 else None,
                }
            )
    plt = _plt()
    fig, ax = plt.subplots(figsize=(9, 4))
    labels = [f"{r['condition']}\n{r['direction']}" for r in table]
    xs = np.arange(len(table))
    ax.bar(xs - 0.2, [r["stabilizer_on_ns"] for r in table], 0.4, label="stabilizer on")
    ax.bar(xs + 0.2, [r["stabilizer_off_ns"] for r in table], 0.4, label="stabilizer off")
    ax.plot(xs, [r["ankle_limit_ns"] for r in table], "k_", ms=30, mew=2, label="LIPM ankle limit, support at the push")
    ax.plot(
        xs,
        [r["pattern_limit_ns"] for r in table],
        "r_",
        ms=30,
        mew=2,
        label="LIPM ankle limit over the pattern's supports",
    )
    ax.set_xticks(xs, labels, fontsize=8)
    ax.set_ylabel("largest survivable impulse [N s]")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "push-sweep.png", dpi=110)
    plt.close(fig)
    return {
        "table": table,
        "trials": results,
        "push_duration_s": PUSH_DURATION,
        "walking_phase": WALK_PUSH_PHASE,
        "resolution_ns": tol,
        "plot": "push-sweep.png",
        "trials_by_node": dict(getattr(pool, "done_by", {})),
    }


# ------------------------------------------------------------------------- all
def run_experiment(
    name: str,
    out: Path,
    seed: int = 0,
    progress: Progress | None = None,
    workers: int = 1,
    short: bool = False,
    pool: Pool | None = None,
    seeds: int = 10,
    plants: tuple[str, ...] = ("realistic",),
    apply: bool = False,
) -> dict[str, Any]:
    """Run one experiment (or ``all``); ``short`` is a quick, rough version for
    tests. push-sweep's and robustness's trials run on ``pool`` if given, else
    on ``workers`` local pairs; robustness runs ``seeds`` seeds from ``seed``
    on each of ``plants``."""
    out.mkdir(parents=True, exist_ok=True)
    if pool is None and name in ("push-sweep", "robustness", "terrain", "all"):
        with RayPool(workers=max(1, workers)) as own:
            return run_experiment(name, out, seed, progress, workers, short, own, seeds, plants, apply)
    if name == "step-response":
        figs = step_response(out, seed, progress, apply)
    elif name == "foot-loop":
        from liptrack.lab.foot_loop import foot_loop

        figs = foot_loop(out, seed, progress, short)
    elif name == "walk":
        figs = walk(out, seed, progress, short)
    elif name == "turn":
        figs = turn(out, seed, progress, short)
    elif name == "pavement":
        figs = pavement(out, seed, progress, short=short)
    elif name == "push-sweep":
        figs = (
            push_sweep(
                out,
                seed,
                progress,
                workers=workers,
                directions=("sideways",),
                tol=10.0,
                hi=20.0,
                pool=pool,
                conditions=("standing", "walking"),
            )
            if short
            else push_sweep(out, seed, progress, workers=workers, pool=pool)
        )
    elif name == "robustness":
        from liptrack.lab.robustness import robustness

        figs = robustness(out, seed, progress, workers, short, 2 if short else seeds, plants, pool)
    elif name == "terrain":
        from liptrack.lab.terrain_map import terrain_sweep

        figs = terrain_sweep(out, seed, progress, workers, short, min(seeds, 10), pool)
    elif name == "all":
        figs = {
            n: run_experiment(n, out, seed, progress, workers, short, pool, seeds, plants, apply) for n in EXPERIMENTS
        }
        (out / "summary.md").write_text(summary_markdown(figs))
    else:
        raise ValueError(f"unknown experiment {name!r}; one of {', '.join((*EXPERIMENTS, 'all'))}")
    (out / f"{name}.json").write_text(json.dumps(figs, indent=1, default=float))
    return figs


def summary_markdown(figs: dict[str, Any]) -> str:
    L = ["# liptrack: the paper's experiments", ""]
    sr = figs.get("step-response")
    if sr:
        L += [
            "## Step response (Section IV-B, Fig. 9)",
            "",
            f"Identified ZMP delay T_p (eqs. 22-24, with the realised velocity gain k_d fitted): sagittal "
            f"{sr['sagittal']['T_p_damped_s'] * 1000:.0f} ms (k_d {sr['sagittal']['k_d_realised_s']:.2f} s), lateral "
            f"{sr['lateral']['T_p_damped_s'] * 1000:.0f} ms (k_d {sr['lateral']['k_d_realised_s']:.2f} s), "
            f"commanded k_d {sr['k_d']} s; paper: 50 ms. "
            f"Fit rms CoM {sr['sagittal']['fit_rms_com_damped_m'] * 1000:.1f} / "
            f"{sr['lateral']['fit_rms_com_damped_m'] * 1000:.1f} mm (the paper's model with the commanded k_d: "
            f"T_p {sr['sagittal']['T_p_s'] * 1000:.0f} / {sr['lateral']['T_p_s'] * 1000:.0f} ms, rms "
            f"{sr['sagittal']['fit_rms_com_m'] * 1000:.1f} / {sr['lateral']['fit_rms_com_m'] * 1000:.1f} mm); "
            "z_c fitted "
            f"{sr['sagittal']['z_c_fit_m']:.2f} / {sr['lateral']['z_c_fit_m']:.2f} m. "
            f"Suggested T_p: {sr['suggested_T_p_s']:.3f} s.",
            "",
            "![](step-response.png)",
            "",
        ]
    fl = figs.get("foot-loop")
    if fl:
        L += ["## The foot torque loop in single support (eq. 14), identified", ""]
        for name, hz in (("config", fl["foot_notch_hz"]), ("compared", fl["compared_notch_hz"])):
            for axis in ("roll", "pitch"):
                d = fl[f"{name}_{axis}"]
                L.append(
                    f"* notch {hz:g} Hz (0: off), {axis}: input sensitivity peak |S| {d['est_s_peak']:.2f} "
                    f"at {d['est_s_peak_hz']:.1f} Hz (loop gain {d['est_l_at_peak']:.2f}, "
                    f"{d['est_l_phase_at_peak_deg']:.0f} deg), {d['windows']} windows"
                )
        L += ["", "![](foot-loop.png)", ""]
    for n, title in (("walk", "Walk (Fig. 11-13)"), ("turn", "Turn (Fig. 14-16)")):
        w = figs.get(n)
        if w:
            L += [
                f"## {title}",
                "",
                f"fell: {w['fell']}, steps: {w['steps_completed']}, distance {w['distance_m']:.2f} m, "
                f"yaw {w['yaw_deg']:.0f} deg; CoM rms {w.get('com_rms_m', float('nan')) * 1000:.1f} mm, "
                f"ZMP rms {w.get('zmp_rms_m', float('nan')) * 1000:.1f} mm.",
                "",
                f"![]({n}.png)",
                "",
            ]
            if n == "turn":
                L += ["![](turn-posture.png)", ""]
    p = figs.get("pavement")
    if p:
        L += ["## Pavement (Fig. 17-18)", ""]
        for k in ("slope", "rough"):
            d = p[k]
            L.append(
                f"* {d['terrain']}: fell {d['fell']}, distance {d['distance_m']:.2f} m, steps {d['steps_completed']}"
            )
        L += ["", "![](pavement.png)", ""]
    ps = figs.get("push-sweep")
    if ps:
        L += [
            "## Push sweep",
            "",
            f"Pushes of {ps['push_duration_s']} s on the pelvis, walking at the phase of each row; "
            f"bisection to {ps['resolution_ns']} N s. The LIPM ankle limit is M omega d, d from the "
            "pattern's capture point at the push to the support polygon's edge in the push's direction. "
            "The limit over the pattern is the largest push an ankle strategy could take on the pattern's "
            "own footholds and timing: the ZMP's room to the supports' edge, averaged over the supports of "
            "the next tenths of a second with the pendulum's time constant (liptrack/maths/capture.py).",
            "",
            "| condition | direction | on [N s] | off [N s] | LIPM ankle limit [N s] | on/limit "
            "| limit over the pattern [N s] | on/that limit |",
            "|---|---|---|---|---|---|---|---|",
        ]

        def num(x: float | None, spec: str) -> str:
            return "-" if x is None else format(x, spec)

        for r in ps["table"]:
            L.append(
                f"| {r['condition']} | {r['direction']} | {r['stabilizer_on_ns']:.1f} | "
                f"{r['stabilizer_off_ns']:.1f} | {r['ankle_limit_ns']:.1f} | {num(r['on_over_limit'], '.2f')} | "
                f"{num(r.get('pattern_limit_ns'), '.1f')} | {num(r.get('on_over_pattern_limit'), '.2f')} |"
            )
        L += ["", "![](push-sweep.png)", ""]
    return "\n".join(L)
