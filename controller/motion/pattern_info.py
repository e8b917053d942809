"""A pattern as the controller announces it (``wire.PatternInfo``): its CoM, ZMP,
support phases and footsteps, for evaluation against the emulator's truth.
Pure: no I/O."""

from __future__ import annotations

import math

import numpy as np

from controller.motion.pattern import SUPPORT_NAMES, Pattern
from liptrack import wire
from liptrack.maths.rotations import quat_to_matrix, yaw_of


def landings(p: Pattern) -> list[wire.Landing]:
    """Each single support's end: the swing foot lands there (``Pattern.footsteps`` in order).

    The landing position is the pattern's own sole point at that sample, so it
    holds for patterns read from files too."""
    out: list[wire.Landing] = []
    sup = np.asarray(p.support)
    for k in range(1, len(sup)):
        if sup[k] == 0 and sup[k - 1] != 0:
            side = "left" if SUPPORT_NAMES[int(sup[k - 1])] == "right" else "right"
            pos = p.p_l[k] if side == "left" else p.p_r[k]
            quat = p.quat_l[k] if side == "left" else p.quat_r[k]
            yaw = yaw_of(quat_to_matrix(quat))
            out.append(wire.Landing(side=side, pos=[float(pos[0]), float(pos[1])], yaw=float(yaw), k=k))
    return out


def pattern_info(p: Pattern, tick: int, reset_count: int, world_from_pattern: np.ndarray) -> wire.PatternInfo:
    """The announcement of ``p`` starting at sensor tick ``tick``. Positions are
    rounded to 10 micrometres (the message stays small)."""
    stride = max(1, math.ceil(p.n / wire.PATTERN_INFO_MAX_SAMPLES))
    com = np.round(p.com[::stride], 5).tolist()
    zmp = np.round(p.zmp[::stride, :2], 5).tolist()
    return wire.PatternInfo(
        tick=tick,
        reset_count=reset_count,
        name=p.name,
        dt=p.dt,
        n=p.n,
        stride=stride,
        world_from_pattern=[float(x) for x in world_from_pattern],
        com=com,
        zmp=zmp,
        support=[int(x) for x in p.support[::stride]],
        feet0=[[float(p.p_r[0, 0]), float(p.p_r[0, 1])], [float(p.p_l[0, 0]), float(p.p_l[0, 1])]],
        landings=landings(p),
    )
