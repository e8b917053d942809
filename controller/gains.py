"""The stabilizer's gains and fall thresholds: plain frozen dataclasses (no imports of note).

Kept apart from :mod:`controller.stabilizer` so the configuration can hold them
without importing Pinocchio.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Gains:
    """Every gain and time constant of the stabilizer (SI units)."""

    poles: tuple[float, float, float] = (-13.0, -3.0, -3.357955)
    """Closed-loop poles of eq. (27), 1/s (the paper: -13, -3, -omega_c)."""
    K: tuple[float, float, float] | None = None
    """State feedback of eq. (26) set directly; None = placed from ``poles``."""
    t_p: float = 0.05
    """ZMP delay T_p of eq. (22), s."""
    z_c: float = 0.87
    """CoM height of eq. (23), m."""
    k_c: float = 5.0
    """Chest posture gain k_C, 1/s (eqs. 1-2)."""
    t_c: float = 2.0
    """Chest posture time constant T_C, s."""
    foot_d_r_roll: float = 150.0
    """Right foot torque damping D about the sole's x axis, N m / (rad/s) (eq. 16)."""
    foot_d_r_pitch: float = 150.0
    """Right foot torque damping D about the sole's y axis, N m / (rad/s) (eq. 17)."""
    foot_d_l_roll: float = 150.0
    foot_d_l_pitch: float = 150.0
    foot_t_r_roll: float = 0.5
    """Right foot roll time constant T back to neutral, s (eq. 14)."""
    foot_t_r_pitch: float = 0.5
    foot_t_l_roll: float = 0.5
    foot_t_l_pitch: float = 0.5
    foot_t_standing: float = 5.0
    """Time constant T of eq. (14) for a foot on the ground while the pattern
    stands still, s (liptrack's addition). Standing, a short T leaks the torque
    control (the realised ZMP falls short of p^d*: half of it at 0.5 s, Fig. 9);
    walking, the feet's T above is kept, as a long one lets the damping outputs
    drift over the steps (with 5 s, 5 of 30 seeded 10-step walks fell)."""
    force_d: float = 30000.0
    """Force difference damping D, N / (m/s) (eq. 18)."""
    force_t: float = 0.3
    """Force difference time constant T, s."""
    distribute_measured: bool = True
    """Eq. (9) with the measured vertical foot forces (True) or with the targets of
    eqs. (4)-(5) (False, as printed)."""
    stabilizer: bool = True
    """False: play the pattern open loop."""
    law: str = "tracking"
    """CoM/ZMP law: ``tracking`` (eq. 26) or ``step_response`` (eq. 24, Fig. 9)."""
    k_p: float = -2.67
    """Eq. (24) position gain (Fig. 9: -2.67)."""
    k_d: float = -0.34
    """Eq. (24) velocity gain, s (Fig. 9: -0.34)."""
    p_aux_x: float = 0.0
    """Eq. (24) auxiliary ZMP input along the ground frame's x, m."""
    p_aux_y: float = 0.0


@dataclass(frozen=True)
class Thresholds:
    tilt_rad: float = 0.5
    """Fallen if the pelvis tilts more than this from vertical."""
    capture_point_m: float = 0.12
    """Fallen if the capture point is this far outside the support polygon."""
    contact_n: float = 25.0
    """Vertical force of a foot in contact, N."""
