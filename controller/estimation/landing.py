"""Landing and ground-height adaptation (liptrack's addition to the paper).

The paper's pattern assumes flat ground; its foot force/torque control copes
with small unevenness. A position-controlled foot that meets the floor a few
millimetres early (servo lag, compliance) or late (a dip, a slope) hits it
hard or misses it. This module keeps, per foot, the height of the ground
under it relative to the pattern's flat ground, from the ankle force sensors
and forward kinematics only:

* a swing foot aims, over the first half of its swing, at the support foot's
  ground plus the rise expected from the ground's slope (``rise``);
* a swing foot that touches down early (vertical force above ``touch_n`` in
  the second half of its swing) stops pressing: until double support its
  height follows the damping law of eq. (14) on its vertical force, with a
  small target ``rest_n``, so it rests on the floor instead of pushing the
  body off it; in double support that offset returns to neutral with
  ``anchor_t`` while the force difference control (eq. 18) takes over;
* a swing foot that has not touched down by the pattern's landing time keeps
  searching downwards at ``search_speed`` down to ``max_offset_m``;
* at touchdown the ground height under it is measured by kinematics relative
  to the support foot, and measured again at the end of the double support
  (loads swapped); the mean of the two cancels the soles' compression, which
  would otherwise add a few millimetres per step;
* the pattern is anchored on the support foot's ground (Section IV-A's
  "keeping track of the ground frame"): pelvis and feet are raised by the
  anchor, which moves smoothly (time constant ``anchor_t``) between feet.

All heights in m, in the pattern's vertical direction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from liptrack.maths.ramps import smoothstep
from liptrack.params import LandingParams


@dataclass
class FootLanding:
    ground: float = 0.0
    """Height of the ground under this foot, m (pattern frame)."""
    touched: bool = True
    """In contact since its last touchdown (True at start: standing)."""
    lift: float = 0.0
    """Height added to a foot that landed early, m (eq. 14 on its force)."""
    td_delta: float | None = None
    """Its height above the other sole by kinematics at touchdown, m (None once used)."""
    lift_off: float | None = None
    """Its height offset when its swing began, m (None on the ground)."""


@dataclass
class LandingState:
    r: FootLanding = field(default_factory=FootLanding)
    l: FootLanding = field(default_factory=FootLanding)
    anchor: float = 0.0
    prev_support: str = "double"
    early: int = 0
    late: int = 0


@dataclass(frozen=True)
class LandingOut:
    dz_r: float
    """Offset added to the right sole's commanded height, m."""
    dz_l: float
    dz_body: float
    """Offset added to the pelvis (and CoM) height, m."""


def landing_step(
    st: LandingState,
    support: str,
    swing_progress: float | None,
    fz_r: float,
    fz_l: float,
    z_fk_r: float,
    z_fk_l: float,
    params: LandingParams,
    dt: float,
    rise: float | None = None,
    rest_n: float | None = None,
) -> LandingOut:
    """One tick.

    ``support``: the pattern's phase (``double``, ``right``, ``left``);
    ``swing_progress``: 0..1 through the current swing (None in double
    support); ``fz_*``: measured vertical sole forces, N; ``z_fk_*``: sole
    heights by kinematics in a common frame (only their difference is used);
    ``rise``: the expected height of the swing foot's landing ground above the
    support foot's, m (see :mod:`controller.estimation.ground_slope`): the
    swing foot's height offset moves from where it lifted off to that ground
    over the first 45 % of the swing. None: it aims at the support foot's
    ground from lift-off (the ground taken as level). ``rest_n``: the vertical
    force (N) an early-landed swing foot is regulated to, when the stabilizer
    takes it as a support (at least ``params.rest_n``); None: ``params.rest_n``.
    """
    if not params.enabled:
        return LandingOut(0.0, 0.0, 0.0)
    feet = {"right": st.r, "left": st.l}
    fz = {"right": fz_r, "left": fz_l}
    zfk = {"right": z_fk_r, "left": z_fk_l}
    relax = 1.0 - math.exp(-dt / params.anchor_t)
    if support in ("right", "left"):
        sup = support
        sw = "left" if sup == "right" else "right"
        f_sup, f_sw = feet[sup], feet[sw]
        if st.prev_support == "double" and f_sup.td_delta is not None:
            # End of double support: the new support foot now carries the load and
            # the old one almost none, the opposite of touchdown. The soles'
            # compression biases the two measurements by opposite amounts: average.
            d2 = _clip(zfk[sup] - zfk[sw], params.max_offset_m)
            f_sup.ground = f_sw.ground + 0.5 * (f_sup.td_delta + d2)
            f_sup.td_delta = None
        f_sup.touched = True
        f_sup.lift_off = None
        f_sup.lift += relax * (0.0 - f_sup.lift)
        target_anchor = f_sup.ground
        if swing_progress is not None and swing_progress < 0.5:
            # lift-off and rise: aim at the support foot's ground (plus the rise expected)
            if f_sw.lift_off is None:
                f_sw.lift_off = f_sw.ground + f_sw.lift
            f_sw.touched = False
            f_sw.td_delta = None
            f_sw.lift = 0.0
            if rise is None:
                f_sw.ground = f_sup.ground
            else:
                s = smoothstep(swing_progress / 0.45)  # there before the half-way tick
                f_sw.ground = f_sw.lift_off + s * (f_sup.ground + _clip(rise, params.max_offset_m) - f_sw.lift_off)
        elif not f_sw.touched and fz[sw] > params.touch_n:
            # early touchdown: measure the ground there
            f_sw.touched = True
            f_sw.td_delta = _clip(zfk[sw] - zfk[sup], params.max_offset_m)
            f_sw.ground = f_sup.ground + f_sw.td_delta
            st.early += 1
        if f_sw.touched and swing_progress is not None and swing_progress >= 0.5:
            # rest on the floor: eq. (14) on the vertical force, target rest_n
            target = params.rest_n if rest_n is None else max(rest_n, params.rest_n)
            f_sw.lift += (fz[sw] - target) / params.damping * dt
            f_sw.lift = min(max(f_sw.lift, 0.0), params.max_offset_m)
    else:
        target_anchor = 0.5 * (st.r.ground + st.l.ground)
        for side, f in feet.items():
            other_side = "left" if side == "right" else "right"
            other = feet[other_side]
            f.lift_off = None
            f.lift += relax * (0.0 - f.lift)
            if f.touched:
                continue
            if fz[side] > params.touch_n:
                f.touched = True
                f.td_delta = _clip(zfk[side] - zfk[other_side], params.max_offset_m)
                f.ground = other.ground + f.td_delta
            elif f.ground > other.ground - params.max_offset_m:
                if f.ground == other.ground:
                    st.late += 1
                f.ground -= params.search_speed * dt  # late: keep going down
    st.prev_support = support
    st.anchor += relax * (target_anchor - st.anchor)
    return LandingOut(st.r.ground + st.r.lift, st.l.ground + st.l.lift, st.anchor)


def _clip(x: float, lim: float) -> float:
    return max(-lim, min(lim, x))
