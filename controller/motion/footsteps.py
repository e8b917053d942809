"""Footstep plans for the built-in walking patterns (pure numpy).

A plan is a list of :class:`Footstep` (which foot lands where and when) plus
the timing of each step. Coordinates: world frame of the robot's start, x
forward, y left; the robot starts with the sole points at (0, -w/2) and
(0, +w/2), w the step width.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

Side = Literal["right", "left"]


@dataclass(frozen=True)
class Footstep:
    side: Side
    x: float
    y: float
    yaw: float


@dataclass(frozen=True)
class GaitParams:
    """Timing and geometry of a walk (SI units)."""

    step_length: float = 0.265
    """Forward distance of one step (foot to the other foot), m (Fig. 12: 0.265 m)."""
    step_period: float = 1.1
    """Time of one step, s (single + double support) (Fig. 12: 1.1 s)."""
    double_support_ratio: float = 0.2
    """Fraction of the step period in double support."""
    step_width: float = 0.16
    """Lateral distance between the sole points, m."""
    foot_height: float = 0.05
    """Swing foot clearance, m."""
    steps: int = 10
    """Number of steps."""
    start_s: float = 1.0
    """Double support before the first step, s."""
    end_s: float = 1.5
    """Double support after the last step, s."""
    turn_deg: float = 0.0
    """Total heading change over the walk, degrees (negative = clockwise)."""
    first: Side = "right"
    """The foot that swings first."""
    zmp_offset_x: float = 0.015
    """ZMP reference ahead of the sole point under a support foot, m."""
    zmp_offset_y: float = 0.0
    """ZMP reference inward of the sole point, m (towards the other foot)."""
    com_height: float = 0.87
    """z_c, m."""

    def validate(self) -> None:
        from liptrack.configload import check

        check(0.0 <= abs(self.step_length) <= 0.4, "step_length", "must be within +-0.4 m")
        check(0.4 <= self.step_period <= 3.0, "step_period", "must be in [0.4, 3] s")
        check(0.05 <= self.double_support_ratio <= 0.6, "double_support_ratio", "must be in [0.05, 0.6]")
        check(0.1 <= self.step_width <= 0.3, "step_width", "must be in [0.1, 0.3] m")
        check(0.0 < self.foot_height <= 0.12, "foot_height", "must be in (0, 0.12] m")
        check(0 <= self.steps <= 200, "steps", "must be in [0, 200]")
        check(self.start_s >= 0.3 and self.end_s >= 0.5, "start_s", "start >= 0.3 s and end >= 0.5 s")
        check(abs(self.turn_deg) <= 360.0, "turn_deg", "must be within +-360")
        check(0.6 <= self.com_height <= 1.0, "com_height", "must be in [0.6, 1.0] m")


@dataclass
class Plan:
    """Footsteps with their times. ``steps[i]`` lands at ``land_t[i]`` having
    lifted off at ``lift_t[i]``; ``initial`` gives both feet at t = 0."""

    initial_r: Footstep
    initial_l: Footstep
    steps: list[Footstep] = field(default_factory=list)
    lift_t: list[float] = field(default_factory=list)
    land_t: list[float] = field(default_factory=list)
    duration: float = 0.0


def walk_plan(p: GaitParams) -> Plan:
    """A straight (or, with ``turn_deg``, curved) walk of ``p.steps`` steps.

    Footprints follow a centreline: footprint k (k = 1 .. n-1) lies ``step_length``
    ahead of footprint k-1 along the heading, which turns by
    ``turn_deg / (n - 1)`` at each of them, offset by half the step width to
    its side. The last step closes: that foot lands beside the other.
    """
    w = p.step_width / 2
    plan = Plan(Footstep("right", 0.0, -w, 0.0), Footstep("left", 0.0, w, 0.0))
    T = p.step_period
    ds = p.double_support_ratio * T
    n = p.steps
    dth = math.radians(p.turn_deg) / (n - 1) if n > 1 else 0.0
    cx = cy = th = 0.0
    side: Side = p.first
    t = p.start_s
    for k in range(1, n + 1):
        closing = k == n and n > 1
        if not closing:
            th += dth
            cx += p.step_length * math.cos(th)
            cy += p.step_length * math.sin(th)
        off = -w if side == "right" else w
        plan.steps.append(Footstep(side, cx - off * math.sin(th), cy + off * math.cos(th), th))
        plan.lift_t.append(t)
        plan.land_t.append(t + T - ds)
        t += T
        side = "left" if side == "right" else "right"
    plan.duration = (plan.land_t[-1] + ds if plan.steps else p.start_s) + p.end_s
    return plan
