"""Robot kinematics with Pinocchio: the frames of Fig. 4, the CoM, and inverse kinematics.

The model is loaded from the same MJCF file as the emulator (free-flyer root),
so the two cannot disagree. The frames (Fig. 4):

* ``p_r, rot_r`` / ``p_l, rot_l``: right/left foot frame = the sole site
  (on the sole's bottom, below the ankle), sole-to-world rotation;
* ``p_b, rot_b``: pelvis (body) link;
* ``rot_c``: chest link orientation (its position is not used, as in the paper).

Pinocchio stores the free-flyer quaternion as [x, y, z, w]; this module hides
that. Joint vectors are in the wire's JOINT_NAMES order.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from liptrack import wire
from liptrack.maths.rotations import matrix_to_quat_list

ROBOT_XML = Path(__file__).resolve().parents[2] / "simrobot" / "models" / "hrp4c_like" / "robot.xml"

LEG_R = slice(0, 6)
LEG_L = slice(6, 12)
WAIST = slice(12, 15)
IK_JOINTS = np.arange(15)  # legs and waist: what the IK solves for


@dataclass
class Frames:
    """The paper's frames (Fig. 4) in one parent frame; positions m."""

    p_r: np.ndarray
    rot_r: np.ndarray
    p_l: np.ndarray
    rot_l: np.ndarray
    p_b: np.ndarray
    rot_b: np.ndarray
    rot_c: np.ndarray
    com: np.ndarray | None = None

    def copy(self) -> Frames:
        return Frames(
            self.p_r.copy(),
            self.rot_r.copy(),
            self.p_l.copy(),
            self.rot_l.copy(),
            self.p_b.copy(),
            self.rot_b.copy(),
            self.rot_c.copy(),
            None if self.com is None else self.com.copy(),
        )


@dataclass
class IkResult:
    joints: np.ndarray
    """Joint angles (29,), rad."""
    error: float
    """Final task error norm (m and rad mixed)."""
    iterations: int
    converged: bool
    clamped: bool
    """A joint limit was active."""


def quat_xyzw(rot: np.ndarray) -> np.ndarray:
    """Pinocchio's free-flyer quaternion order [x, y, z, w] of a rotation matrix.

    Not ``pin.Quaternion(R).coeffs()``: in pin 4.1 (eigenpy 3.13) that constructor leaks 80
    bytes of native memory per call (seen as the controller's steady memory
    growth in the one-hour soak, issue 10; ``tests/test_kinematics.py`` checks)."""
    return np.array(_quat_xyzw_list(rot))


def _quat_xyzw_list(rot: np.ndarray) -> list[float]:
    """:func:`quat_xyzw` as a list of floats (written into a configuration)."""
    w, x, y, z = matrix_to_quat_list(rot)
    return [x, y, z, w]


class Kinematics:
    """Forward and inverse kinematics of the robot (one instance per thread)."""

    def __init__(self, mjcf: str | Path = ROBOT_XML) -> None:
        self.model = pin.buildModelFromMJCF(str(mjcf))
        self.data = self.model.createData()
        m = self.model
        self.nq, self.nv = m.nq, m.nv
        self.qidx = np.array([m.joints[m.getJointId(n)].idx_q for n in wire.JOINT_NAMES])
        self.vidx = np.array([m.joints[m.getJointId(n)].idx_v for n in wire.JOINT_NAMES])
        self.f_r = m.getFrameId("r_sole")
        self.f_l = m.getFrameId("l_sole")
        self.f_ft_r = m.getFrameId("r_ft")
        self.f_ft_l = m.getFrameId("l_ft")
        self.f_b = m.getFrameId("pelvis", pin.FrameType.BODY)
        self.f_c = m.getFrameId("chest", pin.FrameType.BODY)
        self.f_imu = m.getFrameId("imu")
        self.mass = float(pin.computeTotalMass(m))
        self._neutral = pin.neutral(m)
        self.lower = m.lowerPositionLimit[self.qidx].copy()
        self.upper = m.upperPositionLimit[self.qidx].copy()
        q = self.configuration(np.zeros(wire.NUM_JOINTS))
        pin.framesForwardKinematics(m, self.data, q)
        hr = self.data.oMi[m.getJointId("r_hip_roll")].translation
        hl = self.data.oMi[m.getJointId("l_hip_roll")].translation
        self.hip_distance = float(np.linalg.norm(hl - hr))
        """w of eq. (21): distance between the hip joints, m."""
        self._q = pin.neutral(m)
        self._ik_cols = self.vidx[IK_JOINTS]

    # ------------------------------------------------------------------ FK
    def configuration(
        self, joints: np.ndarray, p_b: np.ndarray | None = None, rot_b: np.ndarray | None = None
    ) -> np.ndarray:
        """Pinocchio configuration from joint angles and a pelvis pose."""
        q = self._neutral.copy()
        if p_b is not None:
            q[0:3] = p_b
        if rot_b is not None:
            q[3:7] = _quat_xyzw_list(rot_b)
        q[self.qidx] = joints
        return q

    def frames(self, q: np.ndarray, with_com: bool = True) -> Frames:
        """Fig. 4 frames (and the CoM) for configuration ``q``, world frame."""
        m, d = self.model, self.data
        if with_com:
            pin.centerOfMass(m, d, q, False)  # runs the forward kinematics too
            pin.updateFramePlacements(m, d)
        else:
            pin.framesForwardKinematics(m, d, q)
        of = d.oMf
        # one 4x4 copy per frame (``homogeneous``) is cheaper than copying its
        # translation and rotation apart; the slices below are views of it
        Hr, Hl, Hb = of[self.f_r].homogeneous, of[self.f_l].homogeneous, of[self.f_b].homogeneous
        return Frames(
            Hr[:3, 3],
            Hr[:3, :3],
            Hl[:3, 3],
            Hl[:3, :3],
            Hb[:3, 3],
            Hb[:3, :3],
            of[self.f_c].rotation.copy(),
            d.com[0].copy() if with_com else None,
        )

    def frame_placement(self, fid: int) -> tuple[np.ndarray, np.ndarray]:
        """(position, rotation) of a frame after the last :meth:`frames` call."""
        H = self.data.oMf[fid].homogeneous  # a copy (views of it below)
        return H[:3, 3], H[:3, :3]

    def com(self, q: np.ndarray) -> np.ndarray:
        return pin.centerOfMass(self.model, self.data, q, False).copy()

    # ------------------------------------------------------------------ IK
    def ik(
        self,
        target: Frames,
        joints_init: np.ndarray,
        max_iters: int = 6,
        tol: float = 1e-6,
        damping: float = 1e-4,
    ) -> IkResult:
        """Joint angles realising the target frames (feet, pelvis, chest).

        The pelvis is placed at its target pose; each leg (6 joints) and the
        waist (3 joints) are solved in closed form (:meth:`ik_analytic`); if a
        joint limit clipped the solution, damped least squares
        (:meth:`ik_numeric`) refines it from there, within the limits. The other
        joints keep their ``joints_init`` values.
        """
        joints, clamped = self.ik_analytic(target, joints_init)
        if not clamped:
            return IkResult(joints, 0.0, 0, True, False)
        res = self.ik_numeric(target, joints, max_iters=max_iters, tol=tol, damping=damping)
        res.clamped = True
        return res

    def _leg_geometry(self) -> None:
        m = self.model
        d = m.createData()
        q = pin.neutral(m)
        pin.framesForwardKinematics(m, d, q)
        B = d.oMf[self.f_b]
        # as plain floats, for the closed-form IK's scalar arithmetic
        self._hip: dict[str, list[float]] = {}
        self._ankle_to_sole: dict[str, list[float]] = {}
        for side, fid in (("r", self.f_r), ("l", self.f_l)):
            hip = d.oMi[m.getJointId(f"{side}_hip_roll")].translation
            knee = d.oMi[m.getJointId(f"{side}_knee")].translation
            ankle = d.oMi[m.getJointId(f"{side}_ankle_roll")].translation
            self._hip[side] = (B.rotation.T @ (hip - B.translation)).tolist()
            self._thigh = float(np.linalg.norm(knee - hip))
            self._shank = float(np.linalg.norm(ankle - knee))
            S = d.oMf[fid]
            self._ankle_to_sole[side] = (S.rotation.T @ (ankle - S.translation)).tolist()

    def ik_analytic(self, target: Frames, joints_init: np.ndarray) -> tuple[np.ndarray, bool]:
        """Closed-form IK of both legs (hip yaw-roll-pitch, knee, ankle pitch-roll,
        intersecting hip and ankle axes, as in Kajita's textbook) and of the
        waist (yaw-pitch-roll from the chest's orientation relative to the
        pelvis). Returns (joints, clamped): joint limits are enforced by
        clipping, and ``clamped`` says whether a joint limit or the leg's
        reach was active. A foot out
        of reach gives the stretched leg pointing at it (the knee at its limit),
        never a NaN.
        """
        if not hasattr(self, "_hip"):
            self._leg_geometry()
        # scalar arithmetic on nested lists: a 3x3 product in numpy costs a
        # microsecond of call overhead, more than its 45 flops in Python
        (b00, b01, b02), (b10, b11, b12), (b20, b21, b22) = target.rot_b.tolist()
        pb0, pb1, pb2 = target.p_b.tolist()
        A, Bl = self._thigh, self._shank
        cmax = (A + Bl) * (1.0 - 1e-9)
        cmin = abs(A - Bl) + 1e-6
        out_of_reach = False
        sol: list[float] = []  # the 15 IK joints in order: right leg, left leg, waist
        for hip_b, a_s, ps, Rf in (
            (self._hip["r"], self._ankle_to_sole["r"], target.p_r, target.rot_r),
            (self._hip["l"], self._ankle_to_sole["l"], target.p_l, target.rot_l),
        ):
            (f00, f01, f02), (f10, f11, f12), (f20, f21, f22) = Rf.tolist()
            h0, h1, h2 = hip_b
            a0, a1, a2 = a_s
            p0, p1, p2 = ps.tolist()
            # hip - ankle (world), then in the foot frame: r = Rf^T (hip - ankle)
            d0 = pb0 + b00 * h0 + b01 * h1 + b02 * h2 - (p0 + f00 * a0 + f01 * a1 + f02 * a2)
            d1 = pb1 + b10 * h0 + b11 * h1 + b12 * h2 - (p1 + f10 * a0 + f11 * a1 + f12 * a2)
            d2 = pb2 + b20 * h0 + b21 * h1 + b22 * h2 - (p2 + f20 * a0 + f21 * a1 + f22 * a2)
            r0 = f00 * d0 + f10 * d1 + f20 * d2
            r1 = f01 * d0 + f11 * d1 + f21 * d2
            r2 = f02 * d0 + f12 * d1 + f22 * d2
            C = math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
            if not cmin <= C <= cmax:
                out_of_reach = True
                C = min(max(C, cmin), cmax)
            c5 = (A * A + Bl * Bl - C * C) / (2.0 * A * Bl)
            knee = math.pi - math.acos(min(1.0, max(-1.0, c5)))
            alpha = math.asin(min(1.0, max(-1.0, A * math.sin(math.pi - knee) / C)))
            ankle_roll = math.atan2(r1, r2)
            ankle_pitch = -math.atan2(r0, math.copysign(1.0, r2) * math.hypot(r1, r2)) - alpha
            # R = Rb^T Rf Rx(-ankle_roll) Ry(-(knee + ankle_pitch)); only the
            # entries the hip angles need
            m01 = b00 * f01 + b10 * f11 + b20 * f21
            m02 = b00 * f02 + b10 * f12 + b20 * f22
            m11 = b01 * f01 + b11 * f11 + b21 * f21
            m12 = b01 * f02 + b11 * f12 + b21 * f22
            m20 = b02 * f00 + b12 * f10 + b22 * f20
            m21 = b02 * f01 + b12 * f11 + b22 * f21
            m22 = b02 * f02 + b12 * f12 + b22 * f22
            cx, sx = math.cos(-ankle_roll), math.sin(-ankle_roll)
            th = -(knee + ankle_pitch)
            cy, sy = math.cos(th), math.sin(th)
            n01 = m01 * cx + m02 * sx
            n11 = m11 * cx + m12 * sx
            n21 = m21 * cx + m22 * sx
            p22 = -m21 * sx + m22 * cx
            n20 = m20 * cy - p22 * sy
            n22 = m20 * sy + p22 * cy
            hip_yaw = math.atan2(-n01, n11)
            cz, sz = math.cos(hip_yaw), math.sin(hip_yaw)
            hip_roll = math.atan2(n21, -n01 * sz + n11 * cz)
            hip_pitch = math.atan2(-n20, n22)
            sol += (hip_yaw, hip_roll, hip_pitch, knee, ankle_pitch, ankle_roll)
        # Rw = Rb^T R_chest = Rz(yaw) Ry(pitch) Rx(roll)
        (c00, c01, c02), (c10, c11, c12), (c20, c21, c22) = target.rot_c.tolist()
        w00 = b00 * c00 + b10 * c10 + b20 * c20
        w10 = b01 * c00 + b11 * c10 + b21 * c20
        w20 = b02 * c00 + b12 * c10 + b22 * c20
        w21 = b02 * c01 + b12 * c11 + b22 * c21
        w22 = b02 * c02 + b12 * c12 + b22 * c22
        pitch = math.atan2(-w20, math.hypot(w21, w22))
        sol += (math.atan2(w10, w00), pitch, math.atan2(w21, w22))
        if not hasattr(self, "_ik_lim"):
            lo, hi = self.lower[IK_JOINTS], self.upper[IK_JOINTS]
            self._ik_lim = list(zip(lo.tolist(), hi.tolist(), (lo - 1e-12).tolist(), (hi + 1e-12).tolist()))
        # the joint limits, checked (with 1e-12 rad of slack) and applied in
        # scalar arithmetic too
        lim = self._ik_lim
        clamped = any(v < lo_e or v > hi_e for v, (_, _, lo_e, hi_e) in zip(sol, lim))
        if clamped:
            sol = [min(max(v, lo), hi) for v, (lo, hi, _, _) in zip(sol, lim)]
        joints = np.array(joints_init, dtype=float)
        joints[IK_JOINTS] = sol
        return joints, clamped or out_of_reach

    def ik_numeric(
        self,
        target: Frames,
        joints_init: np.ndarray,
        max_iters: int = 6,
        tol: float = 1e-6,
        damping: float = 1e-4,
    ) -> IkResult:
        """Joint angles realising the target frames (feet, pelvis, chest).

        The pelvis is placed at its target pose and the legs and the waist (15
        joints) are solved by damped least squares on the feet's 6-D poses and
        the chest's orientation, warm-started from ``joints_init`` (the previous
        tick's solution); the other joints keep their ``joints_init`` values.
        Joint limits are enforced by projection after every step. Damping keeps
        the steps bounded near the stretched knee, where an unreachable foot
        target ends at the nearest reachable pose instead of diverging.
        """
        m, d = self.model, self.data
        q = self._q
        q[0:3] = target.p_b
        q[3:7] = quat_xyzw(target.rot_b)
        joints = np.array(joints_init, dtype=float)
        np.clip(joints, self.lower, self.upper, out=joints)
        e = np.empty(15)
        J = np.empty((15, 15))
        cols = self._ik_cols
        err = np.inf
        clamped = False
        it = 0
        for it in range(1, max_iters + 1):
            q[self.qidx] = joints
            pin.computeJointJacobians(m, d, q)
            pin.updateFramePlacements(m, d)
            Mr, Ml, Mc = d.oMf[self.f_r], d.oMf[self.f_l], d.oMf[self.f_c]
            e[0:3] = target.p_r - Mr.translation
            e[3:6] = pin.log3(target.rot_r.dot(Mr.rotation.T))
            e[6:9] = target.p_l - Ml.translation
            e[9:12] = pin.log3(target.rot_l.dot(Ml.rotation.T))
            e[12:15] = pin.log3(target.rot_c.dot(Mc.rotation.T))
            err = float(np.linalg.norm(e))
            if err < tol:
                it -= 1
                break
            lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
            J[0:6] = pin.getFrameJacobian(m, d, self.f_r, lwa)[:, cols]
            J[6:12] = pin.getFrameJacobian(m, d, self.f_l, lwa)[:, cols]
            J[12:15] = pin.getFrameJacobian(m, d, self.f_c, lwa)[3:6, cols]
            JJt = J @ J.T
            JJt[np.diag_indices(15)] += damping
            dq = J.T @ np.linalg.solve(JJt, e)
            step = float(np.max(np.abs(dq)))
            if step > 0.3:
                dq *= 0.3 / step
            joints[IK_JOINTS] += dq
            lo, hi = self.lower[IK_JOINTS], self.upper[IK_JOINTS]
            if np.any(joints[IK_JOINTS] < lo) or np.any(joints[IK_JOINTS] > hi):
                clamped = True
                np.clip(joints, self.lower, self.upper, out=joints)
        return IkResult(joints, err, it, err < max(tol, 1e-4), clamped)
