"""The controller's parameters as an interface: every gain, time constant and
threshold of the stabilizer, with its type, unit and range.

These frozen dataclasses are what ``[controller.gains]``, ``[controller.thresholds]``
and ``[controller.landing]`` of ``config/liptrack.toml`` load into, and
:data:`SPECS` is the flat table of names the params queryable
(``liptrack/<robot>/ctrl/params``) and the dashboard speak. Range and type
checks live here (:func:`validate_ranges`); the rule that needs the paper's
maths (the closed loop of eq. 27 strictly stable) is the controller's
(:func:`controller.params.validate_set`). Pure: no I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any, Literal

Pole = float | Literal["omega"]
"""A closed-loop pole of eq. (27), 1/s, or ``"omega"``: -omega_c = -sqrt(g / z_c),
which follows z_c."""


@dataclass(frozen=True)
class Gains:
    """Every gain and time constant of the stabilizer (SI units)."""

    poles: tuple[Pole, Pole, Pole] = (-13.0, -3.0, "omega")
    """Closed-loop poles of eq. (27), 1/s (the paper: -13, -3, -omega_c);
    ``"omega"`` stands for -omega_c and follows z_c."""
    K: tuple[float, float, float] | None = None
    """State feedback of eq. (26) set directly; None = placed from ``poles``."""
    t_p: float = 0.05
    """ZMP delay T_p of eq. (22), s."""
    z_c: float = 0.87
    """CoM height of eq. (23), m."""
    k_c: float = 5.0
    """Chest posture gain k_C, 1/s (eqs. 1-2)."""
    t_c: float = 2.0
    """Chest posture time constant T_C, s."""
    foot_d_r_roll: float = 120.0
    """Right foot torque damping D about the sole's x axis, N m / (rad/s) (eq. 16)."""
    foot_d_r_pitch: float = 120.0
    """Right foot torque damping D about the sole's y axis, N m / (rad/s) (eq. 17)."""
    foot_d_l_roll: float = 120.0
    foot_d_l_pitch: float = 120.0
    foot_t_r_roll: float = 0.5
    """Right foot roll time constant T back to neutral, s (eq. 14)."""
    foot_t_r_pitch: float = 0.5
    foot_t_l_roll: float = 0.5
    foot_t_l_pitch: float = 0.5
    foot_t_standing: float = 5.0
    """Time constant T of eq. (14) for a foot on the ground while the pattern
    stands still, s (liptrack's addition). Standing, a short T leaks the torque
    control (the realised ZMP falls short of p^d*: half of it at 0.5 s, Fig. 9);
    walking, the feet's T above is kept, as a long one lets the damping outputs
    drift over the steps (with 5 s, 5 of 30 seeded 10-step walks fell)."""
    foot_d_edge: float = 0.0
    """Damping D of eq. (14) for a foot on the ground, while walking, that does
    not lie flat on it (its centre of pressure near an edge), N m s/rad; 0: the
    feet's own D (liptrack's option, docs/equations.md)."""
    foot_t_contact: float = 0.0
    """Time constant T of eq. (14) for a foot on the ground while walking, s;
    0: the feet's own T above (liptrack's option). The paper's T "retrieves the
    neutral point when the foot is in the air at swing phase"; a long T on the
    ground lets a support foot keep the tilt that fits a slope (docs/equations.md)."""
    foot_p_double: float = 2.5e-4
    """Proportional gain of the foot torque control in double support, rad per
    N m (liptrack's addition to eq. 14; 0: eq. 14 alone). Each foot's tilt of
    eq. (15) is eq. (14)'s output plus this times its torque error; with two
    feet on the ground the body is held, so a tilt turns into torque through
    the ankle's stiffness at once. 2.5e-4 (about 0.43 / K, K = 1714 N m/rad
    the ankle servo and sole bush in series) was chosen on tuning seeds 0-4
    (docs/equations.md)."""
    foot_notch_hz: float = 5.5
    """Centre frequency of a notch on the measured foot torques that eq. (14)
    feeds back, Hz; 0: off (liptrack's addition,
    controller/posture_force/notch.py). The torque reference and every other
    use of the torques (the measured ZMP, the edge tests) are not filtered."""
    foot_notch_q: float = 1.0
    """Quality factor of that notch: its centre frequency over its -3 dB width."""
    tilt_window_s: float = 1.2
    """Length of the attitude filter's walking-time window on the
    accelerometer, s; 0: off (liptrack's addition,
    controller/estimation/tilt_window.py): the window's mean specific force,
    less the pelvis' change of velocity over it from the encoders, is "up"."""
    com_dist_std: float = 20.0
    """Random-walk rate of the CoM estimator's third state, the acceleration
    the pendulum does not explain (a push), m/s^2 per sqrt(s); 0: off, the
    two-state filter (liptrack's addition, controller/estimation/com_estimator.py).
    On by default since 2026-12-22: 20 with ``com_imu_std`` 2 (chosen on push
    seeds 200-201), in double support only (``com_imu_phase``), takes more of
    the pushes while walking on tuning and report seeds and walks the same
    grounds (docs/equations.md, "On by default")."""
    com_imu_std: float = 2.0
    """Noise the CoM estimator gives the pelvis accelerometer, read as the
    CoM's acceleration, m/s^2; 0: not used. Only with ``com_dist_std > 0``."""
    com_imu_phase: str = "double"
    """Where that third state and the accelerometer act: "double", in the
    pattern's double support only (in single support the two-state filter,
    d dropped: the swing leg moves the pelvis against the CoM, and a support
    foot rocking on an edge makes a quicker estimate cost late pushes);
    "all": always (docs/equations.md, "The CoM estimate under a push")."""
    early_support_n: float = 200.0
    """A swing foot that comes down early (in the second half of its swing)
    and carries more than this vertical force joins the support polygon until
    the pattern's double support: p^d* may use it, eq. (9) loads it, and the
    landing adaptation rests it at that load, N; 0: off (liptrack's addition,
    docs/equations.md, "The CoM estimate under a push"). On by default since
    2026-12-21 (night): chosen on push tuning seeds 200-201 and the flat walk
    on 200-205; 60 and 100 N cost the flat walk tracking."""
    vert_d: float = 5000.0
    """Vertical force damping D_v, N / (m/s): the total vertical foot force's
    error from the weight moves the commanded pelvis height (liptrack's
    addition, controller/posture_force/vertical_force.py); 0: off. 5000
    (chosen on push tuning seeds 200-201 against 2000; docs/equations.md,
    "On by default")."""
    vert_t: float = 0.3
    """Vertical force damping's time constant T_v, s."""
    force_d: float = 30000.0
    """Force difference damping D, N / (m/s) (eq. 18)."""
    force_t: float = 0.3
    """Force difference time constant T, s."""
    com_follow: float = 0.0
    """Share of the estimated CoM deviation from the pattern (x - x^d) that the
    commanded pelvis follows (liptrack's addition, 0 = the paper). With 1 the
    position servos no longer pull the body back to the pattern, so the CoM
    "moves freely because of the foot torque control" as Section IV-B assumes:
    standing, the realised ZMP then follows eq. (22) with the commanded k_d
    (see docs/equations.md). Off by default: walking, it raised the ZMP error."""
    torque_split: str = "printed"
    """Eqs. (10)-(13) as printed (``printed``), or ``cop``: each foot's CoP target
    at its closest point to the ZMP (2 cm inside), both shifted so the feet's
    wrenches put the ZMP at p^d*, each kept inside its own sole."""
    force_method: Literal["pelvis_roll", "ankle_height"] = "pelvis_roll"
    """How z_ctrl of eq. (18) is realised: the pelvis roll of eq. (21) (Fig. 7b,
    the paper's choice) or the ankle heights of eqs. (19)-(20) (Fig. 7a)."""
    distribute_measured: bool = True
    """Eq. (9) with the measured vertical foot forces (True) or with the targets of
    eqs. (4)-(5) (False, as printed)."""
    stabilizer: bool = True
    """False: play the pattern open loop."""
    law: str = "tracking"
    """CoM/ZMP law: ``tracking`` (eq. 26) or ``step_response`` (eq. 24, Fig. 9)."""
    k_p: float = -2.67
    """Eq. (24) position gain (Fig. 9: -2.67)."""
    k_d: float = -0.34
    """Eq. (24) velocity gain, s (Fig. 9: -0.34)."""
    p_aux_x: float = 0.0
    """Eq. (24) auxiliary ZMP input along the ground frame's x, m."""
    p_aux_y: float = 0.0


@dataclass(frozen=True)
class Thresholds:
    tilt_rad: float = 0.5
    """Fallen if the pelvis tilts more than this from vertical."""
    capture_point_m: float = 0.12
    """Fallen if the capture point is this far outside the support polygon."""
    contact_n: float = 25.0
    """Vertical force of a foot in contact, N."""


@dataclass(frozen=True)
class LandingParams:
    enabled: bool = True
    touch_n: float = 40.0
    """Vertical force that counts as touchdown, N."""
    search_speed: float = 0.05
    """Downward search speed of a late foot, m/s."""
    max_offset_m: float = 0.05
    """Largest ground height difference between the feet (a step up or down), m.
    The ground under the robot as a whole is not limited (a long slope)."""
    anchor_t: float = 0.15
    """Time constant of the anchor moving between feet, s."""
    rest_n: float = 20.0
    """Vertical force an early-landed foot is regulated to until double support, N."""
    damping: float = 3000.0
    """Damping D of that force law, N / (m/s)."""
    slope_t: float = 0.3
    """Time constant of the ground-inclination estimate under each foot, s
    (0: the ground is taken as level, as the paper's pattern assumes; see
    controller/estimation/ground_slope.py and docs/equations.md)."""
    edge_search_rate: float = 0.3
    """The edge search (liptrack's addition, controller/estimation/ground_slope.py):
    how fast a landing foot that came down on an edge of its sole turns its
    ground estimate towards that edge, rad/s (0: off; off too with ``slope_t`` 0)."""
    edge_search_s: float = 0.3
    """Longest edge search after a landing, s."""
    edge_search_n: float = 50.0
    """A landing is read once the foot carries this vertical force, N."""


@dataclass(frozen=True)
class Spec:
    kind: str  # "float", "bool", "vec3", "poles" (a vec3 that may hold "omega"), "choice"
    lo: float = -math.inf
    hi: float = math.inf
    unit: str = ""
    doc: str = ""
    group: str = "gains"  # which dataclass holds it: gains, thresholds, landing
    field: str = ""  # field name there (default: the parameter name)
    choices: tuple[str, ...] = ()


SPECS: dict[str, Spec] = {
    "poles": Spec("poles", -200.0, -0.05, "1/s", 'closed-loop poles of eq. (27); "omega" = -omega_c, following z_c'),
    "K": Spec("vec3", -100.0, 100.0, "m/m, m/(m/s), m/m", "state feedback of eq. (26); null = from the poles"),
    "t_p": Spec("float", 0.005, 0.5, "s", "ZMP delay T_p, eq. (22)"),
    "z_c": Spec("float", 0.5, 1.2, "m", "CoM height z_c, eq. (23)"),
    "k_c": Spec("float", 0.0, 50.0, "1/s", "chest posture gain k_C, eqs. (1)-(2)"),
    "t_c": Spec("float", 0.05, 100.0, "s", "chest posture time constant T_C, eqs. (1)-(2)"),
    "foot_d_r_roll": Spec("float", 10.0, 1e5, "N m s/rad", "right foot damping D, roll (eq. 16)"),
    "foot_d_r_pitch": Spec("float", 10.0, 1e5, "N m s/rad", "right foot damping D, pitch (eq. 17)"),
    "foot_d_l_roll": Spec("float", 10.0, 1e5, "N m s/rad", "left foot damping D, roll (eq. 16)"),
    "foot_d_l_pitch": Spec("float", 10.0, 1e5, "N m s/rad", "left foot damping D, pitch (eq. 17)"),
    "foot_t_r_roll": Spec("float", 0.01, 100.0, "s", "right foot time constant T, roll (eq. 14)"),
    "foot_t_r_pitch": Spec("float", 0.01, 100.0, "s", "right foot time constant T, pitch (eq. 14)"),
    "foot_t_l_roll": Spec("float", 0.01, 100.0, "s", "left foot time constant T, roll (eq. 14)"),
    "foot_t_l_pitch": Spec("float", 0.01, 100.0, "s", "left foot time constant T, pitch (eq. 14)"),
    "foot_t_standing": Spec(
        "float", 0.05, 1000.0, "s", "time constant T of a foot on the ground while the pattern stands still (eq. 14)"
    ),
    "foot_d_edge": Spec(
        "float",
        0.0,
        1e5,
        "N m s/rad",
        "foot damping D while a walking foot is on an edge (eq. 14; 0: the feet's own D)",
    ),
    "foot_t_contact": Spec(
        "float", 0.0, 1000.0, "s", "time constant T of a foot on the ground while walking (eq. 14; 0: the feet's own T)"
    ),
    "foot_p_double": Spec(
        "float",
        0.0,
        0.002,
        "rad/(N m)",
        "proportional gain of the foot torque control in double support (added to eq. 14; 0: eq. 14 alone)",
    ),
    "foot_notch_hz": Spec("float", 0.0, 90.0, "Hz", "notch on the measured foot torques eq. (14) feeds back (0: off)"),
    "foot_notch_q": Spec("float", 0.1, 20.0, "", "quality factor of that notch (centre over -3 dB width)"),
    "tilt_window_s": Spec(
        "float", 0.0, 10.0, "s", "attitude filter's walking-time window on the accelerometer (0: off)"
    ),
    "com_dist_std": Spec(
        "float", 0.0, 1000.0, "m/s^2/sqrt(s)", "CoM estimator: random walk of the unexplained acceleration (0: off)"
    ),
    "com_imu_std": Spec(
        "float", 0.0, 100.0, "m/s^2", "CoM estimator: accelerometer noise (0: not used; needs com_dist_std > 0)"
    ),
    "com_imu_phase": Spec(
        "choice",
        doc="CoM estimator: third state and accelerometer in double support only, or always",
        choices=("double", "all"),
    ),
    "early_support_n": Spec(
        "float", 0.0, 2000.0, "N", "an early-landed swing foot carrying this joins the support (0: off)"
    ),
    "vert_d": Spec(
        "float", 0.0, 1e7, "N s/m", "vertical force damping D_v: total foot force to pelvis height (0: off)"
    ),
    "vert_t": Spec("float", 0.01, 100.0, "s", "vertical force damping time constant T_v"),
    "force_d": Spec("float", 500.0, 1e7, "N s/m", "force difference damping D, eq. (18)"),
    "force_t": Spec("float", 0.01, 100.0, "s", "force difference time constant T, eq. (18)"),
    "com_follow": Spec("float", 0.0, 1.0, "", "share of the CoM deviation the commanded pelvis follows (0: paper)"),
    "torque_split": Spec(
        "choice", doc="eqs. (10)-(13) as printed, or per-foot CoP targets inside each sole", choices=("printed", "cop")
    ),
    "stabilizer": Spec("bool", doc="stabilizer on (false: the pattern is played open loop)"),
    "distribute_measured": Spec("bool", doc="eq. (9) with the measured foot forces (false: with the targets)"),
    "force_method": Spec(
        "choice",
        doc="z_ctrl by pelvis roll (eq. 21, the paper's) or by ankle heights (eqs. 19-20)",
        choices=("pelvis_roll", "ankle_height"),
    ),
    "law": Spec(
        "choice", doc="CoM/ZMP law: eq. (26) tracking or eq. (24) step response", choices=("tracking", "step_response")
    ),
    "k_p": Spec("float", -20.0, 20.0, "", "eq. (24) position gain (Fig. 9: -2.67)"),
    "k_d": Spec("float", -5.0, 5.0, "s", "eq. (24) velocity gain (Fig. 9: -0.34)"),
    "p_aux_x": Spec("float", -0.05, 0.05, "m", "eq. (24) auxiliary ZMP step, x"),
    "p_aux_y": Spec("float", -0.05, 0.05, "m", "eq. (24) auxiliary ZMP step, y"),
    "tilt_rad": Spec("float", 0.05, 1.5, "rad", "fallen above this pelvis tilt", "thresholds"),
    "capture_point_m": Spec("float", 0.0, 1.0, "m", "fallen when the capture point is this far outside", "thresholds"),
    "landing": Spec("bool", doc="landing and ground-height adaptation", group="landing", field="enabled"),
    "slope_t": Spec(
        "float", 0.0, 10.0, "s", "ground-inclination estimate's time constant (0: level ground)", group="landing"
    ),
    "edge_search_rate": Spec(
        "float",
        0.0,
        2.0,
        "rad/s",
        "a landing foot on an edge turns its ground estimate towards it (0: off)",
        group="landing",
    ),
}


class ParamError(ValueError):
    """A parameter set that is rejected; the message is the reason."""


@dataclass(frozen=True)
class ParamSet:
    gains: Gains
    thresholds: Thresholds
    landing: LandingParams


def _holder(ps: ParamSet, group: str) -> Any:
    return {"gains": ps.gains, "thresholds": ps.thresholds, "landing": ps.landing}[group]


def get_params(ps: ParamSet) -> dict[str, Any]:
    """All parameters as JSON-ready values."""
    out: dict[str, Any] = {}
    for name, spec in SPECS.items():
        v = getattr(_holder(ps, spec.group), spec.field or name)
        out[name] = list(v) if isinstance(v, tuple) else v
    return out


def describe() -> dict[str, Any]:
    """Types, ranges and units of every parameter (for UIs)."""
    return {
        n: {
            "kind": s.kind,
            "min": s.lo if math.isfinite(s.lo) else None,
            "max": s.hi if math.isfinite(s.hi) else None,
            "unit": s.unit,
            "doc": s.doc,
            "choices": list(s.choices) or None,
        }
        for n, s in SPECS.items()
    }


def _num(name: str, v: Any, spec: Spec) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise ParamError(f"{name}: expected a number, got {type(v).__name__} {v!r}")
    x = float(v)
    if not math.isfinite(x):
        raise ParamError(f"{name}: must be finite, got {v!r}")
    if not spec.lo <= x <= spec.hi:
        raise ParamError(f"{name}: {x:g} is out of range [{spec.lo:g}, {spec.hi:g}] {spec.unit}".rstrip())
    return x


def validate_ranges(current: ParamSet, request: Any) -> ParamSet:
    """The parameter set after applying ``request`` (dict name -> value), checked
    for names, types, finiteness and ranges only; raises :class:`ParamError`.

    The controller adds the closed-loop stability rule
    (:func:`controller.params.validate_set`)."""
    if not isinstance(request, dict):
        raise ParamError(f"a set must be a JSON object of name -> value, got {type(request).__name__}")
    if not request:
        raise ParamError("empty set")
    unknown = [k for k in request if k not in SPECS]
    if unknown:
        raise ParamError(f"unknown parameter(s): {', '.join(map(str, unknown))}")
    changes: dict[str, dict[str, Any]] = {"gains": {}, "thresholds": {}, "landing": {}}
    for name, v in request.items():
        spec = SPECS[name]
        if spec.kind == "bool":
            if not isinstance(v, bool):
                raise ParamError(f"{name}: expected true or false, got {v!r}")
            val: Any = v
        elif spec.kind == "choice":
            if v not in spec.choices:
                raise ParamError(f"{name}: must be one of {list(spec.choices)}, got {v!r}")
            val = v
        elif spec.kind in ("vec3", "poles"):
            if v is None and name == "K":
                val = None
            else:
                if not isinstance(v, list | tuple) or len(v) != 3:
                    raise ParamError(f"{name}: expected a list of 3 numbers, got {v!r}")
                val = tuple(
                    x if (spec.kind == "poles" and x == "omega") else _num(f"{name}[{i}]", x, spec)
                    for i, x in enumerate(v)
                )
        else:
            val = _num(name, v, spec)
        changes[spec.group][spec.field or name] = val
    g = changes["gains"]
    if "poles" in g and "K" not in g:
        g["K"] = None  # new poles: K follows them
    new = ParamSet(
        replace(current.gains, **g),
        replace(current.thresholds, **changes["thresholds"]),
        replace(current.landing, **changes["landing"]),
    )
    return new


assert set(f.name for f in fields(Gains)) >= {s.field or n for n, s in SPECS.items() if s.group == "gains"}
