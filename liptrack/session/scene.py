"""What a 3D view shows, in the world frame, from the bus messages.

Shared by the recorder (Foxglove's FrameTransforms / SceneUpdate) and the
dashboard (Viser). :class:`SceneBuilder` keeps the latest sensors, truth and
telemetry and turns them into body poses (forward kinematics of the encoder
angles placed at the true pelvis pose, or at the estimated attitude when no
truth is available) and ground markers: support polygon, ZMP (measured,
reference, modified), CoM projection, capture point.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from controller.motion.kinematics import Kinematics
from liptrack import wire
from liptrack.maths.rotations import quat_to_matrix, rpy


@dataclass
class Scene:
    bodies: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    """Body name -> (position (3,), rotation (3, 3)) in the world."""
    polygon: list[np.ndarray] = field(default_factory=list)
    """Support polygon corners (3,) on the ground."""
    points: dict[str, np.ndarray] = field(default_factory=dict)
    """zmp_meas, zmp_ref, zmp_mod, com_ground, capture_point -> (3,) world."""
    forces: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    """Foot force arrows: side -> (origin (3,), force (3,) N, world)."""
    t: float = 0.0
    tick: int = 0


def world_of_ground(tele: wire.Telemetry) -> tuple[np.ndarray, float]:
    """The telemetry's ground frame in the world: (origin (3,), yaw)."""
    gx, gy, gz, gyaw = tele.ground
    wx, wy, wyaw = tele.world_from_pattern
    c, s = math.cos(wyaw), math.sin(wyaw)
    return np.array([wx + c * gx - s * gy, wy + s * gx + c * gy, gz]), wyaw + gyaw


class SceneBuilder:
    """Latest-message cache and converter (not thread-safe; one per consumer)."""

    def __init__(self, kin: Kinematics | None = None) -> None:
        self.kin = kin or Kinematics()
        m = self.kin.model
        self.body_frames = [(f.name, i) for i, f in enumerate(m.frames) if f.type == pin.FrameType.BODY]
        self.sensors: wire.Sensors | None = None
        self.truth: wire.Truth | None = None
        self.tele: wire.Telemetry | None = None

    def update(self, msg: object) -> None:
        if isinstance(msg, wire.Sensors):
            self.sensors = msg
        elif isinstance(msg, wire.Truth):
            self.truth = msg
        elif isinstance(msg, wire.Telemetry):
            self.tele = msg

    def build(self) -> Scene | None:
        s, tr, te = self.sensors, self.truth, self.tele
        if s is None:
            return None
        sc = Scene(t=s.t, tick=s.tick)
        if tr is not None:
            pb, Rb = np.array(tr.base_pos), quat_to_matrix(tr.base_quat)
        elif te is not None:
            pb = np.array([0.0, 0.0, 0.87])
            Rb = rpy(*te.pelvis_rpy)
        else:
            pb, Rb = np.array([0.0, 0.0, 0.87]), np.eye(3)
        kin = self.kin
        q = kin.configuration(np.asarray(s.q), pb, Rb)
        pin.framesForwardKinematics(kin.model, kin.data, q)
        for name, fid in self.body_frames:
            M = kin.data.oMf[fid]
            sc.bodies[name] = (M.translation.copy(), M.rotation.copy())
        if te is not None:
            origin, yaw = world_of_ground(te)
            c, si = math.cos(yaw), math.sin(yaw)

            def W(p: list[float] | None, z: float = 0.0) -> np.ndarray | None:
                if p is None:
                    return None
                return np.array([origin[0] + c * p[0] - si * p[1], origin[1] + si * p[0] + c * p[1], origin[2] + z])

            sc.polygon = [W(v) for v in te.hull]  # type: ignore[misc]
            for k in ("zmp_meas", "zmp_ref", "zmp_mod", "capture_point"):
                v = W(getattr(te, k))
                if v is not None:
                    sc.points[k] = v
            sc.points["com_ground"] = W(te.com)  # type: ignore[assignment]
            sole = {"r": sc.bodies.get("r_sole_link"), "l": sc.bodies.get("l_sole_link")}
            for side, f in (("r", te.f_r), ("l", te.f_l)):
                b = sole[side]
                if b is not None and f[2] > 5.0:
                    R = np.array([[c, -si, 0.0], [si, c, 0.0], [0.0, 0.0, 1.0]])
                    sc.forces[side] = (b[0] - np.array([0, 0, 0.04]), R @ np.asarray(f))
        return sc
