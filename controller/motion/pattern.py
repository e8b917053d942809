"""Walking patterns sampled every control period (5 ms).

"A walking pattern contains desired value of joint angles, body posture and
ZMP for every control cycle (5 ms)" (Section II-B). A :class:`Pattern` holds,
per sample k: time, joint angles, pelvis pose, chest orientation, foot poses
(the frames of Fig. 4), reference ZMP, reference CoM position and velocity and
the support phase.

:func:`generate` builds one from a footstep plan: the ZMP reference through
the steps, the CoM by ZMP preview control on the cart-table model at the
nominal height z_c (Kajita 2003), swing-foot trajectories with smooth
lift-off and touch-down (zero velocity and acceleration), the pelvis heading
between the feet, an upright chest, and joint angles by inverse kinematics.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np

from controller.motion.footsteps import Footstep, GaitParams, Plan, walk_plan
from controller.motion.kinematics import Frames, Kinematics
from controller.motion.preview import preview_gains, preview_track
from liptrack import wire
from liptrack.maths.rotations import matrix_to_quat, quat_to_matrix, quats_to_matrices, rot_z, wrap_angle, yaw_of

SUPPORT_DOUBLE, SUPPORT_RIGHT, SUPPORT_LEFT = 0, 1, 2
SUPPORT_NAMES = ("double", "right", "left")

BUILTIN = wire.BUILTIN_PATTERNS


@dataclass
class Pattern:
    """A walking pattern; arrays have one row per sample (``n``)."""

    name: str
    dt: float
    z_c: float
    t: np.ndarray
    joints: np.ndarray  # (n, 29) rad
    p_b: np.ndarray  # (n, 3) pelvis position, m
    quat_b: np.ndarray  # (n, 4) pelvis orientation [w, x, y, z]
    quat_c: np.ndarray  # (n, 4) chest orientation
    p_r: np.ndarray  # (n, 3) right sole point
    quat_r: np.ndarray
    p_l: np.ndarray
    quat_l: np.ndarray
    zmp: np.ndarray  # (n, 2) reference ZMP, m
    com: np.ndarray  # (n, 3) reference CoM, m
    com_vel: np.ndarray  # (n, 3) m/s
    support: np.ndarray  # (n,) int8: 0 double, 1 right, 2 left
    swing: np.ndarray | None = None  # (n,) progress 0..1 through the current swing, NaN in double support
    footsteps: list[Footstep] = field(default_factory=list)
    meta: dict[str, Any] = field(default_factory=dict)
    _rot: dict[str, np.ndarray] = field(default_factory=dict, repr=False)

    @property
    def n(self) -> int:
        return len(self.t)

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0] + self.dt)

    def rotations(self, key: str) -> np.ndarray:
        """(n, 3, 3) rotation matrices of ``quat_<key>`` (b, c, r, l), cached."""
        R = self._rot.get(key)
        if R is None:
            q = getattr(self, f"quat_{key}")
            R = self._rot[key] = quats_to_matrices(q)
        return R

    def frames(self, k: int) -> Frames:
        """The reference frames of sample ``k`` (copies; safe to modify)."""
        return Frames(
            self.p_r[k].copy(),
            self.rotations("r")[k].copy(),
            self.p_l[k].copy(),
            self.rotations("l")[k].copy(),
            self.p_b[k].copy(),
            self.rotations("b")[k].copy(),
            self.rotations("c")[k].copy(),
            self.com[k].copy(),
        )

    def _land_index(self) -> np.ndarray:
        """(n,) for each single-support sample, the sample where its swing foot
        lands (cached)."""
        land = self._rot.get("land_index")
        if land is None:
            sup = self.support.tolist()
            idx = list(range(self.n))
            for j in range(self.n - 2, -1, -1):
                if sup[j] != SUPPORT_DOUBLE:
                    idx[j] = idx[j + 1] if sup[j + 1] == sup[j] else j + 1
            land = self._rot["land_index"] = np.array(idx)
        return land

    def prepare(self) -> Pattern:
        """Fill the caches the tick reads (rotation matrices, landing indices),
        so the first walking ticks do not: call off the tick path. Returns self."""
        for key in ("b", "c", "r", "l"):
            self.rotations(key)
        self._land_index()
        return self

    def swing_progress(self, k: int) -> float | None:
        if self.swing is None:
            return None
        v = float(self.swing[k])
        return None if math.isnan(v) else v

    def next_foothold(self, k: int) -> tuple[np.ndarray, float] | None:
        """Where the swing foot of sample k lands: (sole position (3,), yaw), or None
        in double support."""
        s = int(self.support[k])
        if s == SUPPORT_DOUBLE:
            return None
        j = int(self._land_index()[k])
        P, R = (self.p_l, self.rotations("l")) if s == SUPPORT_RIGHT else (self.p_r, self.rotations("r"))
        return P[j].copy(), yaw_of(R[j])

    def support_name(self, k: int) -> str:
        return SUPPORT_NAMES[int(self.support[k])]

    def steps_completed(self, k: int) -> int:
        """Footsteps landed by sample k."""
        lands = self.meta.get("land_t", [])
        t = self.t[min(k, self.n - 1)]
        return int(sum(1 for x in lands if x <= t + 1e-9))


# ----------------------------------------------------------------------------
# trajectories
# ----------------------------------------------------------------------------
def _minjerk(s: np.ndarray) -> np.ndarray:
    return s**3 * (10 - 15 * s + 6 * s * s)


_BUMP_PEAK = 0.5**6


def _bump(s: np.ndarray) -> np.ndarray:
    """Swing height profile s^3 (1 - s)^3 / peak: 0 at both ends with zero velocity
    and acceleration, 1 at s = 1/2. The descent mirrors the lift: with the slower
    descent of s^3 (1 - s)^4 the sole skimmed the floor (within 0.5 mm of it for
    the last 10 % of the swing, 90 ms), so the stance leg's servo sag of a few
    tenths of a millimetre put it down that early, in single support by the
    pattern: the CoP jumped between the feet and the foot landed ~2 cm off its
    step, in truth."""
    return s**3 * (1 - s) ** 3 / _BUMP_PEAK


def _zmp_point(f: Footstep, gait: GaitParams) -> np.ndarray:
    inward = gait.zmp_offset_y * (1.0 if f.side == "right" else -1.0)
    c, s = math.cos(f.yaw), math.sin(f.yaw)
    return np.array([f.x + c * gait.zmp_offset_x - s * inward, f.y + s * gait.zmp_offset_x + c * inward])


def _mid_point(a: Footstep, b: Footstep, gait: GaitParams) -> np.ndarray:
    return 0.5 * (_zmp_point(a, gait) + _zmp_point(b, gait))


def _foot_tracks(plan: Plan, t: np.ndarray, gait: GaitParams) -> dict[str, np.ndarray]:
    """Sole positions (n, 3) and yaws (n,) of both feet, and the support phase."""
    n = len(t)
    pos = {"right": np.zeros((n, 3)), "left": np.zeros((n, 3))}
    yaw = {"right": np.zeros(n), "left": np.zeros(n)}
    cur = {"right": plan.initial_r, "left": plan.initial_l}
    for side in ("right", "left"):
        pos[side][:, 0] = cur[side].x
        pos[side][:, 1] = cur[side].y
        yaw[side][:] = cur[side].yaw
    support = np.zeros(n, dtype=np.int8)
    swing = np.full(n, np.nan)
    for f, t0, t1 in zip(plan.steps, plan.lift_t, plan.land_t):
        prev = cur[f.side]
        sw = (t >= t0) & (t < t1)
        s = np.clip((t[sw] - t0) / (t1 - t0), 0.0, 1.0)
        m = _minjerk(s)
        P = pos[f.side]
        P[sw, 0] = prev.x + (f.x - prev.x) * m
        P[sw, 1] = prev.y + (f.y - prev.y) * m
        P[sw, 2] = gait.foot_height * _bump(s)
        dy = wrap_angle(f.yaw - prev.yaw)
        yaw[f.side][sw] = prev.yaw + dy * m
        after = t >= t1
        P[after, 0], P[after, 1], P[after, 2] = f.x, f.y, 0.0
        yaw[f.side][after] = f.yaw
        support[sw] = SUPPORT_LEFT if f.side == "right" else SUPPORT_RIGHT
        swing[sw] = s
        cur[f.side] = f
    return {
        "p_r": pos["right"],
        "p_l": pos["left"],
        "yaw_r": yaw["right"],
        "yaw_l": yaw["left"],
        "support": support,
        "swing": swing,
    }


def _zmp_reference(plan: Plan, t: np.ndarray, gait: GaitParams) -> np.ndarray:
    """ZMP reference (n, 2): under the support foot in single support, moving
    linearly between the feet in double support, centred at start and end."""
    cur = {"right": plan.initial_r, "left": plan.initial_l}
    keys: list[tuple[float, np.ndarray]] = []
    start_mid = _mid_point(plan.initial_r, plan.initial_l, gait)
    keys.append((0.0, start_mid))
    if plan.steps:
        ds = gait.double_support_ratio * gait.step_period
        shift = min(max(ds, 0.4), plan.lift_t[0])
        first_support = cur["left" if plan.steps[0].side == "right" else "right"]
        keys.append((plan.lift_t[0] - shift, start_mid))
        keys.append((plan.lift_t[0], _zmp_point(first_support, gait)))
        for i, (f, t1) in enumerate(zip(plan.steps, plan.land_t)):
            stance = cur["left" if f.side == "right" else "right"]
            keys.append((t1, _zmp_point(stance, gait)))
            cur[f.side] = f
            if i + 1 < len(plan.steps):
                nxt = plan.steps[i + 1]
                new_support = cur["left" if nxt.side == "right" else "right"]
                keys.append((plan.lift_t[i + 1], _zmp_point(new_support, gait)))
            else:
                keys.append((t1 + max(ds, 0.3), _mid_point(cur["right"], cur["left"], gait)))
    kt = np.array([k[0] for k in keys])
    kp = np.array([k[1] for k in keys])
    return np.stack([np.interp(t, kt, kp[:, 0]), np.interp(t, kt, kp[:, 1])], axis=1)


# ----------------------------------------------------------------------------
# generation
# ----------------------------------------------------------------------------
def generate(
    name: str,
    gait: GaitParams,
    kin: Kinematics,
    dt: float = 0.005,
    duration_s: float | None = None,
    stand_joints: np.ndarray | None = None,
    passes: int = 2,
) -> Pattern:
    """Build a pattern from ``gait`` (``gait.steps == 0``: standing for ``duration_s``)."""
    gait.validate()
    plan = walk_plan(gait)
    total = plan.duration if gait.steps > 0 else (duration_s or 10.0)
    if duration_s is not None and gait.steps > 0:
        total = max(total, duration_s)
    n = int(round(total / dt))
    t = np.arange(n) * dt
    tracks = _foot_tracks(plan, t, gait)
    zmp = _zmp_reference(plan, t, gait)
    gains = preview_gains(gait.com_height, dt)
    cx = preview_track(zmp[:, 0], gains)
    cy = preview_track(zmp[:, 1], gains)
    com = np.stack([cx[:, 0], cy[:, 0], np.full(n, gait.com_height)], axis=1)
    com_vel = np.stack([cx[:, 1], cy[:, 1], np.zeros(n)], axis=1)

    if stand_joints is None:
        stand_joints = default_stand_joints(kin)
    joints, p_b, quat_b, quat_r, quat_l = _solve_ik(kin, tracks, com, stand_joints)
    # Second stage (Kajita 2003): the multibody ZMP of this motion differs from
    # the cart-table one (swing leg, angular momentum); preview-control the
    # CoM correction that removes the difference, and solve the IK again.
    mb_zmp = multibody_zmp(kin, t, joints, p_b, quat_b)
    for _ in range(passes):
        err = zmp - mb_zmp
        dx = preview_track(err[:, 0], gains, np.zeros(3), lead_in=0)
        dy = preview_track(err[:, 1], gains, np.zeros(3), lead_in=0)
        com[:, 0] += dx[:, 0]
        com[:, 1] += dy[:, 0]
        com_vel[:, 0] += dx[:, 1]
        com_vel[:, 1] += dy[:, 1]
        joints, p_b, quat_b, quat_r, quat_l = _solve_ik(kin, tracks, com, joints[0])
        mb_zmp = multibody_zmp(kin, t, joints, p_b, quat_b)
    support = tracks["support"]
    meta = {
        "gait": asdict(gait),
        "lift_t": list(plan.lift_t),
        "land_t": list(plan.land_t),
        "generator": "liptrack preview control (Kajita 2003), Q_e=1, R=1e-6, 1.6 s preview, "
        f"{passes} multibody correction passes",
        "multibody_zmp_error_max_m": float(np.linalg.norm(zmp - mb_zmp, axis=1)[2:-2].max()) if n > 4 else 0.0,
    }
    return Pattern(
        name=name,
        dt=dt,
        z_c=gait.com_height,
        t=t,
        joints=joints,
        p_b=p_b,
        quat_b=quat_b,
        quat_c=quat_b.copy(),
        p_r=tracks["p_r"],
        quat_r=quat_r,
        p_l=tracks["p_l"],
        quat_l=quat_l,
        zmp=zmp,
        com=com,
        com_vel=com_vel,
        support=support,
        swing=tracks["swing"],
        footsteps=list(plan.steps),
        meta=meta,
    )


def _solve_ik(kin: Kinematics, tracks: dict[str, np.ndarray], com: np.ndarray, joints0: np.ndarray):
    """Joint angles per sample: feet from the tracks, pelvis placed so the
    whole-body CoM is at ``com`` (fixed-point iteration), heading between the feet."""
    n = len(com)
    joints = np.empty((n, len(joints0)))
    p_b = np.empty((n, 3))
    quat_b = np.empty((n, 4))
    quat_r = np.empty((n, 4))
    quat_l = np.empty((n, 4))
    q_prev = np.array(joints0, dtype=float)
    offset = _initial_offset(kin, q_prev)
    for k in range(n):
        yr, yl = tracks["yaw_r"][k], tracks["yaw_l"][k]
        yb = wrap_angle(yr + 0.5 * wrap_angle(yl - yr))
        Rb = rot_z(yb)
        Rr, Rl = rot_z(yr), rot_z(yl)
        target = Frames(tracks["p_r"][k], Rr, tracks["p_l"][k], Rl, com[k] + offset, Rb, Rb)
        for _ in range(6):
            res = kin.ik(target, q_prev, max_iters=8, tol=1e-10)
            q_prev = res.joints
            c = kin.com(kin.configuration(res.joints, target.p_b, Rb))
            err = com[k] - c
            if float(np.abs(err).max()) < 1e-8:
                break
            target.p_b = target.p_b + err
        offset = target.p_b - com[k]
        joints[k] = q_prev
        p_b[k] = target.p_b
        quat_b[k] = matrix_to_quat(Rb)
        quat_r[k] = matrix_to_quat(Rr)
        quat_l[k] = matrix_to_quat(Rl)
    return joints, p_b, quat_b, quat_r, quat_l


def multibody_zmp(
    kin: Kinematics, t: np.ndarray, joints: np.ndarray, p_b: np.ndarray, quat_b: np.ndarray, g: float = 9.81
) -> np.ndarray:
    """ZMP (n, 2) of the whole-body motion, from the rate of the centroidal momentum.

    With f = M (c'' + g e_z) the ground reaction and n the rate of the angular
    momentum about the CoM c: p_x = c_x - (n_y + c_z f_x) / f_z,
    p_y = c_y + (n_x - c_z f_y) / f_z. Velocities and accelerations by finite
    differences of the configurations.
    """
    import pinocchio as pin

    m, d = kin.model, kin.data
    n = len(t)
    dt = float(t[1] - t[0]) if n > 1 else 0.005
    qs = [kin.configuration(joints[k], p_b[k], quat_to_matrix(quat_b[k])) for k in range(n)]
    vs = [
        pin.difference(m, qs[max(k - 1, 0)], qs[min(k + 1, n - 1)]) / (dt * (min(k + 1, n - 1) - max(k - 1, 0)))
        for k in range(n)
    ]
    out = np.empty((n, 2))
    M = kin.mass
    for k in range(n):
        a = (vs[min(k + 1, n - 1)] - vs[max(k - 1, 0)]) / (dt * max(min(k + 1, n - 1) - max(k - 1, 0), 1))
        pin.computeCentroidalMomentumTimeVariation(m, d, qs[k], vs[k], a)
        c = d.com[0]
        dh = d.dhg
        f = dh.linear + np.array([0.0, 0.0, M * g])
        nn = dh.angular
        out[k, 0] = c[0] - (nn[1] + c[2] * f[0]) / f[2]
        out[k, 1] = c[1] + (nn[0] - c[2] * f[1]) / f[2]
    return out


def _initial_offset(kin: Kinematics, joints: np.ndarray) -> np.ndarray:
    q = kin.configuration(joints, np.zeros(3), np.eye(3))
    return -kin.com(q)


def default_stand_joints(kin: Kinematics) -> np.ndarray:
    """The emulator model's ``stand`` keyframe joint angles (arms, knees bent)."""
    import xml.etree.ElementTree as ET

    from controller.motion.kinematics import ROBOT_XML

    root = ET.parse(ROBOT_XML).getroot()
    key = root.find("./keyframe/key[@name='stand']")
    if key is None:
        raise RuntimeError("robot.xml has no 'stand' keyframe")
    ctrl = np.array([float(v) for v in key.get("ctrl", "").split()])
    return ctrl


# ----------------------------------------------------------------------------
# built-in patterns (the paper's experiments)
# ----------------------------------------------------------------------------
BUILTIN_GAITS: dict[str, GaitParams] = {
    "stand": GaitParams(steps=0),
    "walk": GaitParams(step_length=0.265, step_period=1.1, steps=10),  # Fig. 11-13
    "turn": GaitParams(step_length=0.12, step_period=1.1, steps=8, turn_deg=-90.0),  # Fig. 14-16
    "pavement": GaitParams(step_length=0.2, step_period=1.2, steps=16),  # Fig. 17-18
}


def gait_overrides(name: str, overrides: dict[str, Any] | None) -> dict[str, Any]:
    """The overrides of built-in pattern ``name``'s gait, checked and typed
    (``steps`` as an int): ValueError for an unknown pattern, an unknown
    parameter or a value out of range (:meth:`GaitParams.validate`), naming it."""
    if name not in BUILTIN:
        raise ValueError(f"unknown pattern {name!r}; built-in: {', '.join(BUILTIN)}")
    ov = dict(overrides or {})
    if "steps" in ov:
        ov["steps"] = int(ov["steps"])
    bad = [k for k in ov if k not in GaitParams.__dataclass_fields__]
    if bad:
        raise ValueError(f"unknown pattern parameter(s): {', '.join(bad)}")
    try:
        replace(BUILTIN_GAITS[name], **ov).validate()
    except ValueError as e:
        raise ValueError(f"pattern parameters: {e}") from None
    return ov


def builtin(
    name: str, kin: Kinematics, dt: float = 0.005, duration_s: float | None = None, **overrides: Any
) -> Pattern:
    """One of :data:`BUILTIN`, with optional GaitParams overrides (e.g. ``steps=4``)."""
    if name not in BUILTIN_GAITS:
        raise ValueError(f"unknown pattern {name!r}; built-in: {', '.join(BUILTIN)}")
    gait = replace(BUILTIN_GAITS[name], **overrides)
    return generate(name, gait, kin, dt=dt, duration_s=duration_s)
