"""A :class:`~liptrack.session.scene.Scene` as Foxglove's well-known messages (protobuf, foxglove-sdk)."""

from __future__ import annotations

import foxglove.messages as fm

from liptrack.maths.rotations import matrix_to_quat
from liptrack.session.scene import Scene

COLORS = {
    "zmp_meas": fm.Color(r=1.0, g=0.2, b=0.2, a=1.0),
    "zmp_ref": fm.Color(r=1.0, g=0.7, b=0.2, a=1.0),
    "zmp_mod": fm.Color(r=0.9, g=0.2, b=0.9, a=1.0),
    "com_ground": fm.Color(r=0.2, g=0.4, b=1.0, a=1.0),
    "capture_point": fm.Color(r=0.2, g=0.9, b=0.9, a=1.0),
}


def _ts(ns: int) -> fm.Timestamp:
    return fm.Timestamp(ns // 1_000_000_000, ns % 1_000_000_000)


def transforms(sc: Scene, ns: int) -> bytes:
    """One FrameTransform per robot body, parent ``world``."""
    ts = _ts(ns)
    out = []
    for name, (p, R) in sc.bodies.items():
        q = matrix_to_quat(R)
        out.append(
            fm.FrameTransform(
                timestamp=ts,
                parent_frame_id="world",
                child_frame_id=name,
                translation=fm.Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])),
                rotation=fm.Quaternion(x=float(q[1]), y=float(q[2]), z=float(q[3]), w=float(q[0])),
            )
        )
    return fm.FrameTransforms(transforms=out).encode()


def scene_update(sc: Scene, ns: int) -> bytes:
    """Support polygon (line loop), ZMPs, CoM projection, capture point (spheres),
    a skeleton (lines between body origins) and foot force arrows."""
    ts = _ts(ns)
    ents = []
    if sc.polygon:
        pts = [fm.Point3(x=float(p[0]), y=float(p[1]), z=float(p[2]) + 0.002) for p in sc.polygon]
        ents.append(
            fm.SceneEntity(
                timestamp=ts,
                frame_id="world",
                id="support_polygon",
                lines=[
                    fm.LinePrimitive(
                        type=fm.LinePrimitiveLineType.LineLoop,
                        thickness=0.005,
                        scale_invariant=False,
                        points=pts,
                        color=fm.Color(r=0.1, g=0.8, b=0.1, a=1.0),
                    )
                ],
            )
        )
    spheres = []
    for k, p in sc.points.items():
        spheres.append(
            fm.SpherePrimitive(
                pose=fm.Pose(
                    position=fm.Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2]) + 0.005),
                    orientation=fm.Quaternion(x=0, y=0, z=0, w=1),
                ),
                size=fm.Vector3(x=0.025, y=0.025, z=0.025),
                color=COLORS.get(k, fm.Color(r=1, g=1, b=1, a=1)),
            )
        )
    if spheres:
        ents.append(fm.SceneEntity(timestamp=ts, frame_id="world", id="points", spheres=spheres))
    seg = []
    for a, b in SKELETON:
        if a in sc.bodies and b in sc.bodies:
            pa, pb = sc.bodies[a][0], sc.bodies[b][0]
            seg += [
                fm.Point3(x=float(pa[0]), y=float(pa[1]), z=float(pa[2])),
                fm.Point3(x=float(pb[0]), y=float(pb[1]), z=float(pb[2])),
            ]
    if seg:
        ents.append(
            fm.SceneEntity(
                timestamp=ts,
                frame_id="world",
                id="skeleton",
                lines=[
                    fm.LinePrimitive(
                        type=fm.LinePrimitiveLineType.LineList,
                        thickness=0.02,
                        scale_invariant=False,
                        points=seg,
                        color=fm.Color(r=0.8, g=0.8, b=0.85, a=1.0),
                    )
                ],
            )
        )
    arrows = []
    for _side, (o, f) in sc.forces.items():
        L = float((f @ f) ** 0.5) / 1000.0  # 1 m per kN
        if L < 1e-3:
            continue
        q = _quat_x_to(f)
        arrows.append(
            fm.ArrowPrimitive(
                pose=fm.Pose(position=fm.Vector3(x=float(o[0]), y=float(o[1]), z=float(o[2])), orientation=q),
                shaft_length=L,
                shaft_diameter=0.01,
                head_length=0.03,
                head_diameter=0.03,
                color=fm.Color(r=1.0, g=1.0, b=0.2, a=1.0),
            )
        )
    if arrows:
        ents.append(fm.SceneEntity(timestamp=ts, frame_id="world", id="forces", arrows=arrows))
    return fm.SceneUpdate(entities=ents).encode()


def _quat_x_to(v) -> fm.Quaternion:
    """Rotation taking +x onto the direction of v."""
    import numpy as np

    x = np.array([1.0, 0.0, 0.0])
    d = np.asarray(v, dtype=float) / float(np.linalg.norm(v))
    c = float(x @ d)
    if c < -0.999999:
        return fm.Quaternion(x=0.0, y=0.0, z=1.0, w=0.0)
    ax = np.cross(x, d)
    w = 1.0 + c
    n = (w * w + float(ax @ ax)) ** 0.5
    return fm.Quaternion(x=float(ax[0] / n), y=float(ax[1] / n), z=float(ax[2] / n), w=float(w / n))


SKELETON = [
    ("pelvis", "chest"),
    ("chest", "head"),
    ("pelvis", "r_hip_roll_link"),
    ("r_hip_roll_link", "r_shank"),
    ("r_shank", "r_foot"),
    ("r_foot", "r_sole_link"),
    ("pelvis", "l_hip_roll_link"),
    ("l_hip_roll_link", "l_shank"),
    ("l_shank", "l_foot"),
    ("l_foot", "l_sole_link"),
    ("chest", "r_shoulder_pitch_link"),
    ("r_shoulder_pitch_link", "r_forearm"),
    ("r_forearm", "r_hand"),
    ("chest", "l_shoulder_pitch_link"),
    ("l_shoulder_pitch_link", "l_forearm"),
    ("l_forearm", "l_hand"),
]
