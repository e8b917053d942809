"""The ground frame for CoM/ZMP control (Section IV-A, Fig. 8).

A frame whose origin is on the ground and whose z axis is vertical:

* single support: origin on the support sole (the sole point below the
  ankle), x axis along the support foot's heading (Fig. 8a);
* double support: origin at the midpoint of the two soles, x axis along the
  average of the two headings (Fig. 8b).

The CoM and the ZMP are measured and controlled in this frame. It jumps at
touchdown and liftoff; :class:`GroundTrack` keeps the accumulated transform so
trajectories can be drawn in one continuous frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from liptrack.maths.rotations import mean_yaw, wrap_angle, yaw_of

Support = Literal["double", "right", "left"]


@dataclass(frozen=True)
class GroundFrame:
    """Origin (x, y, z) in the parent frame (m) and heading yaw (rad)."""

    origin: np.ndarray
    yaw: float

    def __post_init__(self) -> None:
        # cos, sin and the origin as floats, for the per-tick transforms (a
        # functools.cached_property costs more than it saves: it takes a lock)
        object.__setattr__(self, "_cs", (math.cos(self.yaw), math.sin(self.yaw), list(map(float, self.origin))))

    def rotation(self) -> np.ndarray:
        c, s, _ = self._cs
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    def to_local(self, p: np.ndarray) -> np.ndarray:
        """A point of the parent frame in this frame."""
        c, s, o = self._cs
        dx, dy = float(p[0]) - o[0], float(p[1]) - o[1]
        if len(p) == 2:
            return np.array([c * dx + s * dy, -s * dx + c * dy])
        return np.array([c * dx + s * dy, -s * dx + c * dy, float(p[2]) - o[2]])

    def vec_to_local(self, v: np.ndarray) -> np.ndarray:
        """A free vector (velocity, force, torque) of the parent frame in this frame."""
        c, s, _ = self._cs
        x, y = float(v[0]), float(v[1])
        if len(v) == 2:
            return np.array([c * x + s * y, -s * x + c * y])
        return np.array([c * x + s * y, -s * x + c * y, float(v[2])])

    def to_parent(self, p: np.ndarray) -> np.ndarray:
        """A point of this frame in the parent frame."""
        p = np.asarray(p, dtype=float)
        c, s, _ = self._cs
        out = p.copy()
        out[0] = c * p[0] - s * p[1]
        out[1] = s * p[0] + c * p[1]
        return out + self.origin[: len(p)]

    def vec_to_parent(self, v: np.ndarray) -> np.ndarray:
        """A free vector of this frame in the parent frame."""
        c, s, _ = self._cs
        x, y = float(v[0]), float(v[1])
        if len(v) == 2:
            return np.array([c * x - s * y, s * x + c * y])
        return np.array([c * x - s * y, s * x + c * y, float(v[2])])


def ground_frame(
    support: Support,
    p_r: np.ndarray,
    rot_r: np.ndarray,
    p_l: np.ndarray,
    rot_l: np.ndarray,
) -> GroundFrame:
    """The ground frame of Fig. 8 from the sole frames (positions m, rotations
    sole-to-parent) expressed in any parent frame with a vertical z axis."""
    if support == "right":
        return GroundFrame(np.asarray(p_r, dtype=float).copy(), yaw_of(rot_r))
    if support == "left":
        return GroundFrame(np.asarray(p_l, dtype=float).copy(), yaw_of(rot_l))
    origin = 0.5 * (np.asarray(p_r, dtype=float) + np.asarray(p_l, dtype=float))
    return GroundFrame(origin, mean_yaw(yaw_of(rot_r), yaw_of(rot_l)))


def relative(a: GroundFrame, b: GroundFrame) -> GroundFrame:
    """Frame ``b`` expressed in frame ``a`` (both given in the same parent)."""
    return GroundFrame(a.to_local(b.origin), wrap_angle(b.yaw - a.yaw))


class GroundTrack:
    """Bookkeeping of the ground frame's jumps (Section IV-A).

    Each tick, :meth:`update` takes the current ground frame and, in the same
    parent frame and at the same instant, the previous one recomputed with the
    current kinematics. When the support changes the frame jumps by their
    relative transform; the track composes the jumps so that
    :meth:`to_track` maps a point of the current ground frame into the frame
    of the first one (a continuous "world" for plots and logs).
    """

    def __init__(self) -> None:
        self.track_from_ground = GroundFrame(np.zeros(3), 0.0)
        self.jumps = 0

    def jump(self, old_in_parent: GroundFrame, new_in_parent: GroundFrame) -> GroundFrame:
        """Record a jump from ``old`` to ``new`` (both in the same parent frame);
        returns ``new`` expressed in ``old``."""
        rel = relative(old_in_parent, new_in_parent)
        T = self.track_from_ground
        self.track_from_ground = GroundFrame(T.to_parent(rel.origin), wrap_angle(T.yaw + rel.yaw))
        self.jumps += 1
        return rel

    def to_track(self, p_in_ground: np.ndarray) -> np.ndarray:
        return self.track_from_ground.to_parent(p_in_ground)
