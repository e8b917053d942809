"""Ground inclination under each foot (liptrack's addition to the paper).

The paper's pattern is flat, and its foot torque control (eqs. 14-17) lets a
support foot fit small slopes. On a lasting slope that costs: eq. (14)'s
``-delta/T`` term pulls each foot back towards the pattern's flat sole, so a
foot held at the slope's angle needs a torque error of ``D delta / T`` (on 5
degrees with D = 150 N m s/rad and T = 0.5 s, 26 N m: the CoP sits 6 cm off its
target), and every swing foot lands flat, on its toe uphill and its heel
downhill. The body then leans by what the ankle does not take.

This module keeps, per foot, the gradient of the ground under it, from the
encoders and the IMU only: a foot that carries load with its centre of pressure
well inside its sole is flat on the ground, so its sole normal (kinematics
under the estimated pelvis attitude) is the ground's normal. A swing foot's
estimate moves during the swing to the support foot's: on a lasting slope the
next ground lies like the present one (a dead band or a mean over several
steps, measured, kept tiles but lost slopes: docs/equations.md). The
stabilizer tilts each foot's reference frame parallel to its estimate before
eq. (15), so eq. (14)'s neutral point is the ground's inclination rather than the flat pattern's, and
predicts the landing height from the support foot's gradient.

A foot that lands flat on ground tilted under it touches down on one edge of
its sole, and eq. (14) turns it flat only as fast as its torque error over D
allows: under a lightly loaded landing foot that is a few degrees a second,
longer than the double support (5 degrees across: 0.4 s). The *edge search*
(:func:`edge_search_step`) reads the edge a landing foot first comes down on,
with its F/T sensor, as ground that is higher there, and turns that foot's
ground estimate towards it at a fixed rate until the centre of pressure
leaves that edge (the sole lies on the ground) or a time limit passes.

Gradients are ``(dz/dx, dz/dy)`` of the ground plane in a world frame with a
vertical z axis (m/m). All pure functions; state is passed in and returned.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from liptrack.maths.rotations import yaw_of

MIN_LOAD_SHARE = 0.3
"""A foot measures the ground only above this share of the body's weight."""
COP_MARGIN_M = 0.025
"""...and with its centre of pressure at least this far inside every sole edge, m."""
EDGE_MARGIN_M = 0.01
"""A foot whose centre of pressure is this close to an edge of its sole stands on that edge, m."""
SEARCH_MARGIN_M = COP_MARGIN_M
"""The edge search (:func:`edge_search_step`) reads a landing foot as standing
on an edge while its centre of pressure is this close to it, m: the
complement of :func:`flat_contact`'s margin, so that a loaded landing foot
either lies flat or stands on an edge. At :data:`EDGE_MARGIN_M` a light,
rising load's centre of pressure 1-2 cm inside the edge read as a flat
landing, or ended a search a tick after it began (docs/equations.md)."""
SWING_T_S = 0.1
"""Time constant of a swing foot's estimate moving to the support foot's, s."""
LANDING_FROM = 0.5
"""A swing foot's landing is read from this far through its swing on (the
force of a foot lifting off can dip under the touchdown force and come back)."""
MAX_GRADIENT = math.tan(math.radians(10.0))
"""Largest gradient kept (10 degrees)."""


@dataclass
class EdgeSearch:
    """One foot's edge search (:func:`edge_search_step`)."""

    airborne: bool = False
    """The foot has been off the ground since its last landing was read."""
    edge: tuple[int, int] = (0, 0)
    """The edge it landed on and still stands on: (+1 toe / -1 heel / 0,
    +1 left / -1 right / 0), in its sole frame; (0, 0): no search."""
    t: float = 0.0
    """Time since the landing was read, s."""


@dataclass
class GroundSlopeState:
    r: np.ndarray = field(default_factory=lambda: np.zeros(2))
    """Gradient of the ground under the right foot (measured world frame), m/m."""
    l: np.ndarray = field(default_factory=lambda: np.zeros(2))
    search_r: EdgeSearch = field(default_factory=EdgeSearch)
    search_l: EdgeSearch = field(default_factory=EdgeSearch)
    last_swing: str | None = None
    """The pattern's last swing foot ("r", "l"): in double support, the landing one."""


def gradient_of_normal(normal: np.ndarray) -> np.ndarray:
    """The gradient (dz/dx, dz/dy) of the plane with this normal (z component > 0)."""
    nz = max(float(normal[2]), 1e-6)
    return np.array([-float(normal[0]) / nz, -float(normal[1]) / nz])


def tilt_of_gradient(grad: np.ndarray) -> np.ndarray:
    """The smallest rotation (3x3) that turns the vertical into the normal of
    the plane with gradient ``grad``: applied on the left of a flat foot's
    rotation, it lays the sole on that plane."""
    gx, gy = float(grad[0]), float(grad[1])
    r = 1.0 / math.sqrt(gx * gx + gy * gy + 1.0)
    n0, n1, c = -gx * r, -gy * r, r  # the unit normal
    ax, ay = -n1, n0  # z x n = (-n_y, n_x, 0); |z x n| = sin, n_z = cos
    k = 1.0 / (1.0 + c)
    return np.array(
        [
            [1.0 - k * ay * ay, k * ax * ay, ay],
            [k * ax * ay, 1.0 - k * ax * ax, -ax],
            [-ay, ax, c],
        ]
    )


def rotate_gradient(grad: np.ndarray, yaw: float) -> np.ndarray:
    """A gradient expressed in a frame turned by ``yaw`` (rad) about the vertical."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([c * grad[0] - s * grad[1], s * grad[0] + c * grad[1]])


def flat_contact(fz: float, cop: np.ndarray | None, weight_n: float, sole_x: tuple, sole_y: tuple) -> bool:
    """Whether a foot lies flat on the ground: it carries at least
    :data:`MIN_LOAD_SHARE` of ``weight_n`` (N) with its centre of pressure
    ``cop`` (m, sole frame) :data:`COP_MARGIN_M` inside each edge of the sole
    rectangle ``sole_x`` x ``sole_y`` (m)."""
    if cop is None or fz < MIN_LOAD_SHARE * weight_n:
        return False
    m = COP_MARGIN_M
    return sole_x[0] + m < cop[0] < sole_x[1] - m and sole_y[0] + m < cop[1] < sole_y[1] - m


def on_edge(fz: float, cop: np.ndarray | None, min_n: float, sole_x: tuple, sole_y: tuple) -> bool:
    """Whether a foot in contact (``fz`` N above ``min_n``) stands on an edge of
    its sole rather than flat: its centre of pressure ``cop`` (m, sole frame)
    is within :data:`EDGE_MARGIN_M` of an edge of the sole rectangle ``sole_x``
    x ``sole_y`` (m), or beyond it."""
    return cop is not None and fz >= min_n and sole_edge(cop, sole_x, sole_y) != (0, 0)


def sole_edge(cop: np.ndarray, sole_x: tuple, sole_y: tuple, margin: float = EDGE_MARGIN_M) -> tuple[int, int]:
    """Which edges of the sole rectangle ``sole_x`` x ``sole_y`` (m) the centre
    of pressure ``cop`` (m, sole frame) lies within ``margin`` (m) of, or
    beyond: (+1 toe / -1 heel / 0, +1 left / -1 right / 0)."""
    ex = 1 if cop[0] >= sole_x[1] - margin else (-1 if cop[0] <= sole_x[0] + margin else 0)
    ey = 1 if cop[1] >= sole_y[1] - margin else (-1 if cop[1] <= sole_y[0] + margin else 0)
    return ex, ey


def edge_search_step(
    es: EdgeSearch,
    grad: np.ndarray,
    fz: float,
    cop: np.ndarray | None,
    rot_sole_to_world: np.ndarray,
    rate: float,
    t_max: float,
    latch_n: float,
    touch_n: float,
    sole_x: tuple,
    sole_y: tuple,
    dt: float,
    landing: bool = True,
) -> None:
    """One tick of a foot's edge search; updates ``es`` and ``grad`` (that
    foot's ground gradient, measured world frame) in place.

    ``fz``: the foot's vertical force, N; ``cop``: its centre of pressure (m,
    sole frame; None without contact); ``rot_sole_to_world``: the sole's
    rotation in the measured world frame (its yaw turns the edge into a
    gradient); ``rate``: how fast the estimate turns, rad/s (0: off);
    ``t_max``: longest search, s; ``latch_n``: the load at which a landing is
    read, N; ``touch_n``: below it the foot is in the air, N.

    A foot that has been in the air reads its landing, while the pattern
    lands it, once it carries ``latch_n`` (again after each bounce): the
    edges its centre of pressure is on then. While it stays on them (each
    axis on its own) and for at most ``t_max``, its ground is taken as rising
    towards them by ``rate`` rad/s, so the foot's reference turns the rest of
    its sole down onto the ground."""
    if rate <= 0.0:
        return
    if fz < touch_n:
        es.airborne, es.edge = True, (0, 0)
        return
    if es.airborne and fz >= latch_n and cop is not None:
        es.airborne, es.t = False, 0.0
        es.edge = sole_edge(cop, sole_x, sole_y, SEARCH_MARGIN_M) if landing else (0, 0)
    if es.edge == (0, 0) or cop is None:
        return
    es.t += dt
    cx, cy = sole_edge(cop, sole_x, sole_y, SEARCH_MARGIN_M)
    ex, ey = es.edge
    es.edge = ex, ey = (ex if cx == ex else 0), (ey if cy == ey else 0)
    if (ex == 0 and ey == 0) or es.t > t_max:
        es.edge = (0, 0)
        return
    grad += rotate_gradient(np.array([ex * rate * dt, ey * rate * dt]), yaw_of(rot_sole_to_world))
    _clamp(grad)


def _clamp(grad: np.ndarray) -> None:
    """Limit a gradient to :data:`MAX_GRADIENT`, in place."""
    norm = math.hypot(grad[0], grad[1])
    if norm > MAX_GRADIENT:
        grad *= MAX_GRADIENT / norm


def landing_window(st: GroundSlopeState, support: str, swing_progress: float | None) -> tuple[bool, bool]:
    """Whether the pattern lands the (right, left) foot now: the swing foot from
    :data:`LANDING_FROM` through its swing, and in double support the foot that
    swung last. Records the swing foot in ``st``."""
    if support in ("right", "left"):
        st.last_swing = "l" if support == "right" else "r"
        late = swing_progress is not None and swing_progress >= LANDING_FROM
        return (late and st.last_swing == "r", late and st.last_swing == "l")
    return (st.last_swing == "r", st.last_swing == "l")


def ground_slope_step(
    st: GroundSlopeState,
    support: str,
    normal_r: np.ndarray | None,
    normal_l: np.ndarray | None,
    t_s: float,
    dt: float,
) -> GroundSlopeState:
    """One tick (updates ``st`` in place and returns it).

    ``support``: the pattern's phase (``double``, ``right``, ``left``);
    ``normal_*``: the sole normal of a foot lying flat on the ground
    (:func:`flat_contact`), measured world frame, or None; ``t_s``: time
    constant of the estimate, s (0 keeps the ground flat).
    """
    if t_s <= 0.0:
        st.r[:] = 0.0
        st.l[:] = 0.0
        return st
    k = min(1.0, dt / t_s)
    for g, n in ((st.r, normal_r), (st.l, normal_l)):
        if n is not None:
            g += k * (gradient_of_normal(n) - g)
    if support in ("right", "left"):
        sw = st.l if support == "right" else st.r
        sw_n = normal_l if support == "right" else normal_r
        sup = st.r if support == "right" else st.l
        if sw_n is None:  # in the air: expect the support foot's ground
            sw += min(1.0, dt / SWING_T_S) * (sup - sw)
    _clamp(st.r)
    _clamp(st.l)
    return st
