"""LIPM (eqs. 22-25), pole placement (26-27) and the step-response feedback (24)."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from controller.com_zmp.lipm import discretize, lipm_matrices, omega, simulate
from controller.com_zmp.tracking import (
    DEFAULT_POLES,
    GainError,
    check_gains,
    closed_loop_poles,
    parse_poles,
    step_response_control,
    step_response_matrices,
    tracking_control,
    tracking_gains,
)

ZC, TP = 0.87, 0.05


def test_matrices_match_paper():
    A, B = lipm_matrices(ZC, TP)
    w2 = 9.81 / ZC
    assert np.allclose(A, [[0, 1, 0], [w2, 0, -w2], [0, 0, -1 / TP]])
    assert np.allclose(B.ravel(), [0, 0, 1 / TP])


def test_zoh_discretisation_matches_continuous_solution():
    A, B = lipm_matrices(ZC, TP)
    dt = 0.005
    Ad, Bd = discretize(A, B, dt)
    x0 = np.array([0.01, -0.02, 0.005])
    u = 0.03  # held constant
    sol = solve_ivp(
        lambda t, x: A @ x + B.ravel() * u, (0, 1.0), x0, rtol=1e-11, atol=1e-13, t_eval=np.arange(0, 1.0 + 1e-9, dt)
    )
    xs = simulate(Ad, Bd, x0, np.full(len(sol.t) - 1, u))
    assert np.max(np.abs(xs - sol.y.T)) < 1e-8


@pytest.mark.parametrize(
    "poles", [[-13, -3, -omega(ZC)], [-5, -4, -2], [-3 + 2j, -3 - 2j, -10], [-4, -4, -4], [-30, -0.5, -omega(ZC)]]
)
def test_pole_placement_gives_requested_eigenvalues(poles):
    K = tracking_gains(ZC, TP, [complex(p) for p in poles])
    A, B = lipm_matrices(ZC, TP)
    # the characteristic polynomial of A - B K is the one of the poles
    want = np.real(np.poly(np.array(poles, complex)))
    assert np.allclose(np.poly(A - B @ K.reshape(1, 3)), want, rtol=1e-9, atol=1e-9)
    if len(set(poles)) == len(poles):  # a repeated root's eigenvalues are ill-conditioned
        ev = closed_loop_poles(K, ZC, TP)
        assert np.allclose(
            sorted(ev, key=lambda z: (z.real, z.imag)),
            sorted(np.array(poles, complex), key=lambda z: (z.real, z.imag)),
            atol=1e-8,
        )


def test_default_poles_parse_and_known_gain():
    poles = parse_poles(",".join(DEFAULT_POLES), ZC)
    assert poles[2] == pytest.approx(-math.sqrt(9.81 / ZC))
    K = tracking_gains(ZC, TP, poles)
    # characteristic polynomial of A - BK matched by hand for this case:
    # det(sI - A + BK) coefficients equal prod(s - p_i)
    A, B = lipm_matrices(ZC, TP)
    assert np.allclose(np.poly(A - B @ K.reshape(1, 3)), np.real(np.poly(poles)), atol=1e-9)


@pytest.mark.parametrize("bad", ["-13,-3,0", "-13,3,-2", "-1,-2", "-3+2j,-3+1j,-1", "a,b,c", "-1,-1,nan"])
def test_unstable_or_invalid_poles_rejected(bad):
    with pytest.raises(GainError):
        tracking_gains(ZC, TP, parse_poles(bad, ZC))


def test_check_gains_rejects_unstable_K():
    with pytest.raises(GainError):
        check_gains([0.0, 0.0, 0.0], ZC, TP)  # the open-loop pendulum is unstable
    check_gains(tracking_gains(ZC, TP, parse_poles("-13,-3,omega", ZC)), ZC, TP)


def test_tracking_control_is_eq26():
    K = np.array([2.0, 0.5, -0.1])
    xr = np.array([0.1, 0.2, 0.05])
    x = np.array([0.12, 0.1, 0.0])
    p = tracking_control(K, xr, x, 0.05)
    assert p == pytest.approx(K @ (xr - x) + 0.05)


def test_tracking_closed_loop_converges_on_lipm():
    """The controller of eq. (26) on the plant of eq. (25) removes an initial error."""
    K = tracking_gains(ZC, TP, parse_poles("-13,-3,omega", ZC))
    A, B = lipm_matrices(ZC, TP)
    Ad, Bd = discretize(A, B, 0.005)
    x = np.array([0.03, 0.0, 0.0])
    for _ in range(600):
        u = tracking_control(K, np.zeros(3), x, 0.0)
        x = Ad @ x + Bd.ravel() * u
    assert np.max(np.abs(x)) < 1e-4


def test_step_response_fig9_shape():
    """Eq. (24) with k_p = -2.67, k_d = -0.34 and p_aux = 2 cm (Fig. 9), on the
    model of eqs. (22)-(23) with T_p = 0.05 s.

    The ZMP first moves opposite to the step (towards -p_aux), which pushes the
    CoM forward; the loop is a lightly damped one (complex poles near
    -1.25 +- 4.47j), so the CoM overshoots and settles to the static value
    p_aux / (-k_p - 1) = 1.20 cm, the ZMP with it.
    """
    kp, kd, paux = -2.67, -0.34, 0.02
    Acl, Bcl = step_response_matrices(ZC, TP, kp, kd)
    ev = np.linalg.eigvals(Acl)
    assert np.all(ev.real < 0)
    cplx = ev[np.abs(ev.imag) > 0]
    assert len(cplx) == 2 and cplx[0].real == pytest.approx(-1.254, abs=0.01)
    assert abs(cplx[0].imag) == pytest.approx(4.467, abs=0.01)
    Ad, Bd = discretize(Acl, Bcl, 0.005)
    n = 2000  # 10 s
    xs = simulate(Ad, Bd, np.zeros(3), np.full(n, paux))
    x, xd, p = xs[:, 0], xs[:, 1], xs[:, 2]
    final = paux / (-kp - 1)
    assert final == pytest.approx(0.01198, abs=1e-4)
    assert x[-1] == pytest.approx(final, rel=1e-4)
    assert p[-1] == pytest.approx(final, rel=1e-4)
    assert xd[-1] == pytest.approx(0.0, abs=1e-5)
    first = slice(0, 40)  # 0.2 s
    assert p[first].min() < -0.5 * paux  # ZMP dips backwards first
    assert np.all(x[1:40] >= 0)  # while the CoM starts forward
    overshoot = x.max() / final - 1
    # about the overshoot of a second-order system with the complex poles' damping
    zeta = -cplx[0].real / abs(cplx[0])
    assert overshoot == pytest.approx(math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2)), abs=0.08)
    # the same closed loop built from the eq. (24) function on the open-loop plant
    A, B = lipm_matrices(ZC, TP)
    Ad0, Bd0 = discretize(A, B, 0.005)
    s = np.zeros(3)
    for _ in range(400):
        u = step_response_control(0.0, s[0], 0.0, s[1], kp, kd, paux)
        s = Ad0 @ s + Bd0.ravel() * u
    # (ZOH of the feedback vs. continuous feedback differ by O(dt))
    assert s[0] == pytest.approx(x[400], abs=3e-4)
