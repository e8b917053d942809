"""Foot force difference control, eqs. (18)-(21).

    z_ctrl = damping(f_Lz^d - f_Rz^d, f_Lz - f_Rz)                 (18)

realised either by the ankle heights (Fig. 7a)

    p_Rz^d* = p_Rz^d + 0.5 z_ctrl                                   (19)
    p_Lz^d* = p_Lz^d - 0.5 z_ctrl                                   (20)

or by a pelvis roll (Fig. 7b, the paper's choice and liptrack's default)

    R_B^d* = R_B^d R_rpy(phi_ctrl, 0, 0),  phi_ctrl := z_ctrl / w   (21)

with w the distance between the hip joints (m). Forces are vertical ground
reactions (N); z_ctrl in m. The law acts in double support; in single support
the error is zero and z_ctrl returns to neutral with time constant T.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from controller.posture_force.damping import damping_step_scalar
from liptrack.maths.rotations import rpy


@dataclass(frozen=True)
class ForceDiffParams:
    d: float = 8000.0
    """Damping gain D, N per (m/s)."""
    t: float = 0.1
    """Time constant T, s."""
    method: Literal["pelvis", "ankle"] = "pelvis"
    limit_m: float = 0.04
    """Safety clamp on |z_ctrl|, m."""


def force_difference_step(
    z_ctrl: float,
    fz_ref_r: float,
    fz_ref_l: float,
    fz_r: float,
    fz_l: float,
    params: ForceDiffParams,
    dt: float,
    double_support: bool = True,
) -> float:
    """Eq. (18) over ``dt`` s: the new z_ctrl (m)."""
    if double_support:
        ref, meas = fz_ref_l - fz_ref_r, fz_l - fz_r
    else:
        ref = meas = 0.0
    z = damping_step_scalar(z_ctrl, ref, meas, params.d, params.t, dt)
    return min(params.limit_m, max(-params.limit_m, float(z)))


def ankle_heights(p_rz_ref: float, p_lz_ref: float, z_ctrl: float) -> tuple[float, float]:
    """Eqs. (19)-(20): modified ankle heights (m)."""
    return p_rz_ref + 0.5 * z_ctrl, p_lz_ref - 0.5 * z_ctrl


def pelvis_roll(z_ctrl: float, hip_distance: float) -> float:
    """Eq. (21): phi_ctrl = z_ctrl / w (rad)."""
    return z_ctrl / hip_distance


def modified_pelvis_rotation(rot_pelvis_ref_to_world: np.ndarray, phi_ctrl: float) -> np.ndarray:
    """Eq. (21): R_B^d* = R_B^d R_rpy(phi_ctrl, 0, 0)."""
    return rot_pelvis_ref_to_world.dot(rpy(phi_ctrl, 0.0, 0.0))
