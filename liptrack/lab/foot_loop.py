"""The foot torque loop in single support, identified (issue 17: each loop on its own).

Eq. (14) tilts a support foot to realise its target torque. On HRP-4C-like
hardware the ankle is position-servoed, so what the loop acts on is the
plant from the commanded tilt of the foot (eq. 15) to the ankle torque the
F/T sensor measures: the servo and the foot's bush in series, the body
swinging over them, and the actuation delay. This module measures that
plant and the closed loop around it while the robot walks:

* the robot steps in place with long single supports (3 s steps);
* a random-phase multisine (``BAND_HZ``, one period of ``N`` ticks) is
  added to the right foot's commanded tilt about one axis
  (:attr:`controller.stabilizer.Stabilizer.test_input`);
* over windows of ``N`` ticks inside the right foot's single supports, the
  cross-spectra with that input give, bin by bin,
  - P = tau / theta: the plant, commanded tilt to measured reaction torque
    (N m/rad; its phase is near 180 degrees at low frequency, the reaction
    sign);
  - S = theta / u: the loop's sensitivity at the foot's input (how much
    the loop amplifies, |S| > 1, or rejects, |S| < 1, a disturbance there);
  - L = 1 / S - 1: the loop gain seen there (|L| near 1 with a phase near
    -180 degrees is a loop near instability).

The input is uncorrelated with everything else that moves the foot (the
walk, the noise), so the estimates are unbiased with the loop closed; the
walk's own motion is large below about 2 Hz, where the estimates scatter.

It runs in-process, on the same ``Core`` and ``Emulator`` as the services
(no network): the input must reach the tick at the tick. Figures come from
the controller's sensors (the F/T torque, its own commanded tilt), so they
are the loop's as the controller sees it, not truth: the JSON names them so.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from liptrack.config import Config, load_config

DT = 0.005
N = 256
"""Ticks of one window, and of the multisine's period (1.28 s; bins 0.78 Hz apart)."""
BAND_HZ = (0.7, 30.0)
SETTLE_TICKS = 60
"""Ticks into a single support before a window may start (0.3 s after lift-off)."""
GAIT = {"step_length": 0.0, "step_period": 3.0, "double_support_ratio": 0.1}
AXES = ("roll", "pitch")


def multisine(n: int, dt: float, amp: float, seed: int, band: tuple[float, float] = BAND_HZ) -> np.ndarray:
    """One period (``n`` samples) of a multisine with equal power in every
    bin of ``band`` (Hz) and random phases, scaled to the peak ``amp``."""
    f = np.fft.rfftfreq(n, dt)
    spec = np.zeros(len(f), complex)
    on = (f >= band[0]) & (f <= band[1])
    spec[on] = np.exp(1j * np.random.default_rng(seed).uniform(0.0, 2.0 * math.pi, int(on.sum())))
    x = np.fft.irfft(spec, n)
    return x * (amp / np.abs(x).max())


def frequency_response(
    u: np.ndarray, theta: np.ndarray, tau: np.ndarray, inside: np.ndarray, n: int = N, dt: float = DT
) -> dict[str, Any]:
    """P = tau / theta and S = theta / u by cross-spectra with ``u`` over
    windows of ``n`` samples that lie wholly where ``inside`` is true (each
    window's mean removed), in the bins of ``BAND_HZ``. Pure."""
    u, theta, tau, inside = (np.asarray(a) for a in (u, theta, tau, inside))
    suu = sut = sth = 0.0
    windows, i = 0, 0
    while i + n <= len(u):
        if inside[i : i + n].all():
            fu = np.fft.rfft(u[i : i + n] - u[i : i + n].mean())
            fth = np.fft.rfft(theta[i : i + n] - theta[i : i + n].mean())
            fta = np.fft.rfft(tau[i : i + n] - tau[i : i + n].mean())
            suu = suu + np.abs(fu) ** 2
            sut = sut + np.conj(fu) * fta
            sth = sth + np.conj(fu) * fth
            windows += 1
            i += n
        else:
            i += 1
    f = np.fft.rfftfreq(n, dt)
    on = (f >= BAND_HZ[0]) & (f <= BAND_HZ[1])
    if windows == 0:
        raise ValueError("no window of the identification lies inside a single support")
    P = sut[on] / sth[on]
    S = sth[on] / suu[on]
    return {"f_hz": f[on], "P": P, "S": S, "L": 1.0 / S - 1.0, "windows": windows}


def identify(cfg: Config, axis: str, amp_rad: float = 0.003, steps: int = 14) -> dict[str, Any]:
    """Walk in place on the emulator of ``cfg`` (its seed, terrain, plant) with
    the multisine on the right foot's ``axis`` ("roll" or "pitch"); returns
    :func:`frequency_response` of that foot plus ``fell``."""
    from controller.daemon import Core
    from simrobot.emulator import Emulator

    a = AXES.index(axis)
    ms = multisine(N, DT, amp_rad, cfg.sim.seed + 1000)
    core, emu = Core(cfg), Emulator(cfg.sim)
    try:
        core.reset_count = emu.sensors().reset_count
        u, th, tau, inside = [], [], [], []
        run, started, fell = 0, False, False
        for k in range(int(120.0 / DT)):
            s = emu.sensors()
            core.last_tick = s.tick
            x = float(ms[k % N]) if started else 0.0
            core.stab.test_input = (x, 0.0) if a == 0 else (0.0, x)
            emu.set_command(core.step(s))
            emu.step()
            if k == 200:
                core.request_start("walk", None, None, {**GAIT, "steps": steps})
                started = True
            log = core.stab.log
            in_ss = core.state == "walking" and log.get("support") == "right"
            run = run + 1 if in_ss else 0
            u.append(x)
            th.append(float(log["foot_mod_r"][a]) if log.get("foot_mod_r") is not None else 0.0)
            tau.append(float(log["tau_r"][a]) if "tau_r" in log else 0.0)
            inside.append(run > SETTLE_TICKS)
            if core.state == "fallen":
                fell = True
                break
            if started and k > 400 and core.state != "walking" and core.queued is None:
                break
    finally:
        core.executor.shutdown(wait=False)
    fr = frequency_response(np.array(u), np.array(th), np.array(tau), np.array(inside))
    fr["fell"] = fell
    return fr


def summarise(fr: dict[str, Any], lo_hz: float = 3.0) -> dict[str, Any]:
    """The figures of one identification, for JSON: the sensitivity's peak
    at or above ``lo_hz`` (below it the walk's own motion scatters the
    estimates) and the curves."""
    f, S, P, L = fr["f_hz"], fr["S"], fr["P"], fr["L"]
    on = f >= lo_hz
    j = int(np.argmax(np.where(on, np.abs(S), 0.0)))
    return {
        "est_s_peak": float(abs(S[j])),
        "est_s_peak_hz": float(f[j]),
        "est_l_at_peak": float(abs(L[j])),
        "est_l_phase_at_peak_deg": float(math.degrees(np.angle(L[j]))),
        "windows": int(fr["windows"]),
        "fell": bool(fr["fell"]),
        "curves": {
            "f_hz": [float(x) for x in f],
            "est_p_abs_nm_per_rad": [float(abs(x)) for x in P],
            "est_p_phase_deg": [float(math.degrees(np.angle(x))) for x in P],
            "est_s_abs": [float(abs(x)) for x in S],
        },
    }


def foot_loop(out: Path, seed: int = 0, progress: Any = None, short: bool = False) -> dict[str, Any]:
    """``liptrack experiment foot-loop``: both axes of the right foot on the
    config in force ($LIPTRACK_CONFIG or the default), and the same with the
    notch off when it is on (and at 5.5 Hz when it is off), one PNG."""
    import os

    cfg = load_config(os.environ.get("LIPTRACK_CONFIG"))
    cfg = replace(cfg, sim=replace(cfg.sim, seed=seed))
    g = cfg.controller.gains
    other_hz = 0.0 if g.foot_notch_hz > 0.0 else 5.5
    other = replace(cfg, controller=replace(cfg.controller, gains=replace(g, foot_notch_hz=other_hz, foot_notch_q=1.0)))
    figs: dict[str, Any] = {"seed": seed, "foot_notch_hz": g.foot_notch_hz, "compared_notch_hz": other_hz}
    runs = [("config", cfg), ("compared", other)]
    steps = 6 if short else 14
    total = len(runs) * len(AXES)
    for i, (name, c) in enumerate(runs):
        for j, axis in enumerate(AXES):
            figs[f"{name}_{axis}"] = summarise(identify(c, axis, steps=steps))
            if progress:
                progress("foot-loop", (i * len(AXES) + j + 1) / total)
    _plot(figs, out / "foot-loop.png")
    return figs


def _plot(figs: dict[str, Any], path: Path) -> None:
    from liptrack.lab.experiments import _plt

    plt = _plt()
    fig, axes = plt.subplots(3, 2, figsize=(12, 9), sharex=True)

    def notch_label(hz: float) -> str:
        return f"notch {hz:g} Hz" if hz > 0.0 else "notch off"

    label = {"config": notch_label(figs["foot_notch_hz"]), "compared": notch_label(figs["compared_notch_hz"])}
    for col, axis in enumerate(AXES):
        for name, style in (("config", "k"), ("compared", "r--")):
            d = figs[f"{name}_{axis}"]["curves"]
            axes[0, col].semilogy(d["f_hz"], d["est_p_abs_nm_per_rad"], style, label=label[name])
            axes[1, col].plot(d["f_hz"], d["est_p_phase_deg"], style)
            axes[2, col].plot(d["f_hz"], d["est_s_abs"], style, label=label[name])
        axes[0, col].set_title(f"right foot {axis}, single support: commanded tilt -> F/T torque")
        axes[0, col].set_ylabel("|P| [N m/rad]")
        axes[1, col].set_ylabel("phase P [deg]")
        axes[2, col].set_ylabel("|S| (input sensitivity)")
        axes[2, col].axhline(1.0, color="0.6", lw=0.8)
        axes[2, col].set_xlabel("frequency [Hz]")
        axes[0, col].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
