"""The emulator core: MuJoCo state <-> wire messages, servos, pushes, terrain.

No networking here: :mod:`simrobot.service` moves these messages over Zenoh.
One :meth:`Emulator.step` advances one control tick (``dt`` seconds) in
``substeps`` physics steps, with the last joint references held by MuJoCo's
position servos (PD with torque limits, see the model's actuators).

With ``sim.plant = "realistic"`` (the default) the robot is like a real one
(:mod:`simrobot.plant`): commands act ``delay_ticks`` after the sensor tick
they answer, the body differs from the nominal model by a mismatch drawn from
the seed, the sensors have drifting biases and offsets, filters, latencies and
quantised encoders, and the motors have torque-speed limits. ``ideal`` leaves
all of that out.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import mujoco
import numpy as np

from liptrack import wire
from liptrack.config import SimConfig
from liptrack.terrain_spec import Terrain, parse_terrain
from simrobot import constants as C
from simrobot import plant as P
from simrobot.model import load_model

# MuJoCo resets the state itself after these (bad numbers): a divergence
_DIVERGED = (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL)


class PhysicsError(RuntimeError):
    """MuJoCo reported an instability (it would silently reset the state)."""


@dataclass
class Push:
    """A force (N, world frame) on the pelvis over [t_start, t_end) robot time (s)."""

    t_start: float
    t_end: float
    force: np.ndarray


def as_slice(idx: list[int] | np.ndarray) -> slice | np.ndarray:
    """``idx`` as a slice if its indices run on by one, else as an index array."""
    a = np.asarray(idx, dtype=int)
    if len(a) and np.all(np.diff(a) == 1):
        return slice(int(a[0]), int(a[-1]) + 1)
    return a


def plant_delay_ticks(cfg: SimConfig) -> int:
    """Ticks between a sensor tick and the physics its command drives (0 on the ideal plant)."""
    return cfg.realistic.delay_ticks if cfg.plant == "realistic" else 0


class Emulator:
    """One simulated robot.

    Attributes ``tick`` (ticks since reset) and ``reset_count`` tag every
    message. ``q_ref`` holds the joint references the servos track.
    """

    def __init__(self, cfg: SimConfig, reset_count: int = 0, lead: int = 0) -> None:
        """``lead``: commands are given ``lead`` ticks late, the one answering
        tick k set before stepping tick k + lead (pipelined lockstep); the
        physics is unchanged, the delay line being ``lead`` shorter. At most the
        realistic plant's ``delay_ticks``."""
        self.cfg = cfg
        self.dt = cfg.dt
        self.substeps = cfg.substeps
        self.reset_count = reset_count
        self.realistic = cfg.plant == "realistic"
        if not 0 <= lead <= plant_delay_ticks(cfg):
            raise ValueError("lead must be in [0, the realistic plant's delay_ticks]")
        self.lead = lead
        self.physics_warnings = 0
        """MuJoCo warnings of any kind since the emulator started."""
        self.physics_errors = 0
        """Divergences (the state was reset) since the emulator started."""
        self._terrain: Terrain | None = None
        self._model_seed: int | None = None
        self.mismatch: P.Mismatch | None = None
        self._sampled: tuple[tuple[int, int], wire.Sensors] | None = None
        """The last sensor sample and its (reset_count, tick): :meth:`sensors`."""
        self.model: mujoco.MjModel
        self.data: mujoco.MjData
        self.reset(terrain=cfg.terrain, seed=cfg.seed)

    # ------------------------------------------------------------------ setup
    def _build(self, terrain: Terrain, seed: int) -> None:
        m = load_model(terrain, self.cfg.model, self.cfg.slope_start_m)
        m.opt.timestep = self.dt / self.substeps
        self.mismatch = None
        if self.realistic:
            bodies = [m.body(i).name for i in range(1, m.nbody)]
            self.mismatch = P.draw_mismatch(self.cfg.realistic.mismatch, bodies, np.random.default_rng([seed, 7]))
            P.apply_mismatch(m, self.mismatch)
        self._model_seed = seed
        self.model = m
        self.data = mujoco.MjData(m)
        self._terrain = terrain
        names = wire.JOINT_NAMES
        self.qadr = np.array([m.joint(n).qposadr[0] for n in names])
        self.vadr = np.array([m.joint(n).dofadr[0] for n in names])
        self.act = np.array([m.actuator(n).id for n in names])
        self.ctrl_lo = m.actuator_ctrlrange[self.act, 0].copy()
        self.ctrl_hi = m.actuator_ctrlrange[self.act, 1].copy()

        def sensor_slice(name: str) -> slice:
            s = m.sensor(name)
            return slice(s.adr[0], s.adr[0] + s.dim[0])

        self.s_gyro = sensor_slice(C.GYRO_SENSOR)
        self.s_accel = sensor_slice(C.ACCEL_SENSOR)
        self.s_force = {s: sensor_slice(C.FORCE_SENSORS[s]) for s in C.SIDES}
        self.s_torque = {s: sensor_slice(C.TORQUE_SENSORS[s]) for s in C.SIDES}
        self.pelvis = m.body(C.ROOT_BODY).id
        self.ground_geoms = frozenset(int(g) for g in np.flatnonzero(m.geom_bodyid == 0))
        self.sole_site = {s: m.site(C.SOLE_SITES[s]).id for s in C.SIDES}
        self.key_stand = m.key(C.STAND_KEYFRAME).id
        self._cf = np.zeros(6)
        # a sole meets the ground through the geoms of its body (its two rails)
        sole_body = {m.body(C.SOLE_BODIES[s]).id: s for s in C.SIDES}
        self._side_of_sole = {g: sole_body[int(b)] for g, b in enumerate(m.geom_bodyid) if int(b) in sole_body}
        self.tau_max = m.actuator_forcerange[self.act, 1].copy()
        self.omega0 = P.no_load_speeds(names, self.cfg.realistic.actuators)
        # the per-substep paths index with slices where the indices run on
        # (views, no copies); the tick runs 5 substeps
        self._act = as_slice(self.act)
        self._vadr = as_slice(self.vadr)
        self._torque_limits = P.TorqueSpeedLimits(self.tau_max, self.omega0)
        # views into the model and data for the per-substep path (they live as
        # long as this model); None where the indices do not run on
        vadr, act = self._vadr, self._act
        self._qvel_act = self.data.qvel[vadr] if isinstance(vadr, slice) else None
        self._forcerange_act = m.actuator_forcerange[act] if isinstance(act, slice) else None

    @property
    def terrain(self) -> Terrain:
        assert self._terrain is not None
        return self._terrain

    def reset(self, terrain: str | None = None, seed: int | None = None) -> None:
        """Back to the ``stand`` keyframe; rebuild the model if the terrain changes."""
        t = parse_terrain(terrain) if terrain is not None else self.terrain
        seed = self.cfg.seed if seed is None else seed
        if self._terrain != t or (self.realistic and seed != self._model_seed):
            self._build(t, seed)  # the realistic body depends on the seed
        m, d = self.model, self.data
        if self.realistic and self.cfg.realistic.actuators.torque_speed:
            m.actuator_forcerange[self.act, 0] = -self.tau_max
            m.actuator_forcerange[self.act, 1] = self.tau_max
        mujoco.mj_resetDataKeyframe(m, d, self.key_stand)
        self.q_ref = d.ctrl[self.act].copy()
        # Let the robot settle on the floor holding the stand posture, so that
        # tick 0 is a state at rest (the keyframe is kinematic, not an equilibrium).
        for _ in range(int(round(self.cfg.settle_s / m.opt.timestep))):
            mujoco.mj_step(m, d)
        d.time = 0.0
        mujoco.mj_forward(m, d)
        self.tick = 0
        self.reset_count += 1
        self.pushes: list[Push] = []
        self.rng = np.random.default_rng(seed)
        n = self.cfg.noise
        self.gyro_bias = np.asarray(n.gyro_bias_rad_s)
        self.accel_bias = np.asarray(n.accel_bias_m_s2)
        self.force_bias = np.asarray(n.force_bias_n)
        self.torque_bias = np.asarray(n.torque_bias_nm)
        self.step_time_total = 0.0
        self.warnings_since_reset = 0
        self._warn_seen = d.warning.number.copy()
        if self.realistic:
            rc = self.cfg.realistic
            self.rng_plant = np.random.default_rng([seed, 11])
            self.delay = P.CommandDelay(rc.delay_ticks - self.lead, self.q_ref)
            self.errors = P.SensorErrors.draw(rc.sensors, self.rng_plant)
            h = m.opt.timestep
            sc = rc.sensors
            self.pipe_imu = P.SensorPipe(6, h, sc.imu_bandwidth_hz, sc.imu_latency_s)
            self.pipe_ft = P.SensorPipe(12, h, sc.ft_bandwidth_hz, sc.ft_latency_s)

            # one index (a slice where the readings lie together) gathers the
            # raw readings of a physics step
            def idx(sl: slice) -> list[int]:
                return list(range(sl.start, sl.stop))

            self._imu_idx = as_slice(idx(self.s_gyro) + idx(self.s_accel))
            ft: list[int] = []
            for side in C.SIDES:
                ft += idx(self.s_force[side]) + idx(self.s_torque[side])
            self._ft_idx = as_slice(ft)
            self._sample_sensors()
            self.q_prev: np.ndarray | None = None
        for p in self.cfg.pushes:
            self.schedule_push(np.asarray(p.force_n, float), p.duration_s, p.at_s)

    # --------------------------------------------------------------- commands
    def set_command(self, q_ref: list[float] | np.ndarray) -> None:
        """Joint references (rad, JOINT_NAMES order), clipped to the joint ranges."""
        q = np.asarray(q_ref, dtype=float)
        if q.shape != (wire.NUM_JOINTS,) or not np.all(np.isfinite(q)):
            raise ValueError("q_ref must be 29 finite numbers")
        np.clip(q, self.ctrl_lo, self.ctrl_hi, out=self.q_ref)

    def schedule_push(self, force: np.ndarray, duration_s: float, at_s: float | None = None) -> Push:
        """Push the pelvis with ``force`` (N, world) for ``duration_s`` from robot
        time ``at_s`` (default: the next tick)."""
        f = np.asarray(force, dtype=float)
        if f.shape != (3,) or not np.all(np.isfinite(f)):
            raise ValueError("force must be 3 finite numbers (N)")
        if not (np.isfinite(duration_s) and 0.0 < duration_s <= 5.0):
            raise ValueError("duration_s must be in (0, 5] s")
        t0 = self.tick * self.dt if at_s is None else float(at_s)
        p = Push(t0, t0 + duration_s, f)
        self.pushes.append(p)
        return p

    def push_force(self, t: float) -> np.ndarray:
        f = np.zeros(3)
        for p in self.pushes:
            if p.t_start <= t + 1e-9 < p.t_end:
                f += p.force
        return f

    # ------------------------------------------------------------------ step
    def _sample_sensors(self) -> None:
        """Realistic plant: feed this physics step's raw IMU and F/T readings to their pipes."""
        sd = self.data.sensordata
        self.pipe_imu.sample(sd[self._imu_idx])
        self.pipe_ft.sample(sd[self._ft_idx])

    def step(self) -> None:
        """Advance one control tick. Raises PhysicsError on a MuJoCo instability."""
        m, d = self.model, self.data
        real = self.realistic
        d.ctrl[self._act] = self.delay.push(self.q_ref) if real else self.q_ref
        torque_speed = real and self.cfg.realistic.actuators.torque_speed
        t0 = time.perf_counter()
        h = m.opt.timestep
        for i in range(self.substeps):
            t = self.tick * self.dt + i * h
            if self.pushes:
                d.xfrc_applied[self.pelvis, :3] = self.push_force(t)
            if torque_speed:
                dq = self._qvel_act if self._qvel_act is not None else d.qvel[self._vadr]
                if self._forcerange_act is not None:
                    self._torque_limits.at(dq, out=self._forcerange_act)
                else:
                    m.actuator_forcerange[self._act] = self._torque_limits.at(dq)
            mujoco.mj_step(m, d)
            if real:
                self._sample_sensors()
        if real:
            self.errors.drift(self.dt, self.rng_plant)
        if self.pushes:
            d.xfrc_applied[self.pelvis, :3] = 0.0
            tend = (self.tick + 1) * self.dt
            self.pushes = [p for p in self.pushes if p.t_end > tend + 1e-9]
        self.step_time_total += time.perf_counter() - t0
        self.tick += 1
        warn = d.warning.number.copy()
        new = warn - self._warn_seen
        if new.any():
            self._warn_seen = warn
            self.physics_warnings += int(new.sum())
            self.warnings_since_reset += int(new.sum())
        bad = [mujoco.mjtWarning(i).name for i in _DIVERGED if new[i] > 0]
        if bad or not np.all(np.isfinite(d.qacc)):
            self.physics_errors += 1
            raise PhysicsError(
                f"MuJoCo {'/'.join(bad) or 'non-finite qacc'} at tick {self.tick}: the simulation diverged"
            )

    # ---------------------------------------------------------------- sensing
    def sensors(self) -> wire.Sensors:
        """The robot's sensors now, with the configured noise and biases (and,
        on the realistic plant, drifting errors, filters, latency, quantisation).

        Sampled once per tick, as a robot's are: reading again before the
        next :meth:`step` (or reset) returns the same message. Each sample
        draws noise and, on the realistic plant, advances the encoders'
        differentiation, so a second sample of the same tick would shift the
        noise of every later tick, and an in-process loop that reads twice
        would no longer be the run the services make."""
        key = (self.reset_count, self.tick)
        if self._sampled is not None and self._sampled[0] == key:
            return self._sampled[1]
        s = self._sensors_realistic() if self.realistic else self._sensors_ideal()
        self._sampled = (key, s)
        return s

    def _sensors_ideal(self) -> wire.Sensors:
        d, n, rng = self.data, self.cfg.noise, self.rng
        nj = wire.NUM_JOINTS
        q = d.qpos[self.qadr]
        dq = d.qvel[self.vadr]
        if n.encoder_std_rad > 0:
            q = q + rng.normal(0.0, n.encoder_std_rad, nj)
            dq = dq + rng.normal(0.0, n.encoder_std_rad * 1.41421356 / self.dt, nj)
        sd = d.sensordata
        gyro = sd[self.s_gyro] + self.gyro_bias
        accel = sd[self.s_accel] + self.accel_bias
        if n.gyro_std_rad_s > 0:
            gyro = gyro + rng.normal(0.0, n.gyro_std_rad_s, 3)
        if n.accel_std_m_s2 > 0:
            accel = accel + rng.normal(0.0, n.accel_std_m_s2, 3)
        ft = {}
        for s in C.SIDES:
            # MuJoCo gives the force on the child (sole) by the parent; the
            # wire carries the wrench on the ankle by the sole: the opposite.
            f = -sd[self.s_force[s]] + self.force_bias
            tq = -sd[self.s_torque[s]] + self.torque_bias
            if n.force_std_n > 0:
                f = f + rng.normal(0.0, n.force_std_n, 3)
            if n.torque_std_nm > 0:
                tq = tq + rng.normal(0.0, n.torque_std_nm, 3)
            ft[s] = np.concatenate((f, tq)).tolist()
        return wire.Sensors(
            tick=self.tick,
            t=self.tick * self.dt,
            q=q.tolist(),
            dq=dq.tolist(),
            gyro=gyro.tolist(),
            accel=accel.tolist(),
            ft_r=ft["r"],
            ft_l=ft["l"],
            reset_count=self.reset_count,
        )

    def _sensors_realistic(self) -> wire.Sensors:
        d, n, rng, e = self.data, self.cfg.noise, self.rng, self.errors
        sc = self.cfg.realistic.sensors
        nj = wire.NUM_JOINTS
        q = d.qpos[self.qadr]
        if n.encoder_std_rad > 0:
            q = q + rng.normal(0.0, n.encoder_std_rad, nj)
        q = P.quantize(q, sc.encoder_bits)
        # the board differentiates the encoders: the first tick has no previous reading
        dq = np.zeros(nj) if self.q_prev is None else (q - self.q_prev) / self.dt
        self.q_prev = q
        imu = self.pipe_imu.read()
        gyro = imu[:3] + self.gyro_bias + e.gyro_bias
        accel = imu[3:] + self.accel_bias + e.accel_bias
        if n.gyro_std_rad_s > 0:
            gyro = gyro + rng.normal(0.0, n.gyro_std_rad_s, 3)
        if n.accel_std_m_s2 > 0:
            accel = accel + rng.normal(0.0, n.accel_std_m_s2, 3)
        raw = self.pipe_ft.read()
        ft = {}
        for i, s in enumerate(C.SIDES):
            # the wire carries the wrench on the ankle by the sole: MuJoCo's, negated
            w = -raw[6 * i : 6 * i + 6] + e.ft_offset[s]
            w[:3] += self.force_bias
            w[3:] += self.torque_bias
            if n.force_std_n > 0:
                w[:3] += rng.normal(0.0, n.force_std_n, 3)
            if n.torque_std_nm > 0:
                w[3:] += rng.normal(0.0, n.torque_std_nm, 3)
            ft[s] = w.tolist()
        return wire.Sensors(
            tick=self.tick,
            t=self.tick * self.dt,
            q=q.tolist(),
            dq=dq.tolist(),
            gyro=gyro.tolist(),
            accel=accel.tolist(),
            ft_r=ft["r"],
            ft_l=ft["l"],
            reset_count=self.reset_count,
        )

    def truth(self) -> wire.Truth:
        """Ground truth for logs and evaluation (never for the controller)."""
        m, d = self.model, self.data
        gx = gy = gz = 0.0  # ground reaction force on the robot, world (N)
        fz_sum = cx = cy = 0.0
        contact = {"r": False, "l": False}
        sole_of = self._side_of_sole
        ground = self.ground_geoms
        cf = self._cf
        con = d.contact
        # plain floats: a few contacts, where numpy's per-call cost dominates
        for i, (g1, g2, fr, pos) in enumerate(
            zip(con.geom1.tolist(), con.geom2.tolist(), con.frame.tolist(), con.pos.tolist())
        ):
            g1_ground = g1 in ground
            if not g1_ground and g2 not in ground:
                continue
            mujoco.mj_contactForce(m, d, i, cf)
            f0, f1, f2, _, _, _ = cf.tolist()
            # contact frame -> world (the frame's rows are its axes); the force
            # acts on geom2 by geom1: where the ground is geom2, the reaction
            # on the robot flips
            sign = 1.0 if g1_ground else -1.0
            fx = sign * (fr[0] * f0 + fr[3] * f1 + fr[6] * f2)
            fy = sign * (fr[1] * f0 + fr[4] * f1 + fr[7] * f2)
            fz = sign * (fr[2] * f0 + fr[5] * f1 + fr[8] * f2)
            s = sole_of.get(g2 if g1_ground else g1)
            if s is not None:
                contact[s] = True
            gx += fx
            gy += fy
            gz += fz
            if fz > 0:
                fz_sum += fz
                cx += fz * pos[0]
                cy += fz * pos[1]
        grf = [gx, gy, gz]
        cop = [cx / fz_sum, cy / fz_sum] if fz_sum > 1e-6 else None
        com = d.subtree_com[0]
        # subtree linear velocity of the root = CoM velocity (needs mj_subtreeVel)
        mujoco.mj_subtreeVel(m, d)
        com_vel = d.subtree_linvel[0]
        quat = np.empty(4)
        sole = {}
        for s in C.SIDES:
            mujoco.mju_mat2Quat(quat, d.site_xmat[self.sole_site[s]])
            sole[s] = (d.site_xpos[self.sole_site[s]].tolist(), quat.tolist())
        return wire.Truth(
            tick=self.tick,
            t=self.tick * self.dt,
            base_pos=d.qpos[0:3].tolist(),
            base_quat=d.qpos[3:7].tolist(),
            base_linvel=d.qvel[0:3].tolist(),
            base_angvel=d.qvel[3:6].tolist(),
            com=com.tolist(),
            com_vel=com_vel.tolist(),
            cop=cop,
            grf=grf,
            contact_r=contact["r"],
            contact_l=contact["l"],
            sole_pos_r=sole["r"][0],
            sole_quat_r=sole["r"][1],
            sole_pos_l=sole["l"][0],
            sole_quat_l=sole["l"][1],
            push=self.push_force(self.tick * self.dt).tolist(),
            reset_count=self.reset_count,
            physics_warnings=self.warnings_since_reset,
            physics_errors=self.physics_errors,
        )

    def mean_step_time(self) -> float:
        return self.step_time_total / max(self.tick, 1)
