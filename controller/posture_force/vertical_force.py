"""Vertical force damping (liptrack's addition; the paper has none).

The paper's force control acts on the difference of the feet's vertical
forces (eq. 18); their sum is left to the position servos, which hold the
pelvis at its pattern height. A body that lands hard (a push, an early
touchdown) then bounces on the stiff legs and soles: the total vertical
force swings between zero and twice the weight at 7-10 Hz. This law
adds a damper in series with the legs, built from eq. (14)'s damping
controller on the sum:

    d(z_v)/dt = D_v^-1 (m g - (f_Rz + f_Lz)) - z_v / T_v

z_v (m) is added to the commanded pelvis height: a total force above the
weight lowers the body, below it raises the body, and T_v (s) brings z_v
back to zero. With the legs and soles a spring K under the body mass m, the
force error obeys e'' + (K / D_v) e' + (K / m) e = 0, a damping ratio of
K / (2 D_v sqrt(K / m)).
"""

from __future__ import annotations

from dataclasses import dataclass

from controller.posture_force.damping import damping_step_scalar


@dataclass(frozen=True)
class VerticalForceParams:
    d: float = 0.0
    """Damping D_v, N per (m/s); 0: off."""
    t: float = 0.3
    """Time constant T_v, s."""
    limit_m: float = 0.02
    """Clamp on |z_v|, m."""


def vertical_force_step(z_v: float, fz_total: float, weight_n: float, params: VerticalForceParams, dt: float) -> float:
    """One step over ``dt`` s: the new pelvis height offset z_v (m).
    ``fz_total``: the measured vertical ground reaction of both feet (N);
    ``weight_n``: the robot's weight (N). Off (``d = 0``): 0."""
    if params.d <= 0.0:
        return 0.0
    z = damping_step_scalar(z_v, weight_n, fz_total, params.d, params.t, dt)
    return min(params.limit_m, max(-params.limit_m, z))
