"""ZMP distributor, eqs. (4)-(13), and polygon geometry (property-based)."""

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from controller.posture_force.zmp_distributor import distribute
from liptrack.maths.geometry import closest_point, contains, convex_hull, rectangle, signed_distance

M = 43.0
W = M * 9.81
SOLE = ((-0.09, 0.13), (-0.055, 0.055))


def feet(yaw_r=0.0, yaw_l=0.0, dx=0.0, width=0.16):
    p_r = np.array([0.0, -width / 2, 0.0])
    p_l = np.array([dx, width / 2, 0.0])
    return p_r, p_l, rectangle(p_r, yaw_r, *SOLE), rectangle(p_l, yaw_l, *SOLE)


def moment_about_zmp(d, p_r, p_l, z):
    pz = np.array([z[0], z[1], 0.0])
    return np.cross(p_r - pz, d.f_r) + np.cross(p_l - pz, d.f_l) + d.tau_r + d.tau_l  # eq. (8)


def test_zmp_in_right_foot_alpha_one():
    p_r, p_l, pr, pl = feet()
    z = np.array([0.03, -0.07])
    d = distribute(z, p_r, p_l, pr, pl, M)
    assert d.case == "right" and d.alpha == 1.0
    assert np.allclose(d.f_r, [0, 0, W]) and np.allclose(d.f_l, 0)  # eqs. (4)-(5)
    assert np.allclose(d.tau_l, 0)
    # eq. (6) (reaction sign): the right foot's CoP is the ZMP
    assert -d.tau_r[1] / d.f_r[2] == pytest.approx(z[0] - p_r[0])
    assert d.tau_r[0] / d.f_r[2] == pytest.approx(z[1] - p_r[1])
    assert np.allclose(moment_about_zmp(d, p_r, p_l, z)[:2], 0)


def test_zmp_in_left_foot_alpha_zero_and_single_support():
    p_r, p_l, pr, pl = feet()
    z = np.array([-0.02, 0.1])
    d = distribute(z, p_r, p_l, pr, pl, M)
    assert d.case == "left" and d.alpha == 0.0 and np.allclose(d.f_l, [0, 0, W])
    d1 = distribute(np.array([0.05, 0.08]), p_r, p_l, None, pl, M)  # right foot in the air
    assert d1.alpha == 0.0 and np.allclose(d1.f_r, 0)


def test_between_feet_midpoint_is_half():
    p_r, p_l, pr, pl = feet()
    d = distribute(np.array([0.0, 0.0]), p_r, p_l, pr, pl, M)
    assert d.case == "between"
    assert d.alpha == pytest.approx(0.5)
    assert np.allclose(d.tau_0[:2], 0, atol=1e-9)


def test_eq7_alpha_from_closest_points():
    p_r, p_l, pr, pl = feet()
    # closest points are on the inner edges y = -0.025 and y = +0.025; a ZMP at
    # y = 0.005 gives p_alpha 0.03 from p_R#, 0.02 from p_L#: alpha = 0.02/0.05
    d = distribute(np.array([0.05, 0.005]), p_r, p_l, pr, pl, M)
    assert d.alpha == pytest.approx(0.4)


def test_eq10_to_13_split():
    p_r, p_l, pr, pl = feet()
    # ZMP ahead of the feet line, between the feet: tau_0 about y' is what moves
    # it forward; split by alpha (eqs. 10-11).
    z = np.array([0.06, -0.01])
    d = distribute(z, p_r, p_l, pr, pl, M)
    assert d.case == "between"
    ey = (p_l - p_r) / np.linalg.norm(p_l - p_r)
    ex = np.array([ey[1], -ey[0], 0])
    t0x, t0y = d.tau_0 @ ex, d.tau_0 @ ey
    assert d.tau_r @ ey == pytest.approx(d.alpha * t0y)
    assert d.tau_l @ ey == pytest.approx((1 - d.alpha) * t0y)
    # tau_0x' goes entirely to one foot by its sign (eqs. 12-13)
    if t0x < 0:
        assert d.tau_r @ ex == pytest.approx(t0x) and d.tau_l @ ex == pytest.approx(0)
    else:
        assert d.tau_l @ ex == pytest.approx(t0x) and d.tau_r @ ex == pytest.approx(0)


@pytest.mark.parametrize("sign", [-1, 1])
def test_eq12_13_both_signs(sign):
    # stagger the feet so that tau_0 has an x' component of each sign
    p_r, p_l, pr, pl = feet(dx=0.25 * sign)
    z = 0.5 * (p_r + p_l)[:2] + np.array([0.0, 0.0])
    d = distribute(z, p_r, p_l, pr, pl, M)
    ey = (p_l - p_r) / np.linalg.norm(p_l - p_r)
    ex = np.array([ey[1], -ey[0], 0])
    t0x = d.tau_0 @ ex
    if abs(t0x) > 1e-9:
        if t0x < 0:
            assert d.tau_l @ ex == pytest.approx(0.0)
        else:
            assert d.tau_r @ ex == pytest.approx(0.0)


coords = st.floats(-0.4, 0.4, allow_nan=False)


@settings(max_examples=300, deadline=None)
@given(
    zx=coords,
    zy=coords,
    yaw_r=st.floats(-0.6, 0.6),
    yaw_l=st.floats(-0.6, 0.6),
    dx=st.floats(-0.3, 0.3),
    width=st.floats(0.12, 0.3),
)
def test_distributor_properties(zx, zy, yaw_r, yaw_l, dx, width):
    p_r, p_l, pr, pl = feet(yaw_r, yaw_l, dx, width)
    z = np.array([zx, zy])
    d = distribute(z, p_r, p_l, pr, pl, M)
    assert 0.0 <= d.alpha <= 1.0
    assert d.f_r[2] + d.f_l[2] == pytest.approx(W)
    assert np.allclose(d.tau_r + d.tau_l, d.tau_0)  # eq. (9) split preserves the sum
    assert np.allclose(moment_about_zmp(d, p_r, p_l, z)[:2], 0, atol=1e-7)  # eq. (8)


@settings(max_examples=300, deadline=None)
@given(pts=st.lists(st.tuples(coords, coords), min_size=3, max_size=12), q=st.tuples(coords, coords))
def test_hull_contains_points_and_closest_point(pts, q):
    P = np.array(pts)
    H = convex_hull(P)
    assume(len(H) >= 3)
    area = 0.5 * sum(H[i, 0] * H[(i + 1) % len(H), 1] - H[(i + 1) % len(H), 0] * H[i, 1] for i in range(len(H)))
    assume(abs(area) > 1e-6)  # not degenerate (collinear points)
    assert area > 0  # counter-clockwise, whichever order the points came in
    for p in P:
        assert contains(H, p, margin=1e-9)
    c = closest_point(H, np.array(q))
    assert contains(H, c, margin=1e-9)
    # no hull vertex is closer than the closest point
    dq = np.linalg.norm(c - q)
    assert all(np.linalg.norm(v - q) >= dq - 1e-9 for v in H)
    sd = signed_distance(H, np.array(q))
    assert (sd <= 0) == contains(H, np.array(q)) or abs(sd) < 1e-9
    # its size is the distance to the boundary, edge by edge (brute force)
    A, B = H, np.roll(H, -1, axis=0)
    E = B - A
    EE = np.einsum("ij,ij->i", E, E)
    # an edge whose squared length underflows (vertices 1e-255 apart) is its vertex: t = 0
    t = np.divide(np.einsum("ij,ij->i", np.asarray(q) - A, E), EE, out=np.zeros_like(EE), where=EE > 0.0)
    t = np.clip(t, 0.0, 1.0)
    assert abs(sd) == pytest.approx(np.min(np.linalg.norm(A + t[:, None] * E - q, axis=1)), abs=1e-12)


def test_rectangle_corners():
    R = rectangle(np.array([1.0, 2.0, 0.0]), math.pi / 2, (-0.1, 0.2), (-0.05, 0.05))
    assert np.allclose(R[0], [1.05, 1.9])
    assert contains(R, np.array([1.0, 2.15])) and not contains(R, np.array([1.0, 1.85]))


def cop_of(tau, f, p):
    """A foot's CoP (x, y) from its reaction torque about the foot point p."""
    return np.array([p[0] - tau[1] / f[2], p[1] + tau[0] / f[2]])


def test_printed_split_can_ask_a_foot_for_a_cop_beyond_its_sole():
    """The issue's worked case: ZMP at (0.02, 0.01) between the feet, alpha = 0.3.
    Eqs. (12)-(13) as printed give tau_0x' (< 0) to the right foot, whose CoP
    would sit 7.3 cm outside its ankle, beyond its 5.5 cm edge; the ZMP is
    still right. This is the documented behaviour of ``split="printed"``."""
    p_r, p_l, pr, pl = feet()
    d = distribute(np.array([0.02, 0.01]), p_r, p_l, pr, pl, M)
    assert d.alpha == pytest.approx(0.3) and d.tau_r[0] == pytest.approx(-9.28, abs=0.01)
    assert cop_of(d.tau_r, d.f_r, p_r)[1] - p_r[1] == pytest.approx(-0.073, abs=5e-4)
    assert not contains(pr, cop_of(d.tau_r, d.f_r, p_r))
    assert np.allclose(moment_about_zmp(d, p_r, p_l, [0.02, 0.01])[:2], 0, atol=1e-9)


@settings(max_examples=400, deadline=None, derandomize=True)
@given(
    zx=st.floats(-0.09, 0.13),
    zy=st.floats(-0.135, 0.135),
    yaw_r=st.floats(-0.3, 0.3),
    yaw_l=st.floats(-0.3, 0.3),
    dx=st.floats(-0.15, 0.15),
    width=st.floats(0.14, 0.24),
    share=st.floats(0.05, 0.95),
)
def test_cop_split_keeps_each_cop_in_its_sole_and_the_zmp_at_target(zx, zy, yaw_r, yaw_l, dx, width, share):
    """``split="cop"`` over random double-support states (p^d* in the support
    hull, the feet loaded by any share): every foot's commanded CoP lies inside
    its own sole, and unless a target had to be pulled back into its sole the
    two wrenches put the total ZMP exactly at p^d*. With the forces of eq. (7)
    that is the rule, not the exception."""
    from liptrack.maths.geometry import convex_hull_pts

    p_r, p_l, pr, pl = feet(yaw_r, yaw_l, dx, width)
    hull = np.array(convex_hull_pts([*map(tuple, pr), *map(tuple, pl)]))
    z = np.array([zx, zy])
    assume(contains(hull, z))
    for fz in ((share * W, (1 - share) * W), None):
        d = distribute(z, p_r, p_l, pr, pl, M, fz_meas=fz, split="cop")
        f = fz or (d.f_r[2], d.f_l[2])
        cops = []
        for tau, fi, p, poly in ((d.tau_r, f[0], p_r, pr), (d.tau_l, f[1], p_l, pl)):
            if fi < 1e-9:  # an unloaded foot has no CoP (and no torque)
                assert np.allclose(tau, 0.0)
                cops.append(np.zeros(2))
                continue
            cops.append(cop_of(tau, [0, 0, fi], p))
            assert contains(poly, cops[-1], margin=1e-9)
        if not d.clipped:
            assert np.allclose((f[0] * cops[0] + f[1] * cops[1]) / (f[0] + f[1]), z, atol=1e-9)


def test_cop_split_reaches_the_target_with_the_eq7_forces():
    """On a grid of ZMPs over the support hull, with the forces of eqs. (4)-(7),
    the cop split is exact (no clipping) for most of it (at least 80 %)."""
    from liptrack.maths.geometry import convex_hull_pts

    p_r, p_l, pr, pl = feet()
    hull = np.array(convex_hull_pts([*map(tuple, pr), *map(tuple, pl)]))
    pts = [np.array([x, y]) for x in np.linspace(-0.09, 0.13, 12) for y in np.linspace(-0.135, 0.135, 15)]
    pts = [z for z in pts if contains(hull, z)]
    exact = sum(not distribute(z, p_r, p_l, pr, pl, M, split="cop").clipped for z in pts)
    assert exact >= 0.8 * len(pts), (exact, len(pts))
