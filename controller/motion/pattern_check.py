"""Checks of a walking pattern (issue 4): is it physically sensible and self-consistent?

* the reference ZMP stays inside the support polygon of the feet in contact;
* the CoM and ZMP satisfy the LIPM equation p = x - (z_c / g) x'' within a
  stated tolerance (the generator's multibody correction moves the CoM by a
  few centimetres away from the cart-table solution so that the *multibody*
  ZMP follows the reference; both errors are reported);
* the soles never go below the floor;
* the joint angles reproduce the frames through forward kinematics.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from controller.motion.kinematics import Kinematics
from controller.motion.pattern import SUPPORT_DOUBLE, SUPPORT_LEFT, SUPPORT_RIGHT, Pattern, multibody_zmp
from liptrack.maths.geometry import contains, convex_hull, rectangle, signed_distance
from liptrack.maths.rotations import quat_to_matrix, yaw_of

SOLE_X = (-0.09, 0.13)
SOLE_Y = (-0.055, 0.055)

TOL_ZMP_MARGIN_M = 0.0
"""The ZMP may not leave the support polygon at all."""
TOL_LIPM_M = 0.05
"""Max |p - (x - z_c/g x'')| over the pattern, m (the multibody correction's share)."""
TOL_MULTIBODY_M = 0.025
"""Max distance between the whole-body ZMP of the motion and the reference, m."""
TOL_FLOOR_M = 1e-4
"""Max sole-corner penetration below z = 0, m."""
TOL_FK_M = 1e-6
"""Max frame error of FK(joints) against the pattern's frames (m, and rad for rotations)."""


@dataclass
class CheckReport:
    name: str
    samples: int
    zmp_min_margin_m: float
    """Smallest distance of the ZMP inside the support polygon (negative: outside)."""
    lipm_max_err_m: float
    lipm_rms_err_m: float
    multibody_max_err_m: float
    multibody_rms_err_m: float
    floor_min_z_m: float
    fk_max_err: float
    ok: bool
    failures: list[str]

    def as_dict(self) -> dict:
        return asdict(self)


def check_pattern(pattern: Pattern, kin: Kinematics, fk_stride: int = 1) -> CheckReport:
    n = pattern.n
    fails: list[str] = []
    # 1. ZMP in the support polygon
    Rr = pattern.rotations("r")
    Rl = pattern.rotations("l")
    margins = np.empty(n)
    for k in range(n):
        polys = []
        s = int(pattern.support[k])
        if s in (SUPPORT_DOUBLE, SUPPORT_RIGHT):
            polys.append(rectangle(pattern.p_r[k], yaw_of(Rr[k]), SOLE_X, SOLE_Y))
        if s in (SUPPORT_DOUBLE, SUPPORT_LEFT):
            polys.append(rectangle(pattern.p_l[k], yaw_of(Rl[k]), SOLE_X, SOLE_Y))
        hull = convex_hull(np.vstack(polys)) if len(polys) > 1 else polys[0]
        margins[k] = -signed_distance(hull, pattern.zmp[k])
        if not contains(hull, pattern.zmp[k], margin=1e-9):
            margins[k] = min(margins[k], -1e-12)
    zmp_min = float(margins.min())
    if zmp_min < -TOL_ZMP_MARGIN_M:
        fails.append(
            f"ZMP leaves the support polygon by {-zmp_min * 1000:.1f} mm "
            f"at t = {pattern.t[int(margins.argmin())]:.3f} s"
        )
    # 2. LIPM equation (interior samples: the ends have no second difference)
    dt = pattern.dt
    x = pattern.com[:, :2]
    acc = (x[2:] - 2 * x[1:-1] + x[:-2]) / (dt * dt)
    p_lipm = x[1:-1] - (pattern.z_c / 9.81) * acc
    err = np.linalg.norm(p_lipm - pattern.zmp[1:-1], axis=1)
    lipm_max = float(err.max()) if len(err) else 0.0
    lipm_rms = float(np.sqrt(np.mean(err**2))) if len(err) else 0.0
    if lipm_max > TOL_LIPM_M:
        fails.append(
            f"CoM/ZMP break the LIPM equation by {lipm_max * 1000:.1f} mm (tolerance {TOL_LIPM_M * 1000:.0f} mm)"
        )
    # 2b. the whole-body ZMP of the motion (centroidal momentum) against the reference
    mb = multibody_zmp(kin, pattern.t, pattern.joints, pattern.p_b, pattern.quat_b)
    mb_err = np.linalg.norm(mb - pattern.zmp, axis=1)[2:-2]
    mb_max = float(mb_err.max()) if len(mb_err) else 0.0
    mb_rms = float(np.sqrt(np.mean(mb_err**2))) if len(mb_err) else 0.0
    if mb_max > TOL_MULTIBODY_M:
        fails.append(
            f"whole-body ZMP misses the reference by {mb_max * 1000:.1f} mm (tolerance {TOL_MULTIBODY_M * 1000:.0f} mm)"
        )
    # 3. floor penetration of the sole corners
    corners = np.array([[x_, y_, 0.0] for x_ in SOLE_X for y_ in SOLE_Y])
    zmin = np.inf
    for P, R in ((pattern.p_r, Rr), (pattern.p_l, Rl)):
        z = P[:, 2][:, None] + np.einsum("nij,kj->nki", R, corners)[:, :, 2]
        zmin = min(zmin, float(z.min()))
    if zmin < -TOL_FLOOR_M:
        fails.append(f"a sole goes {-zmin * 1000:.2f} mm below the floor")
    # 4. FK of the joint angles reproduces the frames
    fk = 0.0
    for k in range(0, n, fk_stride):
        Rb = quat_to_matrix(pattern.quat_b[k])
        F = kin.frames(kin.configuration(pattern.joints[k], pattern.p_b[k], Rb), with_com=False)
        fk = max(
            fk,
            float(np.abs(F.p_r - pattern.p_r[k]).max()),
            float(np.abs(F.p_l - pattern.p_l[k]).max()),
            float(np.abs(F.rot_r - Rr[k]).max()),
            float(np.abs(F.rot_l - Rl[k]).max()),
            float(np.abs(F.rot_c - quat_to_matrix(pattern.quat_c[k])).max()),
        )
    if fk > TOL_FK_M:
        fails.append(f"FK of the joint angles misses the frames by {fk:.2e}")
    return CheckReport(pattern.name, n, zmp_min, lipm_max, lipm_rms, mb_max, mb_rms, zmin, fk, not fails, fails)
