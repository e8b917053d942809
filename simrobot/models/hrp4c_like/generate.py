"""Generate ``robot.xml`` for the HRP-4C-class humanoid ``hrp4c_like``.

The model is written by this script so that its left/right symmetry, its
segment inertias (box approximations) and its ``stand`` keyframe (feet flat on
the floor, knees bent) are derived, not typed by hand. Run it after changing
any number below and commit both files::

    python simrobot/models/hrp4c_like/generate.py

Sources for the numbers: ``shared/reference/hrp4c-class-body.md`` (HRP-4C
published facts: 1.58 m, 43 kg, z_c = 0.87 m; Winter's proportions). Lengths in
metres, masses in kilograms, angles in radians unless the name says ``deg``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

HERE = Path(__file__).resolve().parent

# ---- Geometry (m) ---------------------------------------------------------
ANKLE_HEIGHT = 0.07  # ankle joint centre above the sole's bottom
SOLE_THICKNESS = 0.02
FT_ABOVE_SOLE = 0.04  # force/torque sensor site above the sole's bottom
SOLE_LENGTH = 0.22
SOLE_WIDTH = 0.11
SOLE_X_OFFSET = 0.02  # sole centre ahead of the ankle
SHANK = 0.38
THIGH = 0.38
HIP_Y = 0.08  # half of w, the hip joint distance used by eq. (21)
HIP_BELOW_PELVIS = 0.08
WAIST_ABOVE_PELVIS = 0.10
NECK_ABOVE_WAIST = 0.33
SHOULDER_ABOVE_WAIST = 0.27
SHOULDER_Y = 0.17
UPPER_ARM = 0.27
FOREARM = 0.23

# Foot rubber bush (per foot, about the sensor point): N m/rad and N m s/rad
BUSH_STIFFNESS = 3000.0
BUSH_DAMPING = 40.0
SOLE_SOLREF = "0.015 1"  # rubber sole: MuJoCo soft contact time constant (s) and damping ratio
# The sole touches the ground through two rails, capsules along its two long
# edges whose ends are its corners: on flat ground they touch it at the same
# four corners as a box, and a crease across the foot meets them where it
# crosses them. A box sole did not: standing with a convex crease (a slope
# going down, a tile's edge) under its front, MuJoCo's box-box collider gave it
# the crease's edge contacts and none under the heel, and it sank 7-9 mm into
# that edge (tests/simrobot/test_terrain.py; 15 mm walking). What the
# rails miss: an edge running along the foot between them (the sole bridges it).
SOLE_RAIL_RADIUS = 0.005

# ---- Walking posture of the stand keyframe ---------------------------------
STAND_KNEE = 0.62  # rad of knee flexion, chosen so that the CoM is at z_c ~ 0.87 m


@dataclass(frozen=True)
class Seg:
    """A segment's inertial box: mass (kg), CoM (m, body frame), box size (m)."""

    mass: float
    com: tuple[float, float, float]
    size: tuple[float, float, float]

    def inertial(self) -> str:
        a, b, c = self.size
        m = self.mass
        ixx = m * (b * b + c * c) / 12.0
        iyy = m * (a * a + c * c) / 12.0
        izz = m * (a * a + b * b) / 12.0
        return f'<inertial pos="{_v(self.com)}" mass="{m:.4g}" diaginertia="{ixx:.5g} {iyy:.5g} {izz:.5g}"/>'


def _v(x) -> str:
    return " ".join(f"{c:.6g}" for c in x)


# Masses: legs carry motors, chest carries the computer and batteries.
PELVIS = Seg(6.0, (0.0, 0.0, -0.02), (0.20, 0.26, 0.16))
WAIST_LINK = Seg(0.4, (0.0, 0.0, 0.0), (0.06, 0.06, 0.06))
CHEST = Seg(12.2, (0.0, 0.0, 0.17), (0.20, 0.28, 0.30))
NECK_LINK = Seg(0.3, (0.0, 0.0, 0.03), (0.05, 0.05, 0.06))
HEAD = Seg(3.1, (0.0, 0.0, 0.13), (0.18, 0.16, 0.22))
HIP_YAW_LINK = Seg(0.6, (0.0, 0.0, 0.03), (0.08, 0.08, 0.06))
HIP_ROLL_LINK = Seg(0.9, (0.0, 0.0, 0.0), (0.09, 0.09, 0.09))
THIGH_LINK = Seg(3.2, (0.0, 0.0, -0.16), (0.11, 0.11, 0.34))
SHANK_LINK = Seg(2.0, (0.0, 0.0, -0.15), (0.09, 0.09, 0.34))
ANKLE_LINK = Seg(0.3, (0.0, 0.0, 0.0), (0.06, 0.06, 0.06))
FOOT_LINK = Seg(0.4, (0.0, 0.0, -0.01), (0.08, 0.07, 0.04))
SOLE_LINK = Seg(0.45, (SOLE_X_OFFSET, 0.0, -0.03), (SOLE_LENGTH, SOLE_WIDTH, 0.02))
SHOULDER_LINK = Seg(0.25, (0.0, 0.0, 0.0), (0.06, 0.06, 0.06))
UPPER_ARM_LINK = Seg(1.0, (0.0, 0.0, -0.12), (0.07, 0.07, 0.25))
FOREARM_LINK = Seg(0.6, (0.0, 0.0, -0.10), (0.06, 0.06, 0.21))
WRIST_LINK = Seg(0.1, (0.0, 0.0, 0.0), (0.04, 0.04, 0.04))
HAND = Seg(0.25, (0.0, 0.0, -0.06), (0.04, 0.08, 0.12))


@dataclass(frozen=True)
class J:
    """Joint spec: range (rad), torque limit (N m), servo kp (N m/rad), kv (N m s/rad),
    armature (kg m^2), dry friction (N m), viscous damping (N m s/rad)."""

    lo: float
    hi: float
    tau: float
    kp: float
    kv: float
    armature: float
    friction: float
    damping: float


def deg(x: float) -> float:
    return math.radians(x)


LEG = dict(armature=0.08, friction=0.3, damping=0.5)
JOINTS: dict[str, J] = {
    "hip_yaw": J(deg(-45), deg(45), 80, 3000, 60, **LEG),
    "hip_roll_r": J(deg(-30), deg(25), 150, 6000, 120, **LEG),
    "hip_pitch": J(deg(-110), deg(30), 150, 6000, 120, **LEG),
    "knee": J(deg(0), deg(140), 200, 6000, 120, **LEG),
    "ankle_pitch": J(deg(-60), deg(45), 120, 4000, 80, armature=0.05, friction=0.3, damping=0.5),
    "ankle_roll_r": J(deg(-25), deg(25), 80, 4000, 80, armature=0.05, friction=0.3, damping=0.5),
    "waist_yaw": J(deg(-45), deg(45), 80, 2000, 40, armature=0.05, friction=0.2, damping=0.3),
    "waist_pitch": J(deg(-20), deg(45), 100, 3000, 60, armature=0.05, friction=0.2, damping=0.3),
    "waist_roll": J(deg(-20), deg(20), 100, 3000, 60, armature=0.05, friction=0.2, damping=0.3),
    "neck_yaw": J(deg(-60), deg(60), 10, 60, 1.5, armature=0.01, friction=0.05, damping=0.1),
    "neck_pitch": J(deg(-30), deg(40), 10, 60, 1.5, armature=0.01, friction=0.05, damping=0.1),
    "shoulder_pitch": J(deg(-180), deg(60), 40, 300, 6, armature=0.02, friction=0.1, damping=0.2),
    "shoulder_roll_r": J(deg(-100), deg(10), 40, 300, 6, armature=0.02, friction=0.1, damping=0.2),
    "shoulder_yaw": J(deg(-90), deg(90), 20, 200, 4, armature=0.02, friction=0.1, damping=0.2),
    "elbow": J(deg(-135), deg(0), 30, 200, 4, armature=0.02, friction=0.1, damping=0.2),
    "wrist_yaw": J(deg(-90), deg(90), 10, 50, 1, armature=0.01, friction=0.05, damping=0.1),
    "wrist_pitch": J(deg(-60), deg(60), 10, 50, 1, armature=0.01, friction=0.05, damping=0.1),
}

# Joint order, for the record; simrobot/controller read it from the model and
# liptrack/wire.py checks it is the same.
LEG_JOINTS = ["hip_yaw", "hip_roll", "hip_pitch", "knee", "ankle_pitch", "ankle_roll"]
ARM_JOINTS = [
    "shoulder_pitch",
    "shoulder_roll",
    "shoulder_yaw",
    "elbow",
    "wrist_yaw",
    "wrist_pitch",
]


def spec_of(side: str, base: str) -> J:
    """Joint spec for a side ('r' or 'l'); roll-type joints mirror their range."""
    key = base + "_r" if base + "_r" in JOINTS else base
    j = JOINTS[key]
    if key.endswith("_r") and side == "l":
        j = J(-j.hi, -j.lo, j.tau, j.kp, j.kv, j.armature, j.friction, j.damping)
    if base in ("hip_yaw", "shoulder_yaw", "wrist_yaw") and side == "l":
        j = J(-j.hi, -j.lo, j.tau, j.kp, j.kv, j.armature, j.friction, j.damping)
    return j


class Xml:
    def __init__(self) -> None:
        self.lines: list[str] = []
        self.depth = 0
        self.joints: list[tuple[str, J]] = []

    def add(self, s: str) -> None:
        self.lines.append("  " * self.depth + s)

    def open(self, s: str) -> None:
        self.add(s)
        self.depth += 1

    def close(self, tag: str) -> None:
        self.depth -= 1
        self.add(f"</{tag}>")

    def joint(self, name: str, axis: str, j: J) -> None:
        self.joints.append((name, j))
        self.add(
            f'<joint name="{name}" axis="{axis}" range="{j.lo:.4f} {j.hi:.4f}" '
            f'armature="{j.armature}" frictionloss="{j.friction}" damping="{j.damping}"/>'
        )


def leg(x: Xml, side: str) -> None:
    s = side
    y = -HIP_Y if side == "r" else HIP_Y
    x.open(f'<body name="{s}_hip_yaw_link" pos="0 {y} {-HIP_BELOW_PELVIS}">')
    x.add(HIP_YAW_LINK.inertial())
    x.joint(f"{s}_hip_yaw", "0 0 1", spec_of(s, "hip_yaw"))
    x.open(f'<body name="{s}_hip_roll_link">')
    x.add(HIP_ROLL_LINK.inertial())
    x.joint(f"{s}_hip_roll", "1 0 0", spec_of(s, "hip_roll"))
    x.add('<geom class="visual" type="sphere" size="0.05" rgba="0.3 0.3 0.35 1"/>')
    x.open(f'<body name="{s}_thigh">')
    x.add(THIGH_LINK.inertial())
    x.joint(f"{s}_hip_pitch", "0 1 0", spec_of(s, "hip_pitch"))
    x.add(f'<geom class="visual" type="capsule" fromto="0 0 0 0 0 {-THIGH}" size="0.055"/>')
    x.add(f'<geom class="collision" type="capsule" fromto="0 0 -0.06 0 0 {-THIGH + 0.06}" size="0.05"/>')
    x.open(f'<body name="{s}_shank" pos="0 0 {-THIGH}">')
    x.add(SHANK_LINK.inertial())
    x.joint(f"{s}_knee", "0 1 0", spec_of(s, "knee"))
    x.add(f'<geom class="visual" type="capsule" fromto="0 0 0 0 0 {-SHANK}" size="0.045"/>')
    x.add(f'<geom class="collision" type="capsule" fromto="0 0 -0.05 0 0 {-SHANK + 0.07}" size="0.042"/>')
    x.open(f'<body name="{s}_ankle_pitch_link" pos="0 0 {-SHANK}">')
    x.add(ANKLE_LINK.inertial())
    x.joint(f"{s}_ankle_pitch", "0 1 0", spec_of(s, "ankle_pitch"))
    x.open(f'<body name="{s}_foot">')
    x.add(FOOT_LINK.inertial())
    x.joint(f"{s}_ankle_roll", "1 0 0", spec_of(s, "ankle_roll"))
    x.add('<geom class="visual" type="box" size="0.04 0.035 0.02" pos="0 0 -0.01" rgba="0.3 0.3 0.35 1"/>')
    ft_z = -(ANKLE_HEIGHT - FT_ABOVE_SOLE)
    # The sole is a separate body with no joint: the F/T sensor measures the
    # interaction between it (and everything below it) and the foot.
    x.open(f'<body name="{s}_sole_link" pos="0 0 {ft_z:.4f}">')
    x.add(SOLE_LINK.inertial())
    # Rubber bush between the sensor and the sole (as in HRP-2/HRP-4C feet): a
    # passive, unactuated and unsensed roll/pitch compliance. The controller's
    # kinematics treats it as rigid, as on the real robot.
    for jn, axis in (("bush_pitch", "0 1 0"), ("bush_roll", "1 0 0")):
        x.add(
            f'<joint name="{s}_{jn}" axis="{axis}" range="-0.15 0.15" stiffness="{BUSH_STIFFNESS}" '
            f'damping="{BUSH_DAMPING}" armature="0.002"/>'
        )
    zb = -FT_ABOVE_SOLE  # sole bottom in this body's frame
    x.add(f'<site name="{s}_ft" pos="0 0 0" size="0.01" rgba="1 0.5 0 1"/>')
    x.add(f'<site name="{s}_sole" pos="0 0 {zb:.4f}" size="0.01" rgba="0 1 0 1"/>')
    # the sole's outline (no collision: the ground meets the rails below)
    x.add(
        f'<geom name="{s}_sole_geom" class="sole" type="box" contype="0" conaffinity="0" '
        f'pos="{SOLE_X_OFFSET} 0 {zb + SOLE_THICKNESS / 2:.4f}" '
        f'size="{SOLE_LENGTH / 2} {SOLE_WIDTH / 2} {SOLE_THICKNESS / 2}"/>'
    )
    r = SOLE_RAIL_RADIUS
    x0, x1 = SOLE_X_OFFSET - SOLE_LENGTH / 2, SOLE_X_OFFSET + SOLE_LENGTH / 2
    for j, y in enumerate((-SOLE_WIDTH / 2, SOLE_WIDTH / 2)):
        x.add(
            f'<geom name="{s}_sole_rail_{j}" class="sole" type="capsule" size="{r}" '
            f'fromto="{x0:.4f} {y:.4f} {zb + r:.4f} {x1:.4f} {y:.4f} {zb + r:.4f}"/>'
        )
    x.add(
        f'<geom class="visual" type="box" pos="{SOLE_X_OFFSET} 0 {zb + 0.025:.4f}" '
        f'size="{SOLE_LENGTH / 2 - 0.005} {SOLE_WIDTH / 2 - 0.005} 0.015" rgba="0.2 0.2 0.22 1"/>'
    )
    for t in ("sole_link", "foot", "ankle_pitch_link", "shank", "thigh", "hip_roll_link", "hip_yaw_link"):
        x.close("body")
        _ = t


def arm(x: Xml, side: str) -> None:
    s = side
    y = -SHOULDER_Y if side == "r" else SHOULDER_Y
    x.open(f'<body name="{s}_shoulder_pitch_link" pos="0 {y} {SHOULDER_ABOVE_WAIST}">')
    x.add(SHOULDER_LINK.inertial())
    x.joint(f"{s}_shoulder_pitch", "0 1 0", spec_of(s, "shoulder_pitch"))
    x.add('<geom class="visual" type="sphere" size="0.045" rgba="0.85 0.85 0.9 1"/>')
    x.open(f'<body name="{s}_shoulder_roll_link">')
    x.add(SHOULDER_LINK.inertial())
    x.joint(f"{s}_shoulder_roll", "1 0 0", spec_of(s, "shoulder_roll"))
    x.open(f'<body name="{s}_upper_arm">')
    x.add(UPPER_ARM_LINK.inertial())
    x.joint(f"{s}_shoulder_yaw", "0 0 1", spec_of(s, "shoulder_yaw"))
    x.add(f'<geom class="visual" type="capsule" fromto="0 0 0 0 0 {-UPPER_ARM}" size="0.035"/>')
    x.add(f'<geom class="collision" type="capsule" fromto="0 0 -0.04 0 0 {-UPPER_ARM + 0.03}" size="0.033"/>')
    x.open(f'<body name="{s}_forearm" pos="0 0 {-UPPER_ARM}">')
    x.add(FOREARM_LINK.inertial())
    x.joint(f"{s}_elbow", "0 1 0", spec_of(s, "elbow"))
    x.add(f'<geom class="visual" type="capsule" fromto="0 0 0 0 0 {-FOREARM}" size="0.03"/>')
    x.add(f'<geom class="collision" type="capsule" fromto="0 0 -0.03 0 0 {-FOREARM + 0.02}" size="0.028"/>')
    x.open(f'<body name="{s}_wrist_link" pos="0 0 {-FOREARM}">')
    x.add(WRIST_LINK.inertial())
    x.joint(f"{s}_wrist_yaw", "0 0 1", spec_of(s, "wrist_yaw"))
    x.open(f'<body name="{s}_hand">')
    x.add(HAND.inertial())
    x.joint(f"{s}_wrist_pitch", "0 1 0", spec_of(s, "wrist_pitch"))
    x.add('<geom class="visual" type="box" pos="0 0 -0.06" size="0.02 0.04 0.06"/>')
    x.add('<geom class="collision" type="box" pos="0 0 -0.06" size="0.02 0.04 0.06"/>')
    for _ in range(6):
        x.close("body")


def build() -> tuple[str, list[tuple[str, J]]]:
    x = Xml()
    x.add("<!-- GENERATED by generate.py: edit that file, not this one. -->")
    x.open('<mujoco model="hrp4c_like">')
    x.add('<compiler angle="radian" autolimits="true"/>')
    x.add('<option timestep="0.001" integrator="implicitfast" gravity="0 0 -9.81"/>')
    x.open("<default>")
    x.open('<default class="hrp4c_like">')
    x.open('<default class="visual">')
    x.add('<geom contype="0" conaffinity="0" group="2" density="0" rgba="0.85 0.85 0.9 1"/>')
    x.close("default")
    x.open('<default class="collision">')
    x.add('<geom contype="2" conaffinity="1" group="3" density="0" rgba="0.5 0.6 0.9 0.4"/>')
    x.close("default")
    x.open('<default class="sole">')
    x.add(
        '<geom contype="2" conaffinity="1" group="3" density="0" friction="1.0 0.02 0.001" '
        f'solref="{SOLE_SOLREF}" solimp="0.95 0.99 0.001" condim="3" rgba="0.1 0.1 0.1 1"/>'
    )
    x.close("default")
    x.close("default")
    x.close("default")

    x.open("<worldbody>")
    x.open('<body name="pelvis" pos="0 0 1.0" childclass="hrp4c_like">')
    x.add('<freejoint name="root"/>')
    x.add(PELVIS.inertial())
    x.add('<site name="imu" pos="0 0 0" size="0.01" rgba="1 0 0 1"/>')
    x.add('<geom class="visual" type="box" pos="0 0 -0.02" size="0.09 0.12 0.07" rgba="0.3 0.3 0.35 1"/>')
    x.add('<geom class="collision" type="box" pos="0 0 -0.02" size="0.09 0.12 0.07"/>')
    leg(x, "r")
    leg(x, "l")
    # waist: yaw, pitch, roll between pelvis and chest
    x.open(f'<body name="waist_yaw_link" pos="0 0 {WAIST_ABOVE_PELVIS}">')
    x.add(WAIST_LINK.inertial())
    x.joint("waist_yaw", "0 0 1", JOINTS["waist_yaw"])
    x.open('<body name="waist_pitch_link">')
    x.add(WAIST_LINK.inertial())
    x.joint("waist_pitch", "0 1 0", JOINTS["waist_pitch"])
    x.open('<body name="chest">')
    x.add(CHEST.inertial())
    x.joint("waist_roll", "1 0 0", JOINTS["waist_roll"])
    x.add('<site name="chest_site" pos="0 0 0.15" size="0.01" rgba="0 0 1 1"/>')
    x.add('<geom class="visual" type="box" pos="0 0 0.16" size="0.09 0.14 0.14"/>')
    x.add('<geom class="collision" type="box" pos="0 0 0.16" size="0.09 0.14 0.14"/>')
    x.open(f'<body name="neck_link" pos="0 0 {NECK_ABOVE_WAIST}">')
    x.add(NECK_LINK.inertial())
    x.joint("neck_yaw", "0 0 1", JOINTS["neck_yaw"])
    x.open('<body name="head">')
    x.add(HEAD.inertial())
    x.joint("neck_pitch", "0 1 0", JOINTS["neck_pitch"])
    x.add('<geom class="visual" type="sphere" pos="0 0 0.14" size="0.1"/>')
    x.add('<geom class="collision" type="sphere" pos="0 0 0.14" size="0.1"/>')
    x.close("body")
    x.close("body")
    arm(x, "r")
    arm(x, "l")
    x.close("body")
    x.close("body")
    x.close("body")
    x.close("body")  # pelvis
    x.close("worldbody")

    x.open("<actuator>")
    for name, j in x.joints:
        x.add(
            f'<position name="{name}" joint="{name}" kp="{j.kp}" kv="{j.kv}" '
            f'forcerange="{-j.tau} {j.tau}" ctrlrange="{j.lo:.4f} {j.hi:.4f}"/>'
        )
    x.close("actuator")

    x.open("<sensor>")
    x.add('<gyro name="imu_gyro" site="imu"/>')
    x.add('<accelerometer name="imu_accel" site="imu"/>')
    x.add('<framequat name="imu_quat" objtype="site" objname="imu"/>')
    for s in ("r", "l"):
        x.add(f'<force name="{s}_ft_force" site="{s}_ft"/>')
        x.add(f'<torque name="{s}_ft_torque" site="{s}_ft"/>')
    x.close("sensor")
    x.close("mujoco")
    return "\n".join(x.lines) + "\n", x.joints


def stand_joint_angles(joint_names: list[str]) -> dict[str, float]:
    """The stand posture: knees bent by STAND_KNEE, feet flat, upper body upright,
    arms slightly away from the body with elbows bent."""
    a = STAND_KNEE / 2.0
    q = {n: 0.0 for n in joint_names}
    for s, sign in (("r", -1.0), ("l", 1.0)):
        q[f"{s}_hip_pitch"] = -a
        q[f"{s}_knee"] = STAND_KNEE
        q[f"{s}_ankle_pitch"] = -a
        q[f"{s}_shoulder_roll"] = sign * 0.12
        q[f"{s}_elbow"] = -0.5
        q[f"{s}_shoulder_pitch"] = 0.1
    return q


def main(out: Path = HERE / "robot.xml") -> None:
    """Write the model (with its stand keyframe) to ``out`` (default: beside this script)."""
    import mujoco
    import numpy as np

    xml, joints = build()
    out.write_text(xml)
    names = [n for n, _ in joints]
    model = mujoco.MjModel.from_xml_path(str(out))
    data = mujoco.MjData(model)
    qd = stand_joint_angles(names)
    for n, v in qd.items():
        data.qpos[model.joint(n).qposadr[0]] = v
    data.qpos[3:7] = [1, 0, 0, 0]
    data.qpos[2] = 1.0
    mujoco.mj_kinematics(model, data)
    sole_z = min(data.site("r_sole").xpos[2], data.site("l_sole").xpos[2])
    data.qpos[2] += -sole_z
    # centre the feet (the sole midpoint) under the world origin in x
    mujoco.mj_kinematics(model, data)
    data.qpos[0] -= 0.5 * (data.site("r_sole").xpos[0] + data.site("l_sole").xpos[0])
    mujoco.mj_forward(model, data)
    com = data.subtree_com[0]
    mass = model.body_subtreemass[0]
    qpos = " ".join(f"{v:.6g}" for v in data.qpos)
    ctrl = " ".join(f"{qd[n]:.6g}" for n in names)
    key = f'  <keyframe>\n    <key name="stand" qpos="{qpos}" ctrl="{ctrl}"/>\n  </keyframe>\n'
    xml = xml.replace("</mujoco>\n", key + "</mujoco>\n")
    out.write_text(xml)
    zs = [data.geom_xpos[i][2] + model.geom_size[i][2] for i in range(model.ngeom)]
    print(f"mass {mass:.3f} kg, stand CoM {np.round(com, 4)}, height {max(zs):.3f} m")
    print(f"pelvis z {data.qpos[2]:.4f}, joints {len(names)}")


if __name__ == "__main__":
    import sys

    main(Path(sys.argv[1]) if len(sys.argv) > 1 else HERE / "robot.xml")
