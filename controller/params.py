"""The controller's rules for its parameters, on top of the shared table.

:mod:`liptrack.params` defines every parameter (names, types, units, ranges);
here a *set* (a dict name -> value) is validated whole: names known, types
right, numbers finite and within range, and the LIPM tracking closed loop of
eq. (27) strictly stable. It is then applied whole (at a tick boundary) or
rejected whole with a reason. Pure: no I/O.
"""

from __future__ import annotations

from typing import Any

from controller.com_zmp.tracking import GainError, check_gains, closed_loop_poles, parse_poles, tracking_gains
from liptrack.config import ConfigError, ControllerConfig
from liptrack.params import ParamError, ParamSet, get_params, validate_ranges


def validate_set(current: ParamSet, request: Any) -> ParamSet:
    """The parameter set after applying ``request`` (dict name -> value), or ParamError."""
    new = validate_ranges(current, request)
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


def check_config(c: ControllerConfig) -> None:
    """The configured gains pass :func:`validate_set` (raises ConfigError naming them)."""
    ps = ParamSet(c.gains, c.thresholds, c.landing)
    try:
        validate_set(ps, get_params(ps))
    except ParamError as e:
        raise ConfigError(f"controller.gains: {e}") from None
