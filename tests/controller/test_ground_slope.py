"""The ground-inclination estimate (controller/estimation/ground_slope.py) and
the landing's expected rise (controller/estimation/landing.py): pure numpy."""

import math

import numpy as np
import pytest

from controller.estimation.ground_slope import (
    EdgeSearch,
    GroundSlopeState,
    edge_search_step,
    flat_contact,
    gradient_of_normal,
    ground_slope_step,
    landing_window,
    rotate_gradient,
    sole_edge,
    tilt_of_gradient,
)
from controller.estimation.landing import LandingState, landing_step
from liptrack.maths.rotations import rot_z, rpy
from liptrack.params import LandingParams

DT = 0.005
SOLE_X = (-0.09, 0.13)
SOLE_Y = (-0.055, 0.055)
WEIGHT = 420.0


@pytest.mark.parametrize("grad", [(0.0875, 0.0), (0.0, -0.0875), (0.05, 0.03), (-0.1, 0.02)])
def test_tilt_lays_a_flat_sole_on_the_plane(grad):
    g = np.array(grad)
    R = tilt_of_gradient(g)
    assert np.allclose(R @ R.T, np.eye(3), atol=1e-12) and np.linalg.det(R) == pytest.approx(1.0)
    # the tilted sole's x and y axes lie in the plane z = gx x + gy y
    for axis in (R[:, 0], R[:, 1]):
        assert axis[2] == pytest.approx(g[0] * axis[0] + g[1] * axis[1], abs=1e-12)
    assert np.allclose(gradient_of_normal(R[:, 2]), g, atol=1e-12)
    # the smallest such rotation: it does not turn the sole about the vertical
    assert abs(math.atan2(R[1, 0] - R[0, 1], R[0, 0] + R[1, 1])) < 1e-3


def test_a_foot_pitched_toe_up_measures_an_uphill_gradient():
    # a sole pitched by -5 deg about y (toe up) lies on ground rising along +x
    n = rpy(0.0, -math.radians(5.0), 0.0)[:, 2]
    assert gradient_of_normal(n) == pytest.approx([math.tan(math.radians(5.0)), 0.0], abs=1e-12)
    # expressed in a frame turned by 90 deg, the rise is along its y axis
    g = rotate_gradient(np.array([0.1, 0.0]), math.pi / 2)
    assert np.allclose(g, [0.0, 0.1], atol=1e-12)
    assert np.allclose(rot_z(math.pi / 2)[:2, :2] @ [0.1, 0.0], g)


def test_only_a_loaded_foot_with_its_cop_inside_lies_flat():
    inside = np.array([0.02, 0.0])
    assert flat_contact(300.0, inside, WEIGHT, SOLE_X, SOLE_Y)
    assert not flat_contact(50.0, inside, WEIGHT, SOLE_X, SOLE_Y)  # hardly loaded
    assert not flat_contact(300.0, None, WEIGHT, SOLE_X, SOLE_Y)
    assert not flat_contact(300.0, np.array([0.125, 0.0]), WEIGHT, SOLE_X, SOLE_Y)  # on its toe
    assert not flat_contact(300.0, np.array([-0.08, 0.0]), WEIGHT, SOLE_X, SOLE_Y)  # on its heel
    assert not flat_contact(300.0, np.array([0.0, 0.05]), WEIGHT, SOLE_X, SOLE_Y)  # on its edge


def test_the_estimate_learns_the_ground_under_a_flat_foot_and_the_swing_foot_expects_it():
    slope = math.tan(math.radians(5.0))
    n_slope = tilt_of_gradient(np.array([slope, 0.0]))[:, 2]
    st = GroundSlopeState()
    # right foot standing on the slope, left foot in the air
    for _ in range(int(3.0 / DT)):  # ten time constants
        ground_slope_step(st, "right", n_slope, None, 0.3, DT)
    assert st.r == pytest.approx([slope, 0.0], abs=1e-4)
    assert st.l == pytest.approx([slope, 0.0], abs=1e-3)  # the swing foot expects the same ground
    # a foot that does not lie flat (normal None) keeps what it had
    before = st.r.copy()
    for _ in range(100):
        ground_slope_step(st, "double", None, None, 0.3, DT)
    assert np.array_equal(st.r, before)
    # the estimate follows with the time constant: after one T, 63 % of a change
    st = GroundSlopeState()
    for _ in range(int(0.3 / DT)):
        ground_slope_step(st, "double", n_slope, n_slope, 0.3, DT)
    assert st.r[0] / slope == pytest.approx(1 - math.exp(-1), abs=0.01)


def test_off_keeps_the_ground_level():
    n = tilt_of_gradient(np.array([0.08, -0.05]))[:, 2]
    st = GroundSlopeState()
    for _ in range(200):
        ground_slope_step(st, "right", n, None, 0.0, DT)
    assert not st.r.any() and not st.l.any()


def test_the_estimate_is_clamped():
    n = tilt_of_gradient(np.array([0.5, 0.0]))[:, 2]  # 27 deg: not a walkable ground
    st = GroundSlopeState()
    for _ in range(2000):
        ground_slope_step(st, "double", n, n, 0.3, DT)
    assert math.degrees(math.atan(math.hypot(*st.r))) == pytest.approx(10.0, abs=1e-6)


def test_sole_edge_names_the_edges_a_cop_is_on():
    assert sole_edge(np.array([0.0, 0.0]), SOLE_X, SOLE_Y) == (0, 0)
    assert sole_edge(np.array([0.125, 0.0]), SOLE_X, SOLE_Y) == (1, 0)  # toe
    assert sole_edge(np.array([-0.085, -0.05]), SOLE_X, SOLE_Y) == (-1, -1)  # heel, right side
    assert sole_edge(np.array([0.0, 0.07]), SOLE_X, SOLE_Y) == (0, 1)  # beyond the left edge
    assert sole_edge(np.array([0.0, 0.044]), SOLE_X, SOLE_Y) == (0, 0)  # 11 mm inside


def _search(cops, fz=200.0, yaw=0.0, rate=0.3, t_max=0.3, airborne=True, landing=True):
    """Run an edge search over a sequence of CoPs (None: in the air), the
    pattern landing the foot (``landing``); the gradients."""
    es, grad = EdgeSearch(airborne=airborne), np.zeros(2)
    out = []
    for cop in cops:
        f = 0.0 if cop is None else fz
        edge_search_step(es, grad, f, None if cop is None else np.array(cop), rot_z(yaw), rate, t_max, 50.0, 40.0,
                         SOLE_X, SOLE_Y, DT, landing)  # fmt: skip
        out.append(grad.copy())
    return np.array(out), es


def test_a_foot_landing_on_its_left_edge_takes_the_ground_as_rising_to_the_left():
    n = 20
    g, es = _search([None] * 3 + [(0.0, 0.05)] * n)
    # the landing is read at the first loaded tick, and the estimate turns at the rate from then
    assert g[2] == pytest.approx([0.0, 0.0])
    assert g[-1] == pytest.approx([0.0, 0.3 * DT * n], abs=1e-12)
    assert es.edge == (0, 1)
    # a heel landing: the ground is higher behind
    g, _ = _search([None, (-0.085, 0.0), (-0.085, 0.0)])
    assert g[-1] == pytest.approx([-0.3 * DT * 2, 0.0], abs=1e-12)


def test_the_search_stops_when_the_sole_lies_flat_or_after_its_time():
    g, es = _search([None] + [(0.0, 0.05)] * 10 + [(0.0, 0.0)] + [(0.0, 0.05)] * 10)
    # once the CoP left the edge the search is over, even if it comes back there
    assert g[-1] == pytest.approx(g[10]) and es.edge == (0, 0)
    assert g[10][1] == pytest.approx(0.3 * DT * 10)
    g, es = _search([None] + [(0.125, 0.0)] * 200, t_max=0.3)
    assert g[-1][0] == pytest.approx(0.3 * 0.3, abs=0.3 * DT)  # 0.3 s at 0.3 rad/s
    assert es.edge == (0, 0)


def test_a_landing_centre_of_pressure_short_of_the_flat_margin_reads_as_an_edge():
    """A loaded landing foot lies flat (flat_contact: CoP 25 mm inside every edge)
    or stands on an edge: a CoP 15 mm inside the left edge starts a search, and
    one that dithers 10-18 mm inside it, as a light, rising load's does, keeps
    it going; 30 mm inside, the sole lies flat and the search ends."""
    assert not flat_contact(200.0, np.array([0.0, 0.04]), WEIGHT, SOLE_X, SOLE_Y)
    g, es = _search([None] + [(0.0, 0.04)] * 5)
    assert g[-1] == pytest.approx([0.0, 0.3 * DT * 5], abs=1e-12) and es.edge == (0, 1)
    g, es = _search([None] + [(0.0, 0.045), (0.0, 0.037), (0.0, 0.05), (0.0, 0.041)] * 5)
    assert g[-1] == pytest.approx([0.0, 0.3 * DT * 20], abs=1e-12) and es.edge == (0, 1)
    g, es = _search([None] + [(0.0, 0.045)] * 5 + [(0.0, 0.025)] + [(0.0, 0.045)] * 5)
    assert g[-1] == pytest.approx([0.0, 0.3 * DT * 5], abs=1e-12) and es.edge == (0, 0)


def test_no_search_without_a_landing_or_when_off():
    # standing on an edge without having been in the air (a push, a weight shift)
    g, _ = _search([(0.0, 0.05)] * 20, airborne=False)
    assert not g.any()
    g, _ = _search([None] + [(0.0, 0.05)] * 20, rate=0.0)
    assert not g.any()
    # a landing in the middle of the sole: nothing to search
    g, es = _search([None] + [(0.02, 0.0)] * 5 + [(0.0, 0.05)] * 5)
    assert not g.any() and es.edge == (0, 0)
    # a foot lifting off whose force dips under the touchdown force for 10 ms:
    # the pattern does not land it
    g, es = _search([(0.0, 0.0)] + [None] * 2 + [(0.0, 0.05)] * 5, airborne=False, landing=False)
    assert not g.any() and es.edge == (0, 0)


def test_a_landing_foot_that_bounces_is_read_again():
    g, _ = _search([None] + [(0.0, 0.05)] * 4 + [None] * 3 + [(0.0, 0.05)] * 4)
    assert g[-1] == pytest.approx([0.0, 0.3 * DT * 8], abs=1e-12)


def test_the_landing_window_is_the_late_swing_and_the_double_support_after_it():
    st = GroundSlopeState()
    assert landing_window(st, "double", None) == (False, False)  # standing: no swing yet
    assert landing_window(st, "right", 0.2) == (False, False)  # the left foot lifts off
    assert landing_window(st, "right", 0.6) == (False, True)  # ... and comes down
    assert landing_window(st, "double", None) == (False, True)
    assert landing_window(st, "left", 0.9) == (True, False)


def test_the_search_turns_with_the_foot():
    # a foot turned 90 deg left, landing on its left edge: the ground rises along -x
    g, _ = _search([None] + [(0.0, 0.05)] * 10, yaw=math.pi / 2)
    assert g[-1] == pytest.approx([-0.3 * DT * 10, 0.0], abs=1e-12)


def _swing(rise, start_ground=0.0, support_ground=0.0, n=160):
    """A right-support swing of the left foot (no contact), offsets per tick."""
    p = LandingParams()
    st = LandingState()
    st.r.ground = support_ground
    st.l.ground = start_ground
    out = []
    for k in range(n):
        prog = (k + 0.5) / n
        o = landing_step(st, "right", prog, 400.0, 0.0, 0.0, 0.0, p, DT, rise=rise)
        out.append(o.dz_l)
    return np.array(out)


def test_level_landing_aims_at_the_support_ground_from_lift_off():
    dz = _swing(None, start_ground=-0.02, support_ground=0.0)
    assert dz[0] == 0.0 and np.all(dz == 0.0)  # the old rule: at the support foot's ground at once


def test_an_expected_rise_is_reached_by_mid_swing_without_a_jump():
    dz = _swing(0.022, start_ground=-0.02, support_ground=0.0)
    assert abs(dz[0] - (-0.02)) < 1e-4  # starts where the foot lifted off
    assert np.max(np.abs(np.diff(dz))) < 0.042 / 160 * 3.5  # smooth: smoothstep's steepest step over 45 % of the swing
    assert dz[80:] == pytest.approx(0.022, abs=1e-9)  # support ground + rise from mid-swing on
    # the rise is clamped to the largest step between the feet
    assert _swing(0.2)[-1] == pytest.approx(LandingParams().max_offset_m)
