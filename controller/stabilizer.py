"""The tick pipeline: the paper's three layers around a walking pattern (Figs. 2, 3, 10).

``Stabilizer.cycle(sensors, ref)`` runs one 5 ms tick, in order:

1. servo layer / estimation: pelvis attitude (Kalman filter) from the IMU;
   forward kinematics of the encoders under that attitude; foot wrenches
   (sole weight removed) and the measured ZMP; the ground frame (Fig. 8) of
   the measured and of the reference feet; CoM and CoM velocity in it;
2. CoM/ZMP layer: LIPM tracking, eq. (26), gives the modified ZMP p^d*;
3. posture/force layer: ZMP distributor (4)-(13), foot torque damping
   (14)-(17), foot force difference with the pelvis roll (18), (21), chest
   posture (1)-(3): all modify the pattern's reference frames (Fig. 3);
4. inverse kinematics of the modified frames to joint angles.

It only sees the robot's sensors (encoders, pelvis IMU, ankle F/T), never
simulator truth. State is explicit in :class:`StabilizerState`; the class has
no I/O.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from functools import partial
from typing import Any

import numpy as np

from controller.com_zmp.lipm import omega
from controller.com_zmp.tracking import (
    check_gains,
    parse_poles,
    step_response_control,
    tracking_control,
    tracking_gains,
)
from controller.estimation.attitude_kf import (
    AttitudeParams,
    AttitudeState,
    attitude_calibrated,
    attitude_init,
    attitude_predict,
    attitude_update,
    attitude_update_mean,
    kinematic_body_rate,
)
from controller.estimation.com_estimator import ComEstimator, ComEstimatorParams, reframe
from controller.estimation.ground_frame import GroundFrame, ground_frame, relative
from controller.estimation.ground_slope import (
    GroundSlopeState,
    edge_search_step,
    flat_contact,
    ground_slope_step,
    landing_window,
    on_edge,
    rotate_gradient,
    tilt_of_gradient,
)
from controller.estimation.landing import LandingState, landing_step
from controller.estimation.tilt_window import TiltWindowParams, TiltWindowState, tilt_window_step
from controller.estimation.zmp_measure import FootSensorGeometry, foot_cop, sole_wrench, zmp_of_wrenches
from controller.motion.kinematics import Frames, Kinematics
from controller.posture_force.chest_posture import ChestParams, ChestState, chest_posture_step, modified_chest_rotation
from controller.posture_force.foot_torque import (
    FootTorqueParams,
    FootTorqueState,
    foot_tilts,
    foot_torque_step,
    modified_foot_rotation,
)
from controller.posture_force.force_difference import (
    ForceDiffParams,
    ankle_heights,
    force_difference_step,
    modified_pelvis_rotation,
    pelvis_roll,
)
from controller.posture_force.notch import NotchCoeffs, NotchState, notch_coeffs, notch_step
from controller.posture_force.vertical_force import VerticalForceParams, vertical_force_step
from controller.posture_force.zmp_distributor import distribute
from liptrack.maths.geometry import closest_point, contains, convex_hull_pts, rectangle_pts, signed_distance
from liptrack.maths.ramps import smoothstep
from liptrack.maths.rotations import exp_so3, log_so3, rpy_of
from liptrack.params import Gains, LandingParams, Thresholds

SOLE_X = (-0.09, 0.13)
SOLE_Y = (-0.055, 0.055)
SUPPORTS = ("double", "right", "left")
FOLLOW_RAMP_S = 0.1
"""Time over which a swing foot's carrying by the support foot's modification
ramps in after lift-off and out after touchdown, s. A step there (up to about
1 deg and 2 mm at the swing foot, traced on the +-2 cm tiles) unloads the
lifting foot within 10 ms and drops the body onto the support leg."""
MAX_ELAPSED_TICKS = 5
"""The most ticks one cycle advances its filters by (25 ms at 5 ms). Over a
longer gap the damping laws' explicit steps, taken on one stale measurement,
overshoot: in-process, with sensors missed in runs of 6 ticks (1 in 5 of the
walk's), 3 of 3 walks fell with a cap of 20 and none with 5 (tuning seeds 0-2;
caps 2, 3, 5, 20 walked 6, 5, 6, 3 of 6 runs, runs of 6 and scattered misses)."""


@dataclass
class StabilizerState:
    """Everything that persists between ticks."""

    attitude: AttitudeState | None = None
    com: np.ndarray | None = None  # (2, 2) [pos; vel] x (x, y) in the measured ground frame
    support: str = "double"
    chest: ChestState = field(default_factory=ChestState)
    feet: FootTorqueState = field(default_factory=FootTorqueState)
    follow_side: str = ""
    """The swing foot carried by the support foot's modification ("r", "l"; "" none yet)."""
    follow_w: float = 0.0
    """How far that carrying is ramped in, 0..1 (before the smoothstep)."""
    follow_rot: np.ndarray = field(default_factory=lambda: np.eye(3))
    """The support foot's modification that carries it (world frame)."""
    z_ctrl: float = 0.0
    z_vert: float = 0.0
    """Pelvis height offset of the vertical force damping, m."""
    q_ik: np.ndarray | None = None
    landing: LandingState = field(default_factory=LandingState)
    slope: GroundSlopeState = field(default_factory=GroundSlopeState)
    last_zmp: np.ndarray | None = None
    rest_acc_base: np.ndarray | None = None  # (2,) low-pass of the LIPM's CoM acceleration, m/s^2
    tick: int = 0
    notch: NotchState = field(default_factory=lambda: NotchState(4))
    """The notch on eq. (14)'s measured torques (foot_notch_hz): right x, y, left x, y."""
    tilt: TiltWindowState = field(default_factory=TiltWindowState)
    """The walking-time "up" window (controller/estimation/tilt_window.py)."""


@dataclass
class Reference:
    """The pattern sample of this tick: frames (world), ZMP, CoM, support."""

    frames: Frames
    joints: np.ndarray
    zmp: np.ndarray
    com: np.ndarray
    com_vel: np.ndarray
    support: str
    swing: float | None = None
    """Progress 0..1 through the current swing (None in double support)."""
    next_foot: tuple[np.ndarray, float] | None = None
    """Landing sole position (pattern world) and yaw of the swing foot."""


class Stabilizer:
    """The three-layer stabilizer of Kajita et al. 2010 (no I/O)."""

    def __init__(
        self,
        kin: Kinematics,
        gains: Gains | None = None,
        thresholds: Thresholds | None = None,
        dt: float = 0.005,
        attitude: AttitudeParams | None = None,
        foot_sensor: FootSensorGeometry | None = None,
        landing: LandingParams | None = None,
    ) -> None:
        self.kin = kin
        self.dt = dt
        self.h_ticks = 1
        """Robot ticks the current cycle spans (1 unless sensors were missed)."""
        self.att_params = attitude or AttitudeParams()
        self.tilt_params = TiltWindowParams()
        self.foot_sensor = foot_sensor or FootSensorGeometry()
        self.thresholds = thresholds or Thresholds()
        self.landing_params = landing or LandingParams()
        self.state = StabilizerState()
        self.log: dict[str, Any] = {}
        self._tail: Callable[[], None] | None = None
        """The last cycle's :meth:`_fill_log`, for :meth:`finish_log` (None: done)."""
        self.test_input: tuple[float, float] = (0.0, 0.0)
        """An identification input added to the right foot's tilt of eq. (15),
        (roll, pitch) in rad, set before each cycle by the one who identifies
        the foot torque loop (:mod:`liptrack.lab.foot_loop`); zero otherwise."""
        self.set_gains(gains or Gains())

    # ----------------------------------------------------------------- gains
    @property
    def h(self) -> float:
        """Seconds the current cycle spans: ``dt`` times :attr:`h_ticks`."""
        return self.dt * self.h_ticks

    def set_gains(self, gains: Gains) -> None:
        """Apply a validated gain set (at a tick boundary)."""
        self.gains = gains
        if gains.K is not None:
            check_gains(gains.K, gains.z_c, gains.t_p)
            self.K = np.array(gains.K, dtype=float)
        else:
            self.K = tracking_gains(gains.z_c, gains.t_p, parse_poles(list(gains.poles), gains.z_c))
        self.omega = omega(gains.z_c)
        self.chest_params = ChestParams(gains.k_c, gains.t_c)
        self.foot_params = FootTorqueParams(
            d_r=(gains.foot_d_r_roll, gains.foot_d_r_pitch),
            t_r=(gains.foot_t_r_roll, gains.foot_t_r_pitch),
            d_l=(gains.foot_d_l_roll, gains.foot_d_l_pitch),
            t_l=(gains.foot_t_l_roll, gains.foot_t_l_pitch),
            t_standing=gains.foot_t_standing,
            t_contact=gains.foot_t_contact or None,
            d_edge=gains.foot_d_edge or None,
        )
        self.force_params = ForceDiffParams(d=gains.force_d, t=gains.force_t)
        self.vert_params = VerticalForceParams(d=gains.vert_d, t=gains.vert_t)
        self.tilt_params = replace(self.tilt_params, window_s=gains.tilt_window_s)
        self.com_est = ComEstimator(
            ComEstimatorParams(
                z_c=gains.z_c,
                dt=self.dt,
                dist_std=gains.com_dist_std,
                imu_std=gains.com_imu_std,
            )
        )
        self.com_est_single = (
            ComEstimator(replace(self.com_est.params, dist_std=0.0, imu_std=0.0))
            if self.com_est.n == 3 and gains.com_imu_phase == "double"
            else self.com_est
        )
        """The CoM filter of single support: the two-state one where the third
        state and the accelerometer act in double support only (com_imu_phase)."""
        self._notch: tuple[tuple[float, float, float], NotchCoeffs] | None = None

    def _notched(self, t_r: np.ndarray, t_l: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The feet's measured torques (x, y, z; N m) with their x and y through
        the notch of ``foot_notch_hz`` (unchanged when it is 0: off)."""
        g, ns = self.gains, self.state.notch
        if g.foot_notch_hz <= 0.0:
            ns.reset()  # switched on later, it starts at rest on the torques of then
            return t_r, t_l
        # (below the Nyquist frequency of a cycle that spans missed ticks too)
        key = (min(g.foot_notch_hz, 0.45 / self.h), g.foot_notch_q, self.h)
        if self._notch is None or self._notch[0] != key:
            self._notch = (key, notch_coeffs(*key))
        y = notch_step(ns, [float(t_r[0]), float(t_r[1]), float(t_l[0]), float(t_l[1])], self._notch[1])
        return np.array([y[0], y[1], t_r[2]]), np.array([y[2], y[3], t_l[2]])

    def reset(self) -> None:
        self.state = StabilizerState()

    def calibrate(
        self,
        gyro_mean: np.ndarray,
        accel_mean: np.ndarray,
        q_first: np.ndarray | None = None,
        q_last: np.ndarray | None = None,
        duration_s: float = 0.0,
    ) -> np.ndarray:
        """Start the attitude filter from a stretch of standing still: the mean
        gyro reading, less the pelvis' own rotation over the stretch, is its
        bias; the mean accelerometer reading gives roll and pitch.

        ``q_first``, ``q_last``: the encoders at both ends of the stretch
        (``duration_s`` s apart). A servo-held robot settles into the posture
        it holds, and the pelvis turns with it (1-2 mrad/s in pitch, in truth);
        the encoders see that turn relative to the soles, which stand flat, so
        it is taken out of the bias. Returns the bias, rad/s.
        """
        bias = np.asarray(gyro_mean, dtype=float).copy()
        if q_first is not None and q_last is not None and duration_s > 0:
            bias -= self.kinematic_rate(q_first, q_last, duration_s)
        self.state.attitude = attitude_calibrated(bias, accel_mean, self.att_params)
        return bias

    def kinematic_rate(self, q_first: np.ndarray, q_last: np.ndarray, duration_s: float) -> np.ndarray:
        """Mean angular rate (rad/s, pelvis frame) of the pelvis relative to the
        soles between two encoder readings (the mean of both soles)."""
        kin = self.kin
        f0 = kin.frames(kin.configuration(np.asarray(q_first, dtype=float)), with_com=False)
        f1 = kin.frames(kin.configuration(np.asarray(q_last, dtype=float)), with_com=False)
        # pelvis at identity: the pelvis in each sole is the sole's rotation transposed
        w_r = kinematic_body_rate(f0.rot_r.T, f1.rot_r.T, duration_s)
        w_l = kinematic_body_rate(f0.rot_l.T, f1.rot_l.T, duration_s)
        return 0.5 * (w_r + w_l)

    # ------------------------------------------------------------ estimation
    def _body_still(self, pattern_still: bool) -> bool:
        """Whether the body is at rest, for the attitude filter: the pattern
        stands still (``pattern_still``) and so does the body (Fig. 9's step
        response and pushes move a standing body, and an accelerometer trusted
        as "up" then feeds that acceleration into the attitude and the chest loop).

        The LIPM's CoM acceleration a = omega^2 (x - p) (last tick's estimate
        and measured ZMP) less its own 1 s low-pass: an attitude error
        biases x by z_c times itself, slowly, and the low-pass takes that out,
        so the test does not lock out the correction it is there to allow.
        """
        st = self.state
        if not pattern_still:
            st.rest_acc_base = None  # restarts with the next stretch of standing
            return False
        if st.com is None or st.last_zmp is None:
            return True
        p = self.att_params
        w2 = self.omega**2
        ax = w2 * float(st.com[0, 0] - st.last_zmp[0])
        ay = w2 * float(st.com[0, 1] - st.last_zmp[1])
        b = st.rest_acc_base
        if b is None:
            b = st.rest_acc_base = np.array([ax, ay])
        k = self.h / p.rest_baseline_s
        b[0] += k * (ax - b[0])
        b[1] += k * (ay - b[1])
        return math.hypot(ax - b[0], ay - b[1]) < p.rest_acc_max

    def estimate(self, gyro: np.ndarray, accel: np.ndarray, acc_ground: np.ndarray | None, at_rest: bool) -> None:
        """Pelvis attitude: KF predict with the gyro, correct with the accelerometer.

        ``acc_ground``: the pattern's CoM acceleration in the ground frame (the
        LIPM's omega^2 (x^d - p^d)), given to the filter as the expected body
        acceleration. It comes from the reference, not from the estimates, so
        that an attitude error cannot feed back into itself.
        """
        st = self.state
        if st.attitude is None:
            st.attitude = attitude_init(accel, self.att_params)
            return
        att = attitude_predict(st.attitude, gyro, self.h, self.att_params)
        hint = None
        if acc_ground is not None and self._g_meas is not None:
            hint = self._g_meas.vec_to_parent(np.array([acc_ground[0], acc_ground[1], 0.0]))
        st.attitude = attitude_update(att, accel, self.att_params, hint, at_rest)

    # ----------------------------------------------------------------- cycle
    _g_meas: GroundFrame | None = None

    def cycle(
        self,
        q: np.ndarray,
        gyro: np.ndarray,
        accel: np.ndarray,
        ft_r: np.ndarray,
        ft_l: np.ndarray,
        ref: Reference,
        feedback: bool = True,
        elapsed_ticks: int = 1,
        finish: bool = True,
    ) -> np.ndarray:
        """One tick: returns the joint references (29,), rad. Fills :attr:`log`.

        ``feedback=False`` runs the estimation only and returns ``ref.joints``
        (ramps, the fallen state); so does ``gains.stabilizer = False``.
        ``elapsed_ticks``: robot ticks since the previous cycle (more than 1
        where the sensors of some were missed, realtime): every filter and
        integrator advances by that much time (at most
        :data:`MAX_ELAPSED_TICKS`), so a missed tick costs a sample, not time.
        ``finish=False`` leaves what only the log needs (the capture point's
        margin, the attitudes it reports) to :meth:`finish_log`, so that a
        service can send the command first; call it before the next cycle.
        """
        t0 = time.perf_counter()
        self.h_ticks = min(max(int(elapsed_ticks), 1), MAX_ELAPSED_TICKS)
        st = self.state
        g = self.gains
        fb = feedback and g.stabilizer
        kin = self.kin
        # ---- 1. estimation --------------------------------------------------
        fr = ref.frames
        G_d = ground_frame(ref.support, fr.p_r, fr.rot_r, fr.p_l, fr.rot_l)
        # the reference in its own ground frame
        c_ref = G_d.to_local(ref.com)[:2]
        cd_ref = G_d.vec_to_local(np.array([ref.com_vel[0], ref.com_vel[1], 0.0]))[:2]
        p_ref = G_d.to_local(np.array([ref.zmp[0], ref.zmp[1], 0.0]))[:2]
        acc_ref = self.omega**2 * (c_ref - p_ref)
        at_rest = bool(
            math.hypot(float(ref.com_vel[0]), float(ref.com_vel[1])) < 1e-3
            and math.hypot(float(acc_ref[0]), float(acc_ref[1])) < 1e-2
        )
        still = self._body_still(at_rest)
        self.estimate(gyro, accel, acc_ref, still)
        assert st.attitude is not None
        R_b = st.attitude.rot
        qm = kin.configuration(q, None, R_b)  # the pelvis at the origin (the neutral's)
        fm = kin.frames(qm)
        _p_ft_r, R_ft_r = kin.frame_placement(kin.f_ft_r)
        _p_ft_l, R_ft_l = kin.frame_placement(kin.f_ft_l)
        f_r, t_r = sole_wrench(ft_r, R_ft_r, self.foot_sensor)
        f_l, t_l = sole_wrench(ft_l, R_ft_l, self.foot_sensor)
        tp = self.tilt_params
        if tp.window_s > 0.0:
            # the walking-time "up" (tilt_window.py): corrects the attitude of the next tick
            meas = tilt_window_step(
                st.tilt, R_b, accel, gyro, st.attitude.bias, fm.p_r, fm.p_l, float(f_r[2]), float(f_l[2]),
                kin.mass * 9.81, self.h, not still, tp, self.h_ticks,
            )  # fmt: skip
            if meas is not None:
                st.attitude = attitude_update_mean(
                    st.attitude, meas.up_in_world, meas.rot_mid, meas.length_s, meas.noise, tp.gate
                )
        t1 = time.perf_counter()

        support = ref.support
        G_m = ground_frame(support, fm.p_r, fm.rot_r, fm.p_l, fm.rot_l)  # Fig. 8, measured
        if st.support != support and st.com is not None:
            G_prev = ground_frame(st.support, fm.p_r, fm.rot_r, fm.p_l, fm.rot_l)  # previous definition, now
            rel = relative(G_prev, G_m)
            st.com = reframe(st.com, rel.origin, rel.yaw)
        st.support = support
        self._g_meas = G_m
        Rg = G_m.rotation().T
        pr_g, pl_g = G_m.to_local(fm.p_r), G_m.to_local(fm.p_l)
        Rr_g, Rl_g = Rg.dot(fm.rot_r), Rg.dot(fm.rot_l)
        fr_g, fl_g = Rr_g.dot(f_r), Rl_g.dot(f_l)
        tr_g, tl_g = Rr_g.dot(t_r), Rl_g.dot(t_l)
        zmp, fz = zmp_of_wrenches([pr_g, pl_g], [fr_g, fl_g], [tr_g, tl_g], fz_min=self.thresholds.contact_n)
        com_g = G_m.to_local(fm.com)
        if st.com is None:
            st.com = ComEstimator.init(com_g)
        acc_g = None
        # (the two-state filter's step returns d as zero: single support drops it)
        est = self.com_est if support == "double" else self.com_est_single
        if est.use_imu:
            # the pelvis' horizontal acceleration in the ground frame: its
            # specific force turned into the world and into the ground frame,
            # whose z is vertical, so gravity has no part in x and y
            # (com_estimator.py)
            a_w = R_b.dot(accel)
            acc_g = (
                float(Rg[0, 0] * a_w[0] + Rg[0, 1] * a_w[1] + Rg[0, 2] * a_w[2]),
                float(Rg[1, 0] * a_w[0] + Rg[1, 1] * a_w[1] + Rg[1, 2] * a_w[2]),
            )
        st.com = est.step(st.com, com_g[:2], zmp, self.h_ticks, acc_g)
        st.last_zmp = zmp if zmp is not None else st.com[0].copy()
        c, cd = st.com[0], st.com[1]
        p_meas = st.last_zmp

        # support polygon (measured feet in contact per the pattern's phase)
        yaw_r = math.atan2(Rr_g[1, 0], Rr_g[0, 0])
        yaw_l = math.atan2(Rl_g[1, 0], Rl_g[0, 0])
        sup_r, sup_l = support in ("double", "right"), support in ("double", "left")
        # liptrack's option (early_support_n): a swing foot that has come down
        # early, in the second half of its swing, and carries that much joins
        # the support polygon, so p^d* may use it and eq. (9) loads it
        early = None
        if g.early_support_n > 0.0 and support != "double" and ref.swing is not None and ref.swing >= 0.5:
            if float(fl_g[2] if sup_r else fr_g[2]) > g.early_support_n:
                early = "left" if sup_r else "right"
                sup_r, sup_l = True, True
        poly_r = rectangle_pts(pr_g[0], pr_g[1], yaw_r, SOLE_X, SOLE_Y) if sup_r else None
        poly_l = rectangle_pts(pl_g[0], pl_g[1], yaw_l, SOLE_X, SOLE_Y) if sup_l else None
        if poly_r is not None and poly_l is not None:
            hull = convex_hull_pts(poly_r + poly_l)
        else:
            hull = poly_r if poly_r is not None else poly_l
        t2 = time.perf_counter()

        # ---- 2. CoM/ZMP layer: eq. (26) --------------------------------------
        if fb and g.law == "step_response":
            aux = (g.p_aux_x, g.p_aux_y)
            p_star = np.array(
                [step_response_control(p_ref[i], c[i], c_ref[i], cd[i], g.k_p, g.k_d, aux[i]) for i in range(2)]
            )
        elif fb:
            cr, cdr, pr = c_ref.tolist(), cd_ref.tolist(), p_ref.tolist()
            cm, cdm, pm = c.tolist(), cd.tolist(), p_meas.tolist()
            p_star = np.array(
                [tracking_control(self.K, (cr[i], cdr[i], pr[i]), (cm[i], cdm[i], pm[i]), pr[i]) for i in range(2)]
            )
        else:
            p_star = p_ref.copy()
        p_star_c = p_star if contains(hull, p_star) else closest_point(hull, p_star)
        t3 = time.perf_counter()

        # ---- 3. posture/force layer ------------------------------------------
        out = fr.copy()
        if fb:
            dist = distribute(
                p_star_c,
                pr_g,
                pl_g,
                poly_r,
                poly_l,
                kin.mass,
                fz_meas=(float(fr_g[2]), float(fl_g[2])) if g.distribute_measured else None,
                split=g.torque_split,
            )
            # foot torque targets in each sole's frame (reaction torques about the sole point)
            tau_refs = tau_ref_r, tau_ref_l = Rr_g.T.dot(dist.tau_r), Rl_g.T.dot(dist.tau_l)
            lp = self.landing_params
            touch = lp.touch_n
            # a support foot tracks its target; a swing foot in contact with the
            # ground complies with it (zero torque); in the air it returns to neutral
            # the torques eq. (14) feeds back, through the notch (foot_notch_hz)
            tq_r, tq_l = self._notched(t_r, t_l)
            ref_r = tau_ref_r if poly_r is not None else (np.zeros(3) if f_r[2] > touch else tq_r)
            ref_l = tau_ref_l if poly_l is not None else (np.zeros(3) if f_l[2] > touch else tq_l)
            # the long standing T only while the pattern stands still (foot_t_standing)
            on_r = poly_r is not None or f_r[2] > touch
            on_l = poly_l is not None or f_l[2] > touch
            standing = (at_rest and on_r, at_rest and on_l)
            contact = (on_r, on_l)  # foot_t_contact while walking
            # which feet lie flat on the ground (loaded, CoP well inside the sole),
            # and which stand on an edge of it (foot_d_edge, while walking)
            w = kin.mass * 9.81
            cop_r, cop_l = foot_cop(f_r, t_r), foot_cop(f_l, t_l)
            flat_r = flat_contact(float(f_r[2]), cop_r, w, SOLE_X, SOLE_Y)
            flat_l = flat_contact(float(f_l[2]), cop_l, w, SOLE_X, SOLE_Y)
            edge = (
                not at_rest and on_edge(float(f_r[2]), cop_r, touch, SOLE_X, SOLE_Y),
                not at_rest and on_edge(float(f_l[2]), cop_l, touch, SOLE_X, SOLE_Y),
            )
            st.feet = foot_torque_step(
                st.feet, ref_r, tq_r, ref_l, tq_l, self.foot_params, self.h, standing, contact, edge
            )
            # the ground's inclination under each foot (liptrack's addition,
            # controller/estimation/ground_slope.py): each foot's reference is
            # laid parallel to it before eq. (15)
            n_r = fm.rot_r[:, 2] if flat_r else None
            n_l = fm.rot_l[:, 2] if flat_l else None
            ground_slope_step(st.slope, support, n_r, n_l, lp.slope_t, self.h)
            if lp.edge_search_rate > 0.0 and lp.slope_t > 0.0 and not at_rest:
                # a landing foot on an edge of its sole: the ground is higher there
                # (it turns the ground estimate, so none with slope_t = 0)
                land_r, land_l = landing_window(st.slope, support, ref.swing)
                for es, grad, f, cop, R, landing in (
                    (st.slope.search_r, st.slope.r, f_r, cop_r, fm.rot_r, land_r),
                    (st.slope.search_l, st.slope.l, f_l, cop_l, fm.rot_l, land_l),
                ):
                    edge_search_step(
                        es, grad, float(f[2]), cop, R, lp.edge_search_rate,
                        lp.edge_search_s, lp.edge_search_n, touch, SOLE_X, SOLE_Y, self.h, landing,
                    )  # fmt: skip
            dyaw = G_d.yaw - G_m.yaw  # measured world -> pattern world
            grad_r = rotate_gradient(st.slope.r, dyaw)
            grad_l = rotate_gradient(st.slope.l, dyaw)
            base_r = tilt_of_gradient(grad_r).dot(fr.rot_r)
            base_l = tilt_of_gradient(grad_l).dot(fr.rot_l)
            st.z_ctrl = force_difference_step(
                st.z_ctrl,
                dist.f_r[2],
                dist.f_l[2],
                fr_g[2],
                fl_g[2],
                self.force_params,
                self.h,
                double_support=support == "double",
            )
            roll_c, pitch_c, _ = rpy_of(fm.rot_c)
            roll_cd, pitch_cd, _ = rpy_of(fr.rot_c)
            st.chest = chest_posture_step(st.chest, roll_cd, pitch_cd, roll_c, pitch_c, self.chest_params, self.h)
            # eq. (15), with eq. (14)'s tilt plus, in double support, a
            # proportional term on the torque error (foot_p_double)
            kp = g.foot_p_double if support == "double" else 0.0
            lim = self.foot_params.limit_rad
            # (a change of kp, at a change of support or live, is handed to eq. (14)'s state)
            st.feet, tilt_r, tilt_l = foot_tilts(st.feet, ref_r, tq_r, ref_l, tq_l, kp, lim)
            ti = self.test_input
            if ti[0] or ti[1]:  # an identification input (liptrack/lab/foot_loop.py)
                tilt_r = (tilt_r[0] + ti[0], tilt_r[1] + ti[1])
            out.rot_r = modified_foot_rotation(base_r, *tilt_r)
            out.rot_l = modified_foot_rotation(base_l, *tilt_l)
            # In single support the body turns about the support foot by the
            # opposite of that foot's modification; carry the swing foot along so
            # it lands where the pattern puts it relative to the support foot.
            # The carrying starts and ends on a ramp (FOLLOW_RAMP_S), not a step:
            # at lift-off the body turns about the support foot only as the
            # other foot unloads, and after touchdown that foot is on the ground.
            if support != "double":
                carried = "r" if support == "left" else "l"
                if carried != st.follow_side:
                    st.follow_side, st.follow_w = carried, 0.0
                st.follow_w = min(1.0, st.follow_w + self.h / FOLLOW_RAMP_S)
            else:
                st.follow_w = max(0.0, st.follow_w - self.h / FOLLOW_RAMP_S)
            if st.follow_w > 0.0:
                if support != "double":  # the support foot's modification now
                    rot_sup_ref, rot_sup_mod = (base_l, out.rot_l) if support == "left" else (base_r, out.rot_r)
                    st.follow_rot = rot_sup_mod.dot(rot_sup_ref.T)
                # after touchdown, the last one of the swing, held: in double
                # support the old support foot's modification carries its
                # proportional term (foot_p_double), which is not the body's turn
                p_sup = fr.p_l if st.follow_side == "r" else fr.p_r
                _follow(out, st.follow_side, p_sup, st.follow_rot, smoothstep(st.follow_w))
            # Its landing ground: the support foot's, plus the rise the support
            # foot's inclination predicts at the footstep (None: level ground).
            rise = None
            if self.landing_params.slope_t > 0.0:
                rise = 0.0
                if support != "double" and ref.next_foot is not None:
                    p_sup, grad_sup = (fr.p_l, grad_l) if support == "left" else (fr.p_r, grad_r)
                    rise = float(grad_sup.dot(ref.next_foot[0][:2] - p_sup[:2]))
            if g.force_method == "ankle_height":  # eqs. (19)-(20), Fig. 7a
                phi = 0.0
                zr, zl = ankle_heights(out.p_r[2], out.p_l[2], st.z_ctrl)
                out.p_r = np.array([out.p_r[0], out.p_r[1], zr])
                out.p_l = np.array([out.p_l[0], out.p_l[1], zl])
            else:  # eq. (21), Fig. 7b
                phi = pelvis_roll(st.z_ctrl, kin.hip_distance)
                out.rot_b = modified_pelvis_rotation(fr.rot_b, phi)
            if g.com_follow > 0.0:
                # liptrack's addition: the commanded body follows the estimated CoM
                # deviation, so the servos do not pull it back (the CoM moves
                # freely but for the foot torque control, Section IV-B)
                dev = G_d.vec_to_parent(np.array([c[0] - c_ref[0], c[1] - c_ref[1], 0.0]))
                out.p_b = out.p_b + g.com_follow * dev
            out.rot_c = modified_chest_rotation(fr.rot_c, st.chest)  # eq. (3)
            # an early support rests on the floor at the load eq. (9) gives it
            rest_n = None if early is None else float(dist.f_l[2] if early == "left" else dist.f_r[2])
            land = landing_step(
                st.landing,
                support,
                ref.swing,
                float(fr_g[2]),
                float(fl_g[2]),
                float(pr_g[2]),
                float(pl_g[2]),
                self.landing_params,
                self.h,
                rise=rise,
                rest_n=rest_n,
            )
            out.p_r = out.p_r + np.array([0.0, 0.0, land.dz_r])
            out.p_l = out.p_l + np.array([0.0, 0.0, land.dz_l])
            # liptrack's vertical force damping (vert_d; 0: off): the total
            # vertical force (fz, measured above) against the weight moves the
            # pelvis height
            st.z_vert = vertical_force_step(st.z_vert, fz, w, self.vert_params, self.h)
            out.p_b = out.p_b + np.array([0.0, 0.0, land.dz_body + st.z_vert])
        else:
            dist = None
            tau_refs = None
            phi = 0.0
            land = None
        t4 = time.perf_counter()

        # ---- 4. inverse kinematics -------------------------------------------
        if fb:
            q0 = st.q_ik if st.q_ik is not None else ref.joints
            q0 = q0.copy()
            q0[15:] = ref.joints[15:]
            res = kin.ik(out, q0, max_iters=4, tol=1e-7)
            q_cmd = res.joints
            st.q_ik = q_cmd
            ik_err = res.error
        else:
            q_cmd = ref.joints.copy()
            st.q_ik = None
            ik_err = 0.0
        t5 = time.perf_counter()
        st.tick += 1

        # ---- log (telemetry): a call kept for finish_log -----------------------
        self._tail = partial(
            self._fill_log, support, G_d, ref.next_foot, hull, p_ref, p_star_c, zmp, p_star, c_ref, cd_ref,
            c, cd, com_g, fz, fr_g, fl_g, t_r, t_l, dist, tau_refs, land, fr, out, phi, fm, R_b, ik_err,
            (t0, t1, t2, t3, t4, t5),
        )  # fmt: skip
        if finish:
            self.finish_log()
        return q_cmd

    def finish_log(self) -> None:
        """Fill :attr:`log` from the last cycle (telemetry, and the capture
        point's margin the fall check reads); nothing if done already."""
        tail, self._tail = self._tail, None
        if tail is not None:
            tail()

    def _fill_log(
        self, support, G_d, next_foot, hull, p_ref, p_star_c, zmp, p_star, c_ref, cd_ref,
        c, cd, com_g, fz, fr_g, fl_g, t_r, t_l, dist, tau_refs, land, fr, out, phi, fm, R_b, ik_err,
        times,
    ) -> None:  # fmt: skip
        st = self.state
        assert st.attitude is not None
        cp = c + cd / self.omega  # capture point
        # for the fall check, the polygon also holds the next foothold
        cp_hull = hull
        if next_foot is not None:
            nf = G_d.to_local(next_foot[0])
            nyaw = next_foot[1] - G_d.yaw
            cp_hull = convex_hull_pts(hull + rectangle_pts(nf[0], nf[1], nyaw, SOLE_X, SOLE_Y))
        t0, t1, t2, t3, t4, t5 = times
        roll_b, pitch_b, yaw_b = rpy_of(R_b)
        self.log.update(
            support=support,
            ground=(float(G_d.origin[0]), float(G_d.origin[1]), float(G_d.origin[2]), float(G_d.yaw)),
            zmp_ref=p_ref,
            zmp_mod=p_star_c,
            zmp_meas=zmp,
            zmp_raw=p_star,
            com_ref=c_ref,
            com_vel_ref=cd_ref,
            com=c,
            com_vel=cd,
            com_kin=com_g,
            capture_point=cp,
            cp_margin=signed_distance(cp_hull, cp),
            fz_total=fz,
            f_r=fr_g,
            f_l=fl_g,
            tau_r=t_r,
            tau_l=t_l,
            f_ref_r=None if dist is None else dist.f_r,
            f_ref_l=None if dist is None else dist.f_l,
            tau_ref_r=None if tau_refs is None else tau_refs[0],
            tau_ref_l=None if tau_refs is None else tau_refs[1],
            alpha=None if dist is None else dist.alpha,
            landing=None if land is None else (land.dz_r, land.dz_l, land.dz_body),
            foot_r=st.feet.r,
            foot_l=st.feet.l,
            foot_mod_r=None if dist is None else rpy_of(fr.rot_r.T.dot(out.rot_r))[:2],
            foot_mod_l=None if dist is None else rpy_of(fr.rot_l.T.dot(out.rot_l))[:2],
            z_ctrl=st.z_ctrl,
            pelvis_roll=phi,
            chest=(st.chest.droll, st.chest.dpitch),
            chest_rpy=rpy_of(fm.rot_c),
            chest_rpy_ref=rpy_of(fr.rot_c),
            pelvis_rpy=(roll_b, pitch_b, yaw_b),
            pelvis_rpy_ref=rpy_of(fr.rot_b),
            gyro_bias=st.attitude.bias,
            ik_error=ik_err,
            hull=hull,
            t_estimation=t1 - t0,
            t_kinematics=t2 - t1,
            t_com_zmp=t3 - t2,
            t_posture_force=t4 - t3,
            t_ik=t5 - t4,
            t_total=t5 - t0,
        )

    # -------------------------------------------------------------- falling
    def fall_reason(self) -> str | None:
        """Why the robot is falling, or None (thresholds of :class:`Thresholds`)."""
        st = self.state
        if st.attitude is None:
            return None
        R = st.attitude.rot
        tilt = math.acos(max(-1.0, min(1.0, R[2, 2])))
        if tilt > self.thresholds.tilt_rad:
            return f"pelvis tilt {math.degrees(tilt):.0f} deg > {math.degrees(self.thresholds.tilt_rad):.0f} deg"
        m = self.log.get("cp_margin")
        if m is not None and m > self.thresholds.capture_point_m:
            return f"capture point {m * 100:.0f} cm outside the support polygon"
        return None


def _follow(out: Frames, swing: str, p_sup: np.ndarray, rot_mod: np.ndarray, w: float = 1.0) -> None:
    """Apply the support foot's modification ``rot_mod`` (a rotation about its
    sole point ``p_sup``, world frame) to the swing foot, scaled by ``w``
    (0..1) along its rotation vector."""
    dR = rot_mod if w >= 1.0 else exp_so3(w * log_so3(rot_mod))
    if swing == "r":
        out.p_r = p_sup + dR.dot(out.p_r - p_sup)
        out.rot_r = dR.dot(out.rot_r)
    else:
        out.p_l = p_sup + dR.dot(out.p_l - p_sup)
        out.rot_l = dR.dot(out.rot_l)


def gains_with(g: Gains, **kw: Any) -> Gains:
    return replace(g, **kw)
