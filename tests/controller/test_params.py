"""The parameter service's validation (issues 5, 10): whole sets applied or rejected whole."""

import math

import pytest

from controller.params import implied, validate_set
from liptrack.params import SPECS, Gains, LandingParams, ParamError, ParamSet, Thresholds, describe, get_params

PS = ParamSet(Gains(), Thresholds(), LandingParams())


def test_get_lists_every_parameter_as_json_values():
    p = get_params(PS)
    assert set(p) == set(SPECS)
    assert p["poles"] == [-13.0, -3.0, "omega"] and p["K"] is None and p["stabilizer"] is True
    d = describe()
    assert d["k_c"]["unit"] == "1/s" and d["k_c"]["min"] == 0.0


def test_valid_set_applies_whole():
    new = validate_set(PS, {"k_c": 3.0, "foot_d_r_pitch": 200.0, "tilt_rad": 0.6, "landing": False})
    assert new.gains.k_c == 3.0 and new.gains.foot_d_r_pitch == 200.0
    assert new.thresholds.tilt_rad == 0.6 and new.landing.enabled is False
    assert PS.gains.k_c == Gains().k_c  # the old set is untouched


def test_poles_and_K():
    new = validate_set(PS, {"poles": [-10.0, -4.0, -3.0]})
    K = implied(new)["K"]
    assert sorted(implied(new)["closed_loop_poles"]) == pytest.approx([-10.0, -4.0, -3.0])
    withK = validate_set(new, {"K": K})
    assert withK.gains.K == tuple(K)
    back = validate_set(withK, {"poles": [-13.0, -3.0, -3.357955]})
    assert back.gains.K is None  # new poles: K follows them


def test_omega_pole_follows_z_c():
    """ "omega" stands for -sqrt(g / z_c): the placed poles follow z_c."""
    new = validate_set(PS, {"poles": [-13.0, -3.0, "omega"], "z_c": 0.8})
    assert new.gains.poles == (-13.0, -3.0, "omega")
    cl = sorted(implied(new)["closed_loop_poles"])
    assert cl == pytest.approx(sorted([-13.0, -3.0, -math.sqrt(9.81 / 0.8)]))
    assert implied(new)["K"] != implied(PS)["K"]


@pytest.mark.parametrize(
    "req, reason",
    [
        ({"k_c": "fast"}, "expected a number"),
        ({"k_c": math.nan}, "finite"),
        ({"k_c": math.inf}, "finite"),
        ({"k_c": -1.0}, "out of range"),
        ({"k_c": True}, "expected a number"),
        ({"stabilizer": 1}, "true or false"),
        ({"warp_drive": 1.0}, "unknown parameter"),
        ({"poles": [-1.0, -2.0]}, "3 numbers"),
        ({"poles": [-1.0, -2.0, 0.5]}, "out of range"),
        ({"poles": [-1.0, -2.0, "omegaa"]}, "expected a number"),
        ({"K": [0.0, 0.0, 0.0]}, "unstable"),
        ({"law": "magic"}, "one of"),
        ({}, "empty"),
        ([1, 2], "JSON object"),
        ({"k_c": 3.0, "t_c": -5.0}, "t_c"),  # partial failure: nothing applied
    ],
)
def test_bad_sets_rejected_with_reason(req, reason):
    with pytest.raises(ParamError) as e:
        validate_set(PS, req)
    assert reason in str(e.value)


def test_rejected_set_changes_nothing():
    with pytest.raises(ParamError, match="force_t"):
        validate_set(PS, {"k_c": 9.0, "force_t": 0.0})
    assert get_params(PS)["k_c"] == Gains().k_c
