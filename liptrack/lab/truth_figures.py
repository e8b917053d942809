"""Tracking figures from the emulator's ground truth and the announced pattern.

The controller's own figures (its CoM estimate against the pattern, in its own
ground frame) say whether it agrees with itself. These say how the robot
walked, from what the emulator measured:

* ``com_rms_m``: the truth CoM (x, y) against the pattern's CoM, in the world;
* ``zmp_rms_m``: the truth centre of pressure against the pattern's ZMP;
* ``zmp_mod_rms_m``: the truth centre of pressure against the controller's
  modified ZMP p^d* (eq. 26) of the same tick: how well the posture/force
  layer realises the ZMP it is asked for;
* ``zmp_mod_rms_double_m``, ``zmp_mod_rms_single_m``: the same over the
  ticks of double and of single support (the pattern's phase);
* ``zmp_mod_model_tp_m``: what a posture/force layer that realised p^d*
  exactly as the paper's model assumes (eq. 22: a first-order lag of
  ``t_p`` s, by default the paper's 50 ms) would score as ``zmp_mod_rms_m`` on the same p^d*
  (the rms of that lag's output against its input). It is a model figure,
  not a measurement: it says how far the paper's own premise puts the truth
  CoP from p^d* on this walk, and so what ``zmp_mod_rms_m`` can be read
  against (docs/equations.md);
* ``foot_err_max_m``: the worst distance between a landed sole (truth) and
  its footstep in the plan.

The pattern frame is placed in the world by the ``world_from_pattern`` the
controller announces with each pattern (:class:`~liptrack.wire.PatternInfo`).
The controller's world is the frame of its first pattern, which the robot's
start pose defines; ``start_offset_m`` is how far the truth feet were from the
pattern's feet when the first pattern started (a check of that placement).

p^d* is computed by the controller in its ground frame (Fig. 8), which is
defined by the feet; here it is placed on the truth feet's ground frame of the
same support phase, so that the comparison measures the force control and not
the drift of the robot's position.

The ``est_`` figures are the controller's own (its telemetry), kept apart.
Pure numpy: the callers collect the messages.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from liptrack import wire
from liptrack.maths.rotations import mean_yaw, quat_to_matrix, yaw_of

LANDING_SETTLE_TICKS = 20
"""A footstep's truth position is read this many ticks (0.1 s) after its planned
landing, in the double support that follows, when the sole has settled."""


def _rms(x: list[float] | np.ndarray) -> float | None:
    a = np.asarray(x, dtype=float)
    return float(np.sqrt(np.mean(a * a))) if a.size else None


def _max(x: list[float] | np.ndarray) -> float | None:
    a = np.asarray(x, dtype=float)
    return float(a.max()) if a.size else None


def place(wfp: list[float] | np.ndarray, p: np.ndarray) -> np.ndarray:
    """Points (..., 2) of the pattern frame in the world, by ``wfp`` = (x, y, yaw)."""
    c, s = math.cos(wfp[2]), math.sin(wfp[2])
    p = np.asarray(p, dtype=float)
    out = np.empty((*p.shape[:-1], 2))
    out[..., 0] = wfp[0] + c * p[..., 0] - s * p[..., 1]
    out[..., 1] = wfp[1] + s * p[..., 0] + c * p[..., 1]
    return out


def truth_ground_frame(tr: wire.Truth, support: str) -> tuple[np.ndarray, float]:
    """Fig. 8 applied to the truth soles: origin (x, y) and yaw (rad)."""
    yr = yaw_of(quat_to_matrix(tr.sole_quat_r))
    yl = yaw_of(quat_to_matrix(tr.sole_quat_l))
    if support == "right":
        return np.array(tr.sole_pos_r[:2]), yr
    if support == "left":
        return np.array(tr.sole_pos_l[:2]), yl
    return 0.5 * (np.array(tr.sole_pos_r[:2]) + np.array(tr.sole_pos_l[:2])), mean_yaw(yr, yl)


def place_on_truth_feet(tr: wire.Truth, support: str, p_local: list[float] | np.ndarray) -> tuple[float, float]:
    """A point (x, y) of the controller's ground frame (Fig. 8: p^d*, say)
    placed on the ground frame of the truth soles for ``support``, world, m."""
    o, yaw = truth_ground_frame(tr, support)
    c, s = math.cos(yaw), math.sin(yaw)
    return (o[0] + c * p_local[0] - s * p_local[1], o[1] + s * p_local[0] + c * p_local[1])


def lag_rms(points: np.ndarray, t_p: float, dt: float) -> float | None:
    """The rms distance (m) between a sequence of points ``(n, 2)`` (m, one
    per ``dt`` s) and its first-order lag of time constant ``t_p`` s, eq.
    (22)'s model of the realised ZMP (the lag starts on the first point)."""
    p = np.asarray(points, dtype=float)
    if len(p) == 0:
        return None
    a = 1.0 - math.exp(-dt / t_p)
    y = p[0].copy()
    acc = 0.0
    for i in range(1, len(p)):
        y += a * (p[i] - y)
        d = p[i] - y
        acc += float(d @ d)
    return math.sqrt(acc / len(p))


def tracking_figures(
    truth: list[wire.Truth],
    tele: list[wire.Telemetry],
    patterns: list[wire.PatternInfo],
    until_tick: int | None = None,
    t_p: float = 0.05,
) -> dict[str, Any]:
    """The figures over every tick a pattern was played (before ``until_tick``,
    e.g. a fall). Ticks of another reset than the pattern's are ignored.
    ``t_p``: the ZMP delay (s) of the model figure ``zmp_mod_model_tp_m``."""
    by_tick = {(m.reset_count, m.tick): m for m in truth}
    tele_by = {(m.reset_count, m.tick): m for m in tele}
    com_err: list[float] = []
    zmp_err: list[float] = []
    mod_err: list[float] = []
    mod_err_double: list[float] = []
    mod_err_single: list[float] = []
    mod_runs: list[tuple[list[tuple[float, float]], float]] = []  # p^d* on the truth feet, and dt, per pattern
    foot_err: list[float] = []
    start_offset = None
    pats = sorted(patterns, key=lambda p: (p.reset_count, p.tick))
    for j, pi in enumerate(pats):
        nxt = pats[j + 1] if j + 1 < len(pats) and pats[j + 1].reset_count == pi.reset_count else None
        last = pi.tick + (len(pi.com) - 1) * pi.stride
        if nxt is not None:
            last = min(last, nxt.tick - 1)
        if until_tick is not None:
            last = min(last, until_tick - 1)
        com_w = place(pi.world_from_pattern, np.asarray(pi.com)[:, :2])
        zmp_w = place(pi.world_from_pattern, np.asarray(pi.zmp))
        for i in range(len(pi.com)):
            tick = pi.tick + i * pi.stride
            if tick > last:
                break
            tr = by_tick.get((pi.reset_count, tick))
            if tr is None:
                continue
            com_err.append(math.hypot(tr.com[0] - com_w[i, 0], tr.com[1] - com_w[i, 1]))
            if tr.cop is not None:
                zmp_err.append(math.hypot(tr.cop[0] - zmp_w[i, 0], tr.cop[1] - zmp_w[i, 1]))
        run: list[tuple[float, float]] = []
        mod_runs.append((run, pi.dt))
        for tick in range(pi.tick, last + 1):
            tm = tele_by.get((pi.reset_count, tick))
            tr = by_tick.get((pi.reset_count, tick))
            if tm is None or tr is None or tr.cop is None or tm.state != "walking":
                continue
            px, py = place_on_truth_feet(tr, tm.support, tm.zmp_mod)
            e = math.hypot(tr.cop[0] - px, tr.cop[1] - py)
            mod_err.append(e)
            (mod_err_double if tm.support == "double" else mod_err_single).append(e)
            run.append((px, py))
        for ld in pi.landings:
            tick = pi.tick + ld.k + LANDING_SETTLE_TICKS
            if tick > last:
                continue
            tr = by_tick.get((pi.reset_count, tick))
            if tr is None:
                continue
            want = place(pi.world_from_pattern, np.asarray(ld.pos))
            got = tr.sole_pos_l if ld.side == "left" else tr.sole_pos_r
            foot_err.append(math.hypot(got[0] - want[0], got[1] - want[1]))
        if j == 0:
            tr0 = by_tick.get((pi.reset_count, pi.tick))
            if tr0 is not None:
                start_offset = _start_offset(pi, tr0)
    walking = [m for m in tele if m.state == "walking" and (until_tick is None or m.tick < until_tick)]
    est_z = [math.hypot(m.zmp_meas[0] - m.zmp_ref[0], m.zmp_meas[1] - m.zmp_ref[1]) for m in walking if m.zmp_meas]
    est_c = [math.hypot(m.com[0] - m.com_ref[0], m.com[1] - m.com_ref[1]) for m in walking]
    return {
        "com_rms_m": _rms(com_err),
        "com_max_m": _max(com_err),
        "zmp_rms_m": _rms(zmp_err),
        "zmp_mod_rms_m": _rms(mod_err),
        "zmp_mod_rms_double_m": _rms(mod_err_double),
        "zmp_mod_rms_single_m": _rms(mod_err_single),
        "zmp_mod_model_tp_m": _pooled_lag_rms(mod_runs, t_p),
        "foot_err_max_m": _max(foot_err),
        "landings": len(foot_err),
        "start_offset_m": start_offset,
        "est_com_rms_m": _rms(est_c),
        "est_zmp_rms_m": _rms(est_z),
    }


def _pooled_lag_rms(runs: list[tuple[list[tuple[float, float]], float]], t_p: float) -> float | None:
    """:func:`lag_rms` over several runs of points (each with its ``dt``), pooled;
    each lag starts anew."""
    acc, n = 0.0, 0
    for r, dt in runs:
        v = lag_rms(np.asarray(r), t_p, dt)
        if v is not None:
            acc += v * v * len(r)
            n += len(r)
    return math.sqrt(acc / n) if n else None


def _start_offset(pi: wire.PatternInfo, tr: wire.Truth) -> float:
    """Distance between the truth feet and the pattern's feet (placed in the
    world) when the pattern starts, m (the larger of the two feet)."""
    want = place(pi.world_from_pattern, np.asarray(pi.feet0))
    got = np.array([tr.sole_pos_r[:2], tr.sole_pos_l[:2]])
    return float(np.max(np.hypot(*(got - want).T)))
