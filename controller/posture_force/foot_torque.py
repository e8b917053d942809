"""Foot torque control, eqs. (14)-(17): tilt each foot's reference to realise
its target torque.

    R_i^d* = R_i^d R_rpy(dphi_i, dtheta_i, 0)      (i = R, L)      (15)
    dphi_i   := damping(tau_ix^d*, tau_ix)                          (16)
    dtheta_i := damping(tau_iy^d*, tau_iy)                          (17)

Torques here are in the foot's own frame (x forward along the sole, y left),
about the foot point (the sole point below the ankle). The paper's torques in
(14)-(17) are those the foot exerts on the floor: turning a foot by +dphi about
its x axis unloads its +y edge, which *raises* that torque. liptrack carries
ground *reaction* torques (the opposite sign), so this module negates both the
target and the measurement before eq. (14); the behaviour is the paper's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controller.posture_force.damping import damping_step_scalar
from liptrack.maths.rotations import rpy


@dataclass(frozen=True)
class FootTorqueParams:
    """Damping gains D (N m per rad/s) and time constants T (s) per foot and axis.

    The order of each pair is (roll axis x, pitch axis y).
    """

    d_r: tuple[float, float] = (120.0, 120.0)
    t_r: tuple[float, float] = (0.1, 0.1)
    d_l: tuple[float, float] = (120.0, 120.0)
    t_l: tuple[float, float] = (0.1, 0.1)
    limit_rad: float = 0.25
    """Safety clamp on each foot tilt modification, rad."""
    t_standing: float | None = None
    """T for a foot standing on the ground while the pattern stands still, s
    (None: always the feet's own T)."""
    t_contact: float | None = None
    """T for a foot on the ground while walking, s (None: the feet's own T).
    The paper's T "retrieves the neutral point when the foot is in the air";
    a long one here lets a support foot fit a sloped ground."""
    d_edge: float | None = None
    """D for a foot on the ground that does not lie flat on it (its centre of
    pressure at an edge: landing heel- or toe-first on a slope, or rolling over
    a ridge), N m s/rad (None: the feet's own D). Such a foot turns about its
    edge against little stiffness, so a small D fits it to the ground quickly
    without the loop instability a small D risks on a flat, stiff contact."""


@dataclass(frozen=True)
class FootTorqueState:
    """Foot tilt modifications (dphi, dtheta) per foot, rad."""

    r: tuple[float, float] = (0.0, 0.0)
    l: tuple[float, float] = (0.0, 0.0)
    k_p: float = 0.0
    """The proportional gain of :func:`foot_tilts` on the last tick, rad/(N m)."""
    p_r: tuple[float, float] = (0.0, 0.0)
    p_l: tuple[float, float] = (0.0, 0.0)
    """The proportional terms it applied on the last tick (after the clamp), rad."""


def foot_torque_step(
    state: FootTorqueState,
    tau_ref_r: np.ndarray,
    tau_meas_r: np.ndarray,
    tau_ref_l: np.ndarray,
    tau_meas_l: np.ndarray,
    params: FootTorqueParams,
    dt: float,
    standing: tuple[bool, bool] = (False, False),
    contact: tuple[bool, bool] = (False, False),
    edge: tuple[bool, bool] = (False, False),
) -> FootTorqueState:
    """Eqs. (16)-(17) for both feet over ``dt`` s.

    ``standing``: (right, left) standing on the ground while the pattern stands
    still; such a foot uses ``params.t_standing`` as its T when that is set.
    ``contact``: (right, left) on the ground while walking; such a foot uses
    ``params.t_contact`` when that is set. Otherwise a foot uses its own T.
    ``edge``: (right, left) on the ground but standing on an edge of its sole;
    such a foot uses ``params.d_edge`` as its D (both axes) when that is set.

    ``tau_*``: reaction torques (x, y[, z]) in each foot's frame, N m. For a
    foot in the air pass the reference equal to the measurement (zero error)
    so its modification returns to neutral with time constant T.
    """
    lim = params.limit_rad
    ts, tc, de = params.t_standing, params.t_contact, params.d_edge
    out = []
    for i, (st, tr, tm, D, T) in enumerate(
        (
            (state.r, tau_ref_r, tau_meas_r, params.d_r, params.t_r),
            (state.l, tau_ref_l, tau_meas_l, params.d_l, params.t_l),
        )
    ):
        if ts and standing[i]:
            T = (ts, ts)
        elif tc and contact[i]:
            T = (tc, tc)
        if de and edge[i]:
            D = (de, de)
        r0, r1 = float(tr[0]), float(tr[1])
        m0, m1 = float(tm[0]), float(tm[1])
        # floor-torque convention of the paper: negate the reaction torques
        a0 = damping_step_scalar(st[0], -r0, -m0, float(D[0]), float(T[0]), dt)
        a1 = damping_step_scalar(st[1], -r1, -m1, float(D[1]), float(T[1]), dt)
        out.append((min(lim, max(-lim, a0)), min(lim, max(-lim, a1))))
    return FootTorqueState(r=out[0], l=out[1], k_p=state.k_p, p_r=state.p_r, p_l=state.p_l)


def foot_p_term(tau_ref: np.ndarray, tau_meas: np.ndarray, k_p: float) -> tuple[float, float]:
    """The proportional term ``k_p`` (rad per N m) on a foot's torque error
    (liptrack's addition, used in double support), (roll, pitch) in rad, in
    eq. (14)'s sense: the same sign as the direction eq. (14) integrates.
    ``tau_*``: reaction torques (x, y[, z]) in the foot's frame, N m."""
    # eq. (14)'s error in the paper's floor convention: (-ref) - (-meas)
    return (k_p * (float(tau_meas[0]) - float(tau_ref[0])), k_p * (float(tau_meas[1]) - float(tau_ref[1])))


def foot_tilt(state: tuple[float, float], p_term: tuple[float, float], limit_rad: float) -> tuple[float, float]:
    """A foot's tilt (dphi, dtheta) for eq. (15), rad: eq. (14)'s state plus
    the proportional term of :func:`foot_p_term`, clamped to ``limit_rad``."""
    a, b = state[0] + p_term[0], state[1] + p_term[1]
    return (min(limit_rad, max(-limit_rad, a)), min(limit_rad, max(-limit_rad, b)))


def hand_over(
    state: tuple[float, float], p_before: tuple[float, float], p_after: tuple[float, float], limit_rad: float
) -> tuple[float, float]:
    """Bumpless transfer of a change of the proportional gain (rad).

    The proportional term steps when its gain does: at each change of support
    phase (it acts in double support only) and when it is tuned live. This
    folds the step into eq. (14)'s state, so the foot's tilt is continuous
    across the change and the state's own time constant T takes it from
    there. ``p_before``: the term applied on the last tick; ``p_after``: this
    tick's, with the new gain. Without it the step (up to about 0.8 deg of
    roll, traced on the +-2 cm tiles at lift-off) is a step in the foot's
    commanded orientation, which unloads the lifting foot within 10 ms and
    drops the body onto the support leg.
    """
    a = state[0] + p_before[0] - p_after[0]
    b = state[1] + p_before[1] - p_after[1]
    return (min(limit_rad, max(-limit_rad, a)), min(limit_rad, max(-limit_rad, b)))


def foot_tilts(
    state: FootTorqueState,
    tau_ref_r: np.ndarray,
    tau_meas_r: np.ndarray,
    tau_ref_l: np.ndarray,
    tau_meas_l: np.ndarray,
    k_p: float,
    limit_rad: float,
) -> tuple[FootTorqueState, tuple[float, float], tuple[float, float]]:
    """Both feet's tilts for eq. (15), rad: eq. (14)'s state plus the
    proportional term ``k_p`` (:func:`foot_p_term`), a change of ``k_p`` since
    the last tick handed to the state first (:func:`hand_over`). Returns the
    new state (with this tick's gain and terms) and the (right, left) tilts."""
    pr, pl = foot_p_term(tau_ref_r, tau_meas_r, k_p), foot_p_term(tau_ref_l, tau_meas_l, k_p)
    r, l = state.r, state.l
    if k_p != state.k_p:
        r, l = hand_over(r, state.p_r, pr, limit_rad), hand_over(l, state.p_l, pl, limit_rad)
    tilt_r, tilt_l = foot_tilt(r, pr, limit_rad), foot_tilt(l, pl, limit_rad)
    new = FootTorqueState(
        r=r,
        l=l,
        k_p=k_p,
        p_r=(tilt_r[0] - r[0], tilt_r[1] - r[1]),
        p_l=(tilt_l[0] - l[0], tilt_l[1] - l[1]),
    )
    return new, tilt_r, tilt_l


def modified_foot_rotation(rot_foot_ref_to_world: np.ndarray, dphi: float, dtheta: float) -> np.ndarray:
    """Eq. (15): R_i^d* = R_i^d R_rpy(dphi_i, dtheta_i, 0)."""
    return rot_foot_ref_to_world.dot(rpy(dphi, dtheta, 0.0))
