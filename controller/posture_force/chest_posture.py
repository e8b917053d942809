"""Chest posture control, eqs. (1)-(3).

    d(dphi)/dt   = k_C (phi_C^d - phi_C)     - dphi / T_C          (1)
    d(dtheta)/dt = k_C (theta_C^d - theta_C) - dtheta / T_C        (2)
    R_C^d* = R_C^d R_rpy(dphi, dtheta, 0)                          (3)

(phi_C, theta_C): measured chest roll and pitch (rad); the superscript d marks
the walking pattern's reference. k_C in 1/s, T_C in s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controller.posture_force.damping import damping_step_scalar
from liptrack.maths.rotations import rpy


@dataclass(frozen=True)
class ChestParams:
    k_c: float = 2.0
    """Posture feedback gain k_C, 1/s."""
    t_c: float = 0.5
    """Time constant T_C bringing the modification back to neutral, s."""


@dataclass(frozen=True)
class ChestState:
    """The modification angles (dphi, dtheta), rad."""

    droll: float = 0.0
    dpitch: float = 0.0


def chest_posture_step(
    state: ChestState,
    roll_ref: float,
    pitch_ref: float,
    roll: float,
    pitch: float,
    params: ChestParams,
    dt: float,
) -> ChestState:
    """Integrate eqs. (1)-(2) over ``dt`` seconds.

    Eq. (1) is eq. (14)'s form with D = 1/k_C, so it reuses its exact
    discretisation.
    """
    D = 1.0 / params.k_c if params.k_c != 0 else float("inf")
    return ChestState(
        droll=damping_step_scalar(state.droll, roll_ref, roll, D, params.t_c, dt),
        dpitch=damping_step_scalar(state.dpitch, pitch_ref, pitch, D, params.t_c, dt),
    )


def modified_chest_rotation(rot_chest_ref_to_world: np.ndarray, state: ChestState) -> np.ndarray:
    """Eq. (3): R_C^d* = R_C^d R_rpy(dphi, dtheta, 0)."""
    return rot_chest_ref_to_world.dot(rpy(state.droll, state.dpitch, 0.0))
