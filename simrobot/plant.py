"""The realistic plant: what makes the emulated robot like a real one.

Pure numpy state and functions, except :func:`apply_mismatch`, which edits a
MuJoCo model. The emulator (:mod:`simrobot.emulator`) uses them when
``sim.plant = "realistic"``; the configuration, its units and the hardware the
numbers stand for are in :mod:`liptrack.config` (``RealisticConfig``) and
``docs/robot-interface.md``.

* :class:`CommandDelay`: a command takes effect a whole number of ticks after
  the sensor tick it answers.
* :class:`Mismatch`: link masses, trunk CoMs and a payload that differ from
  the nominal model the controller keeps, drawn from the seed.
* :class:`SensorErrors`: turn-on biases and offsets drawn from the seed, and
  their random-walk drift; :class:`SensorPipe`: each sensor's low-pass and
  latency at the physics step; :func:`quantize`: encoder resolution.
* :func:`torque_speed_range`: the motors' torque-speed line.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from liptrack.config import ActuatorModelConfig, MismatchConfig, SensorModelConfig

TRUNK_BODIES = ("pelvis", "chest")
"""Bodies whose CoM the mismatch moves (the trunk's two links)."""

PAYLOAD_BODY = "chest"


# ------------------------------------------------------------------ actuation
class CommandDelay:
    """A FIFO of joint references: what goes in at tick k comes out at tick k + delay.

    ``push(q)`` gives the reference that drives the physics during this tick.
    With ``delay = 0`` that is ``q`` itself.
    """

    def __init__(self, delay_ticks: int, q_hold: np.ndarray) -> None:
        if not 0 <= delay_ticks <= 10:
            raise ValueError("delay_ticks must be in [0, 10]")
        self.delay = delay_ticks
        self._q: deque[np.ndarray] = deque(q_hold.copy() for _ in range(delay_ticks))

    def push(self, q_ref: np.ndarray) -> np.ndarray:
        self._q.append(np.array(q_ref, dtype=float))
        return self._q.popleft()


class TorqueSpeedLimits:
    """The torque the motors can give at joint speeds ``dq`` (rad/s).

    In the direction of motion the torque falls linearly from ``tau_max`` at
    standstill to zero at the no-load speed ``omega0``; against the motion
    (braking) the full ``tau_max`` is available. So ``|dq|`` cannot exceed
    ``omega0`` under the motor's own power.

    ``at(dq)`` gives an ``(n, 2)`` array of (lower, upper) limits (N m), the
    layout of MuJoCo's ``actuator_forcerange``, without allocating (it runs
    every physics step). With ``r = dq / omega0``, the upper limit is
    ``tau_max * clip(1 - r, 0, 1)`` and the lower ``-tau_max * clip(1 + r, 0,
    1)``. The array is reused: copy it to keep it.
    """

    def __init__(self, tau_max: np.ndarray, omega0: np.ndarray) -> None:
        self.tau_max = np.asarray(tau_max, dtype=float).copy()
        self.omega0 = np.asarray(omega0, dtype=float).copy()
        n = len(self.tau_max)
        self._r = np.empty(n)
        self._x = np.empty((n, 2))
        # columns (lower, upper): 1 + r and 1 - r (computed as 1 + (-r): the
        # same rounding), clipped to [0, 1], times -tau_max and tau_max
        self._sign = np.array([[1.0, -1.0]])
        self._tau = np.stack((-self.tau_max, self.tau_max), axis=1)
        self.out = np.empty((n, 2))

    def at(self, dq: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """The limits at ``dq``, written into ``out`` (for example a view of
        ``actuator_forcerange``) or else into the reused ``self.out``."""
        r, x = self._r, self._x
        out = self.out if out is None else out
        # six ufuncs on both columns at once (np.clip's Python wrapper costs
        # more than the two it stands for)
        np.divide(dq, self.omega0, out=r)
        np.multiply(r[:, None], self._sign, out=x)
        np.add(1.0, x, out=x)
        np.maximum(x, 0.0, out=x)
        np.minimum(x, 1.0, out=x)
        np.multiply(x, self._tau, out=out)
        return out


def no_load_speeds(joint_names: tuple[str, ...], cfg: ActuatorModelConfig) -> np.ndarray:
    """No-load speed (rad/s) of each joint, by its group."""
    out = np.empty(len(joint_names))
    for i, n in enumerate(joint_names):
        if n.endswith(("hip_yaw", "hip_roll")):
            out[i] = cfg.hip_speed_rad_s
        elif n.endswith(("hip_pitch", "knee", "ankle_pitch", "ankle_roll")):
            out[i] = cfg.leg_speed_rad_s
        elif n.startswith("waist"):
            out[i] = cfg.waist_speed_rad_s
        else:
            out[i] = cfg.arm_speed_rad_s
    return out


# ------------------------------------------------------------ model mismatch
@dataclass(frozen=True)
class Mismatch:
    """The emulated body's difference from the nominal model."""

    mass_scale: dict[str, float]
    """Body name -> factor on its mass and inertia."""
    com_offset_m: dict[str, tuple[float, float, float]]
    """Body name -> CoM offset in the body frame, m."""
    payload_kg: float = 0.0
    payload_pos_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """In the chest frame, m."""

    def as_dict(self) -> dict[str, object]:
        return {
            "mass_scale": {k: round(v, 5) for k, v in self.mass_scale.items()},
            "com_offset_m": {k: [round(x, 5) for x in v] for k, v in self.com_offset_m.items()},
            "payload_kg": self.payload_kg,
            "payload_pos_m": list(self.payload_pos_m),
        }


def draw_mismatch(cfg: MismatchConfig, bodies: list[str], rng: np.random.Generator) -> Mismatch:
    """Scale factors for ``bodies`` and trunk CoM offsets (uniform in a ball)."""
    scale = {}
    for b in bodies:
        scale[b] = float(1.0 + np.clip(rng.normal(0.0, cfg.mass_std), -cfg.mass_max, cfg.mass_max))
    off = {}
    for b in TRUNK_BODIES:
        v = rng.normal(size=3)
        v *= cfg.trunk_com_m * rng.uniform() ** (1 / 3) / max(np.linalg.norm(v), 1e-12)
        off[b] = (float(v[0]), float(v[1]), float(v[2]))
    return Mismatch(scale, off, cfg.payload_kg, tuple(float(x) for x in cfg.payload_pos_m))  # type: ignore[arg-type]


def apply_mismatch(model: object, mm: Mismatch) -> None:
    """Edit a compiled MuJoCo model in place: masses, inertias, trunk CoMs, payload."""
    import mujoco

    m = model  # mujoco.MjModel
    for name, s in mm.mass_scale.items():
        b = m.body(name).id  # type: ignore[attr-defined]
        m.body_mass[b] *= s  # type: ignore[attr-defined]
        m.body_inertia[b] *= s  # type: ignore[attr-defined]
    for name, d in mm.com_offset_m.items():
        b = m.body(name).id  # type: ignore[attr-defined]
        m.body_ipos[b] += np.asarray(d)  # type: ignore[attr-defined]
    if mm.payload_kg > 0.0:
        b = m.body(PAYLOAD_BODY).id  # type: ignore[attr-defined]
        m0, c0 = float(m.body_mass[b]), m.body_ipos[b].copy()  # type: ignore[attr-defined]
        p = np.asarray(mm.payload_pos_m)
        mt = m0 + mm.payload_kg
        c = (m0 * c0 + mm.payload_kg * p) / mt
        # inertia about the new CoM, principal axes kept (the body's box is axis-aligned)
        d0, dp = c0 - c, p - c
        par = lambda mass, r: mass * (np.dot(r, r) - r * r)  # noqa: E731 (diagonal of the parallel-axis term)
        m.body_inertia[b] = m.body_inertia[b] + par(m0, d0) + par(mm.payload_kg, dp)  # type: ignore[attr-defined]
        m.body_mass[b] = mt  # type: ignore[attr-defined]
        m.body_ipos[b] = c  # type: ignore[attr-defined]
    data = mujoco.MjData(m)
    mujoco.mj_setConst(m, data)


# -------------------------------------------------------------------- sensors
@dataclass
class SensorErrors:
    """Biases and offsets of the realistic sensors, drifting as random walks."""

    gyro_bias: np.ndarray
    """rad/s (3,)"""
    accel_bias: np.ndarray
    """m/s^2 (3,)"""
    ft_offset: dict[str, np.ndarray]
    """Side -> wrench offset (6,), N and N m, in the sensor frame."""
    cfg: SensorModelConfig = field(repr=False, default_factory=SensorModelConfig)
    _walk: tuple[np.ndarray, np.ndarray, np.ndarray, list[tuple[np.ndarray, np.ndarray]]] | None = field(
        default=None, init=False, repr=False, compare=False
    )
    """The random walks' scales, buffers and targets, built at the first drift.
    The targets are views of the arrays above, moved in place: an array put in
    place of one of them (not written into) would not drift."""

    @staticmethod
    def draw(cfg: SensorModelConfig, rng: np.random.Generator) -> SensorErrors:
        ft = {}
        for s in ("r", "l"):
            ft[s] = np.concatenate(
                (rng.normal(0.0, cfg.ft_force_offset_std_n, 3), rng.normal(0.0, cfg.ft_torque_offset_std_nm, 3))
            )
        return SensorErrors(
            rng.normal(0.0, cfg.gyro_bias_std_rad_s, 3), rng.normal(0.0, cfg.accel_bias_std_m_s2, 3), ft, cfg
        )

    def drift(self, dt: float, rng: np.random.Generator) -> None:
        """Advance the random walks by ``dt`` seconds."""
        if self._walk is None:
            self._prepare_walk()
        assert self._walk is not None
        scale, step, z, parts = self._walk
        if not parts:
            return
        # one draw for all the walks, in the order they were drawn one by one
        # (the same numbers: Generator.normal(0, s) is s times a standard normal)
        np.multiply(scale, math.sqrt(dt), out=step)
        rng.standard_normal(out=z)
        z *= step
        for target, part in parts:
            target += part

    def _prepare_walk(self) -> None:
        c = self.cfg
        walks = [(self.gyro_bias, c.gyro_bias_walk_rad_s)]
        for s in ("r", "l"):
            walks += [(self.ft_offset[s][:3], c.ft_force_drift_n), (self.ft_offset[s][3:], c.ft_torque_drift_nm)]
        walks = [(v, sd) for v, sd in walks if sd > 0]
        scale = np.repeat([sd for _, sd in walks], 3)
        z = np.empty(len(scale))
        parts = [(v, z[3 * i : 3 * i + 3]) for i, (v, _) in enumerate(walks)]
        self._walk = (scale, np.empty(len(scale)), z, parts)


def quantize(q: np.ndarray, bits: int) -> np.ndarray:
    """Joint angles (rad) read by an encoder of ``bits`` bits per turn (0: as is)."""
    if bits <= 0:
        return q
    lsb = 2.0 * math.pi / (1 << bits)
    return np.round(q / lsb) * lsb


class SensorPipe:
    """One sensor's first-order low-pass and latency, sampled every physics step.

    ``sample(x)`` after every physics step; ``read()`` gives the filtered value
    ``latency`` steps old (the newest if 0).
    """

    def __init__(self, dim: int, step_s: float, bandwidth_hz: float, latency_s: float) -> None:
        self.a = 1.0 - math.exp(-2.0 * math.pi * bandwidth_hz * step_s) if bandwidth_hz > 0 else 1.0
        self.lag = int(round(latency_s / step_s))
        self.y = np.zeros(dim)
        self._tmp = np.zeros(dim)
        self._ring = np.zeros((self.lag + 1, dim))
        self._n = self.lag + 1
        self._i = 0
        self._primed = False

    def reset(self, x: np.ndarray) -> None:
        self.y[:] = x
        self._ring[:] = x
        self._primed = True

    def sample(self, x: np.ndarray) -> None:
        if not self._primed:
            self.reset(x)
        y = self.y
        if self.a == 1.0:
            y[:] = x
        else:
            tmp = self._tmp
            np.subtract(x, y, out=tmp)
            tmp *= self.a
            y += tmp
        self._i = self._i + 1 if self._i + 1 < self._n else 0
        self._ring[self._i] = y

    def read(self) -> np.ndarray:
        return self._ring[(self._i - self.lag) % len(self._ring)].copy()
