"""A walking-time "up" from the accelerometer: its mean over a window, less
the body's change of velocity over it (liptrack's addition to Section II-C).

While the robot walks, the accelerometer reads gravity plus the pelvis' own
acceleration. Tick by tick that acceleration is the larger part (the LIPM's
lateral sway alone is omega^2 (y - p), about 0.5 m/s^2, 50 mrad of "up"), so
the attitude filter trusts each reading little (``accel_dir_noise``, 0.3 rad)
and, while walking, follows its gyro with a time constant of about 20 s: a
gyro bias error of 1 mrad/s, which the 2 s of standing before a walk leave,
drifts the tilt by several mrad over a walk (docs/equations.md, "The pelvis
tilt while walking").

Over a window of time, though, the mean of the specific force in the world
is exactly gravity plus the change of velocity over the window divided by its
length. The pelvis' velocity at both ends comes from the encoders: a loaded
foot stands still on the ground, so the pelvis moves as the leg's kinematics
say. So the window's mean, less that change, is "up" to within the
kinematics' error, whatever the gait does inside the window; its direction in
the estimated world is the tilt error the window saw, and, since that error
grew with the bias error through the window, the bias as well
(:func:`controller.estimation.attitude_kf.attitude_update_mean`).

Discretely: with the velocities taken as the mean over a ramp of ``ramp_s``
at each end, the accelerometer's samples enter with trapezoid weights (rising
over the first ramp, falling over the last), and the identity holds sample by
sample. A window is dropped when no foot carries load (the pelvis velocity is
then unknown), at an impact, and when the body comes to rest (the filter's
per-tick update then trusts the accelerometer anyway). A cycle that spans
missed sensor ticks has one accelerometer reading for all of them, so each
missed tick widens the window's std (``missed_noise``), and the update drops
a window far from the estimate (``gate``).

Frames: the world is the attitude estimate's (z up); foot positions are the
sole points relative to the pelvis in world axes, as the kinematics under the
estimate gives them (m); rates in rad/s; times in s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from controller.estimation.attitude_kf import G, accel_informative, floats3


@dataclass(frozen=True)
class TiltWindowParams:
    window_s: float = 1.2
    """Window length, s (0: off)."""
    ramp_s: float = 0.05
    """Length of each end's velocity mean, s."""
    noise: float = 0.005
    """Std of the window's "up", rad: the kinematics' velocity error at its
    ends over its length, and what the trapezoid leaves of the gait
    (measured in the closed loop, tuning seeds 200-205, flat: 3.2 mrad rms
    against the truth)."""
    missed_noise: float = 0.0011
    """Its added std per missed sensor tick in the window, rad per sqrt(tick):
    a cycle that spans a missed tick takes its one accelerometer reading for
    both, and the body's vibration and impacts do not wait (with one tick in
    ten missed, 24 a window, the error rose to 6.2 mrad rms, same seeds)."""
    gate: float = 3.7
    """A window whose "up" lies more than this many of its stds (the
    innovation's, chi^2 with 2 degrees of freedom: 3.7 keeps 99.9 %) from the
    estimate is dropped: a foot that slid or rocked, a stumble."""
    load_share: float = 0.2
    """A foot whose vertical force exceeds this share of the weight stands
    still on the ground and gives the pelvis' velocity."""


@dataclass
class TiltWindowState:
    """One window's running sums (:func:`tilt_window_step`)."""

    t: float = 0.0
    """Time into the window, s."""
    sum_f: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    """Trapezoid-weighted sum of the specific force in the world, m/s."""
    sum_w: float = 0.0
    """Sum of the weights times the ticks' durations, s."""
    disp0: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    """Pelvis displacement over the first ramp (world, m) and its time (s)."""
    t0: float = 0.0
    disp1: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    """...and over the last ramp."""
    t1: float = 0.0
    rot_mid: np.ndarray | None = None
    """The attitude estimate at the window's middle (pelvis to world)."""
    prev: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None
    """Both sole points (right, left) in the pelvis frame at the last tick, m."""
    missed: int = 0
    """Sensor ticks missed within the window."""

    def restart(self) -> None:
        """Empty the sums (a new window starts at the next tick)."""
        self.t = self.sum_w = self.t0 = self.t1 = 0.0
        self.missed = 0
        self.sum_f = [0.0, 0.0, 0.0]
        self.disp0 = [0.0, 0.0, 0.0]
        self.disp1 = [0.0, 0.0, 0.0]
        self.rot_mid = None


@dataclass(frozen=True)
class TiltMeasurement:
    """A finished window: the measured "up" and what the update needs."""

    up_in_world: np.ndarray
    """Unit vector of the window's mean specific force less its velocity
    change, in the estimated world (e_z if the estimate had no tilt error)."""
    rot_mid: np.ndarray
    """The attitude estimate at the window's middle (pelvis to world)."""
    length_s: float
    """The window's length, s."""
    noise: float
    """Std of ``up_in_world``'s direction, rad (:attr:`TiltWindowParams.noise`,
    more for the ticks the window missed)."""


def tilt_window_step(
    st: TiltWindowState,
    rot_pelvis_to_world: np.ndarray,
    accel_in_pelvis: np.ndarray,
    gyro_in_pelvis: np.ndarray,
    gyro_bias: np.ndarray,
    sole_r_from_pelvis: np.ndarray,
    sole_l_from_pelvis: np.ndarray,
    fz_r: float,
    fz_l: float,
    weight_n: float,
    dt: float,
    moving: bool,
    params: TiltWindowParams,
    ticks: int = 1,
) -> TiltMeasurement | None:
    """Advance the window by one tick of ``dt`` s; return the measurement
    when it completes.

    ``gyro_in_pelvis`` less ``gyro_bias`` is the pelvis' angular rate, rad/s;
    ``sole_*_from_pelvis``: the sole points relative to the pelvis, world axes
    (the kinematics' frames under ``rot_pelvis_to_world``), m; ``fz_*``: the
    feet's vertical forces, N; ``moving``: the body is not known to be at
    rest; ``ticks``: the sensor ticks this cycle spans (more than 1 when some
    were missed).
    """
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = rot_pelvis_to_world.tolist()
    # the soles in the pelvis frame (R^T p): free of the estimate's corrections between ticks
    x0, x1, x2 = sole_r_from_pelvis.tolist()
    y0, y1, y2 = sole_l_from_pelvis.tolist()
    soles = (
        (r00 * x0 + r10 * x1 + r20 * x2, r01 * x0 + r11 * x1 + r21 * x2, r02 * x0 + r12 * x1 + r22 * x2),
        (r00 * y0 + r10 * y1 + r20 * y2, r01 * y0 + r11 * y1 + r21 * y2, r02 * y0 + r12 * y1 + r22 * y2),
    )
    prev = st.prev
    st.prev = soles
    T, ramp = params.window_s, params.ramp_s
    if T <= 0.0 or not moving or prev is None:
        st.restart()
        return None
    a0, a1, a2 = floats3(accel_in_pelvis)
    informative = accel_informative(math.sqrt(a0 * a0 + a1 * a1 + a2 * a2))
    if max(fz_r, fz_l) < params.load_share * weight_n or not informative:
        st.restart()  # no foot to stand on, or an impact: the velocity is unknown
        return None
    i = 0 if fz_r >= fz_l else 1
    p, (q0, q1, q2) = soles[i], prev[i]
    # the sole stands still: the pelvis moved by -(R_k p_k - R_k-1 p_k-1), with
    # R_k-1 = R_k exp(-[w dt]x) (the gyro's turn over the tick)
    g0, g1, g2 = floats3(gyro_in_pelvis)
    b0, b1, b2 = floats3(gyro_bias)
    wx, wy, wz = (g0 - b0) * dt, (g1 - b1) * dt, (g2 - b2) * dt
    e0 = p[0] - q0 + (wy * q2 - wz * q1)
    e1 = p[1] - q1 + (wz * q0 - wx * q2)
    e2 = p[2] - q2 + (wx * q1 - wy * q0)
    d = (
        -(r00 * e0 + r01 * e1 + r02 * e2),
        -(r10 * e0 + r11 * e1 + r12 * e2),
        -(r20 * e0 + r21 * e1 + r22 * e2),
    )
    st.t += dt
    st.missed += ticks - 1
    t = st.t
    if t <= ramp + 1e-9:
        for i in range(3):
            st.disp0[i] += d[i]
        st.t0 += dt
    if t > T - ramp + 1e-9:
        for i in range(3):
            st.disp1[i] += d[i]
        st.t1 += dt
    w = min(1.0, t / ramp, max(0.0, (T - t) / ramp)) * dt
    f = (
        r00 * a0 + r01 * a1 + r02 * a2,
        r10 * a0 + r11 * a1 + r12 * a2,
        r20 * a0 + r21 * a1 + r22 * a2,
    )
    for i in range(3):
        st.sum_f[i] += w * f[i]
    st.sum_w += w
    if st.rot_mid is None and t >= 0.5 * T:
        st.rot_mid = rot_pelvis_to_world.copy()
    if t < T - 1e-9:
        return None
    # sum of w a dt = v1 - v0 (a = f - g e_z): the mean of f less that change is g e_z
    dv = [st.disp1[i] / st.t1 - st.disp0[i] / st.t0 for i in range(3)]
    m = np.array([(st.sum_f[i] - dv[i]) / st.sum_w for i in range(3)])
    rot_mid = st.rot_mid if st.rot_mid is not None else rot_pelvis_to_world.copy()
    sigma = math.sqrt(params.noise**2 + st.missed * params.missed_noise**2)
    st.restart()
    n = float(np.linalg.norm(m))
    if not 0.8 * G < n < 1.2 * G:
        return None
    return TiltMeasurement(m / n, rot_mid, t, sigma)
