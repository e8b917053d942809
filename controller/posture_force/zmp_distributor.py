"""ZMP distributor, eqs. (4)-(13): foot force and torque targets from a ZMP reference.

Conventions. Forces f_i and torques tau_i are the *ground reaction* wrench on
foot i (what the floor exerts on the robot), expressed in the ground frame,
torques about the foot point p_i (the sole point below the ankle). With this
convention eqs. (8)-(9) hold as printed:

    (p_R - p_zmp) x f_R + (p_L - p_zmp) x f_L + tau_R + tau_L = 0         (8)
    tau_0 := tau_R + tau_L = -(p_R - p_zmp) x f_R - (p_L - p_zmp) x f_L    (9)

and the single-foot case of eq. (6) reads tau_i = (p_zmp - p_i) x f_i (the
paper prints the opposite sign, which is the torque the foot exerts on the
floor; the two agree once that sign is flipped, see docs/equations.md).

Cases:
* ZMP inside one foot's polygon (single support, or double support with the
  ZMP under one foot): alpha = 1 (right) or 0 (left), eqs. (4)-(6).
* Double support, ZMP in neither polygon (Fig. 5): closest points p_R#, p_L#,
  p_alpha the foot of the perpendicular from the ZMP on p_R# p_L#, alpha by
  eq. (7); tau_0 by eq. (9), split in the x'y' frame (y' from the right to the
  left ankle) by eqs. (10)-(13).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from liptrack.maths.geometry import closest_point, contains, project_on_line
from liptrack.maths.rotations import cross3

SPLIT_MARGIN = 0.02
"""``split="cop"``: the feet's CoP targets start this far inside their soles, m."""


def _unit(v: np.ndarray) -> np.ndarray:
    n = float(np.hypot(v[0], v[1]))
    return v / n if n > 1e-9 else np.zeros(2)


@dataclass(frozen=True)
class Distribution:
    """Targets of the foot force/torque controllers (ground frame, SI)."""

    alpha: float
    """Share of the weight on the right foot, in [0, 1]."""
    f_r: np.ndarray
    f_l: np.ndarray
    tau_r: np.ndarray
    """Reaction torque on the right foot about p_R, N m."""
    tau_l: np.ndarray
    tau_0: np.ndarray
    """tau_R + tau_L (eq. 9)."""
    case: str
    """'right', 'left' (ZMP inside that foot) or 'between' (eqs. 7, 10-13)."""
    clipped: bool = False
    """``split="cop"``: a CoP target had to be pulled back into its sole (the
    wrenches then miss p^d* by what was cut)."""


def distribute(
    p_zmp: np.ndarray,
    p_r: np.ndarray,
    p_l: np.ndarray,
    poly_r: np.ndarray | None,
    poly_l: np.ndarray | None,
    mass: float,
    g: float = 9.81,
    fz_meas: tuple[float, float] | None = None,
    split: str = "printed",
) -> Distribution:
    """Distribute the reference ZMP ``p_zmp`` (x, y on the ground) to the feet.

    ``p_r``, ``p_l``: foot points (3,) in the ground frame (z = the sole's
    height). ``poly_r``, ``poly_l``: the feet's support polygons (CCW, (N, 2)),
    None for a foot in the air. ``mass`` kg, ``g`` m/s^2 (eqs. 4-5 use
    f = -alpha M g with the gravity vector g = (0, 0, -g)).

    ``split``: ``printed`` for eqs. (10)-(13); ``cop`` (liptrack's alternative,
    double support between the feet only): each foot's CoP target is its
    closest point to the ZMP moved ``SPLIT_MARGIN`` inside, both shifted by the
    same vector so that the feet's wrenches put the ZMP at ``p_zmp``, each
    then kept inside its own polygon.
    """
    pz = np.array([p_zmp[0], p_zmp[1], 0.0])
    p_r = np.asarray(p_r, dtype=float)
    p_l = np.asarray(p_l, dtype=float)
    weight = mass * g
    if poly_l is None and poly_r is None:
        raise ValueError("at least one foot must be in support")

    case: str
    if poly_l is None or (poly_r is not None and contains(poly_r, pz)):
        alpha, case = 1.0, "right"
    elif poly_r is None or contains(poly_l, pz):
        alpha, case = 0.0, "left"
    else:
        case = "between"
        pr_s = closest_point(poly_r, pz)  # p_R#
        pl_s = closest_point(poly_l, pz)  # p_L#
        _, t = project_on_line(pr_s, pl_s, pz)  # p_alpha = p_R# + t (p_L# - p_R#)
        # eq. (7): alpha = |p_alpha - p_L#| / |p_L# - p_R#| = 1 - t
        alpha = min(1.0, max(0.0, 1.0 - t))

    f_r = np.array([0.0, 0.0, alpha * weight])  # eq. (4)
    f_l = np.array([0.0, 0.0, (1.0 - alpha) * weight])  # eq. (5)
    if fz_meas is None:
        tau_0 = -cross3(p_r - pz, f_r) - cross3(p_l - pz, f_l)  # eq. (9)
    else:
        # eq. (9) with the vertical forces the feet carry now: the torques then
        # put the ZMP at p_zmp whatever the force difference control has reached
        fr_m = np.array([0.0, 0.0, max(0.0, fz_meas[0])]) if poly_r is not None else np.zeros(3)
        fl_m = np.array([0.0, 0.0, max(0.0, fz_meas[1])]) if poly_l is not None else np.zeros(3)
        tau_0 = -cross3(p_r - pz, fr_m) - cross3(p_l - pz, fl_m)

    if split == "cop" and poly_r is not None and poly_l is not None:
        return _cop_split(pz, p_r, p_l, poly_r, poly_l, f_r, f_l, alpha, case, tau_0, fz_meas)
    if case == "right":
        tau_r, tau_l = tau_0, np.zeros(3)  # eq. (6) with alpha = 1
    elif case == "left":
        tau_r, tau_l = np.zeros(3), tau_0  # eq. (6) with alpha = 0
    else:
        # local x'y' frame: y' from the right to the left ankle (Fig. 6)
        d = p_l[:2] - p_r[:2]
        n = math.hypot(d[0], d[1])
        ey = np.array([d[0] / n, d[1] / n, 0.0]) if n > 1e-9 else np.array([0.0, 1.0, 0.0])
        ex = np.array([ey[1], -ey[0], 0.0])  # x' = y' x z
        t0x, t0y = float(tau_0 @ ex), float(tau_0 @ ey)
        tr_y = alpha * t0y  # eq. (10)
        tl_y = (1.0 - alpha) * t0y  # eq. (11)
        # eqs. (12)-(13) as printed. With liptrack's reaction torques this gives
        # tau_0x' < 0 (the ZMP wants to move right of where the forces put it)
        # to the right foot, whose CoP then moves outward, possibly beyond its
        # edge; the inward choice (the inequality flipped) is a positive
        # feedback through the closed chain of the two legs in double support
        # (docs/equations.md, "The x' torque split")
        tr_x = t0x if t0x < 0 else 0.0  # eq. (12)
        tl_x = 0.0 if t0x < 0 else t0x  # eq. (13)
        tau_r = tr_x * ex + tr_y * ey
        tau_l = tl_x * ex + tl_y * ey
        # the z components of tau_0 are not distributed (foot yaw is not controlled)
    return Distribution(alpha=alpha, f_r=f_r, f_l=f_l, tau_r=tau_r, tau_l=tau_l, tau_0=tau_0, case=case)


def _cop_split(
    pz: np.ndarray,
    p_r: np.ndarray,
    p_l: np.ndarray,
    poly_r: np.ndarray,
    poly_l: np.ndarray,
    f_r: np.ndarray,
    f_l: np.ndarray,
    alpha: float,
    case: str,
    tau_0: np.ndarray,
    fz_meas: tuple[float, float] | None,
) -> Distribution:
    """``split="cop"`` in double support: per-foot CoP targets inside the soles."""
    fr_t = f_r if fz_meas is None else np.array([0.0, 0.0, max(0.0, fz_meas[0])])
    fl_t = f_l if fz_meas is None else np.array([0.0, 0.0, max(0.0, fz_meas[1])])
    w = fr_t[2] + fl_t[2]
    beta = fr_t[2] / w if w > 1e-6 else alpha
    z2 = pz[:2]
    cs = []
    for poly, p in ((poly_r, p_r), (poly_l, p_l)):
        c = z2.copy() if contains(poly, z2) else np.asarray(closest_point(poly, z2), dtype=float)
        c = c + SPLIT_MARGIN * _unit(p[:2] - c) if np.hypot(*(p[:2] - c)) > SPLIT_MARGIN else p[:2].copy()
        cs.append(c)
    r = z2 - (beta * cs[0] + (1.0 - beta) * cs[1])
    clipped = False
    out = []
    for c, poly in zip(cs, (poly_r, poly_l)):
        c = c + r
        if not contains(poly, c):
            c = np.asarray(closest_point(poly, c), dtype=float)
            clipped = True
        out.append(np.array([c[0], c[1], 0.0]))
    tau_r = cross3(out[0] - p_r, fr_t)
    tau_l = cross3(out[1] - p_l, fl_t)
    tau_r[2] = tau_l[2] = 0.0
    return Distribution(
        alpha=alpha, f_r=f_r, f_l=f_l, tau_r=tau_r, tau_l=tau_l, tau_0=tau_0, case=case, clipped=clipped
    )
