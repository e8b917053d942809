"""The controller's parameters: one flat table of names, types, units and ranges.

Every gain, time constant and threshold of the stabilizer is a parameter. A
*set* (a dict name -> value) is validated whole: names known, types right,
numbers finite and within range, and the LIPM tracking closed loop strictly
stable; it is then applied whole (at a tick boundary) or rejected whole with a
reason. Pure: no I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any

from .gains import Gains, Thresholds
from .landing import LandingParams
from .tracking import GainError, check_gains, closed_loop_poles, parse_poles, tracking_gains


@dataclass(frozen=True)
class Spec:
    kind: str  # "float", "bool", "vec3", "choice"
    lo: float = -math.inf
    hi: float = math.inf
    unit: str = ""
    doc: str = ""
    group: str = "gains"  # which dataclass holds it: gains, thresholds, landing
    field: str = ""  # field name there (default: the parameter name)
    choices: tuple[str, ...] = ()


SPECS: dict[str, Spec] = {
    "poles": Spec("vec3", -200.0, -0.05, "1/s", "closed-loop poles of eq. (27); complex not supported here"),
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
    "force_d": Spec("float", 500.0, 1e7, "N s/m", "force difference damping D, eq. (18)"),
    "force_t": Spec("float", 0.01, 100.0, "s", "force difference time constant T, eq. (18)"),
    "stabilizer": Spec("bool", doc="stabilizer on (false: the pattern is played open loop)"),
    "distribute_measured": Spec("bool", doc="eq. (9) with the measured foot forces (false: with the targets)"),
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


def validate_set(current: ParamSet, request: Any) -> ParamSet:
    """The parameter set after applying ``request`` (dict name -> value), or ParamError."""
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
        elif spec.kind == "vec3":
            if v is None and name == "K":
                val = None
            else:
                if not isinstance(v, list | tuple) or len(v) != 3:
                    raise ParamError(f"{name}: expected a list of 3 numbers, got {v!r}")
                val = tuple(_num(f"{name}[{i}]", x, spec) for i, x in enumerate(v))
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
    ng = new.gains
    try:
        if ng.K is not None:
            check_gains(ng.K, ng.z_c, ng.t_p)
        else:
            tracking_gains(ng.z_c, ng.t_p, parse_poles(list(ng.poles), ng.z_c))
    except GainError as e:
        raise ParamError(str(e)) from None
    return new


def implied(ps: ParamSet) -> dict[str, Any]:
    """K in force and the closed-loop poles it gives (eq. 27)."""
    g = ps.gains
    K = list(g.K) if g.K is not None else tracking_gains(g.z_c, g.t_p, parse_poles(list(g.poles), g.z_c)).tolist()
    cl = closed_loop_poles(K, g.z_c, g.t_p)
    return {
        "K": [float(k) for k in K],
        "closed_loop_poles": [float(p.real) if abs(p.imag) < 1e-9 else [float(p.real), float(p.imag)] for p in cl],
    }


assert set(f.name for f in fields(Gains)) >= {s.field or n for n, s in SPECS.items() if s.group == "gains"}
