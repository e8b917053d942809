"""liptrack's configuration: frozen dataclasses, loaded once from TOML.

The defaults here are the values of ``config/liptrack.toml`` (a test checks
they agree), so every service works out of the box without a file.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Literal

from liptrack.configload import ConfigError, check, load_toml
from liptrack.params import Gains, LandingParams, ParamError, ParamSet, Thresholds, get_params, validate_ranges
from liptrack.terrain_spec import parse_terrain
from liptrack.wire import BUILTIN_PATTERNS

REPO_ROOT = Path(__file__).resolve().parent.parent
DEFAULT_CONFIG_FILE = REPO_ROOT / "config" / "liptrack.toml"
CONFIG_ENV = "LIPTRACK_CONFIG"
CONNECT_ENV = "LIPTRACK_CONNECT"


@dataclass(frozen=True)
class NetworkConfig:
    """Zenoh network settings shared by every service."""

    robot: str = "hrp4c_like"
    """Robot name: keys live under ``liptrack/<robot>``."""
    endpoint: str = "tcp/127.0.0.1:7447"
    """The meeting point: every service tries to listen here (the first one
    started owns it) and connects to it (the others)."""
    connect: tuple[str, ...] = ()
    """Extra endpoints to connect to, e.g. a router on another host."""
    listen: tuple[str, ...] = ()
    """Extra endpoints to listen on (loopback only unless you add one)."""
    lowlatency: bool = False
    """Zenoh's low-latency transport (must be the same on every service)."""
    mesh: bool = False
    """Services on one host connect to each other directly (Zenoh gossip, on
    loopback), so a message takes one hop, not two through the meeting point.
    Only where every endpoint is loopback and no ``zenoh_config`` is given.
    Off by default: with it, a realtime controller stopped by Ctrl-C sometimes
    prints a Zenoh thread's panic at exit (seen in 2 of 7 ``liptrack up`` runs)."""
    zenoh_config: str | None = None
    """A Zenoh JSON5 config file applied before the settings above, or None."""

    def validate(self) -> None:
        check("/" not in self.robot and bool(self.robot), "robot", "must be a non-empty key chunk")
        for e in (self.endpoint, *self.connect, *self.listen):
            check("/" in e, "endpoint", f"{e!r} is not a Zenoh locator like tcp/127.0.0.1:7447")


@dataclass(frozen=True)
class NoiseConfig:
    """Sensor noise (standard deviations) and constant biases, SI units."""

    encoder_std_rad: float = 2e-5
    gyro_std_rad_s: float = 0.005
    gyro_bias_rad_s: tuple[float, float, float] = (0.002, -0.001, 0.0015)
    accel_std_m_s2: float = 0.05
    accel_bias_m_s2: tuple[float, float, float] = (0.02, -0.02, 0.0)
    force_std_n: float = 1.0
    torque_std_nm: float = 0.1
    force_bias_n: tuple[float, float, float] = (0.0, 0.0, 0.0)
    torque_bias_nm: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def validate(self) -> None:
        for name in ("encoder_std_rad", "gyro_std_rad_s", "accel_std_m_s2", "force_std_n", "torque_std_nm"):
            check(getattr(self, name) >= 0.0, name, "must be >= 0")

    def scaled(self, k: float) -> NoiseConfig:
        """All standard deviations and biases times ``k`` (0 = noiseless)."""
        return NoiseConfig(
            encoder_std_rad=self.encoder_std_rad * k,
            gyro_std_rad_s=self.gyro_std_rad_s * k,
            gyro_bias_rad_s=tuple(b * k for b in self.gyro_bias_rad_s),  # type: ignore[arg-type]
            accel_std_m_s2=self.accel_std_m_s2 * k,
            accel_bias_m_s2=tuple(b * k for b in self.accel_bias_m_s2),  # type: ignore[arg-type]
            force_std_n=self.force_std_n * k,
            torque_std_nm=self.torque_std_nm * k,
            force_bias_n=tuple(b * k for b in self.force_bias_n),  # type: ignore[arg-type]
            torque_bias_nm=tuple(b * k for b in self.torque_bias_nm),  # type: ignore[arg-type]
        )


@dataclass(frozen=True)
class PushConfig:
    """A push on the pelvis: force (N, world frame) from ``at_s`` for ``duration_s``."""

    at_s: float
    force_n: tuple[float, float, float]
    duration_s: float = 0.1

    def validate(self) -> None:
        check(self.at_s >= 0.0, "at_s", "must be >= 0")
        check(self.duration_s > 0.0, "duration_s", "must be > 0")


def parse_push(spec: str) -> tuple[float, tuple[float, float, float], float]:
    """``AT_S:FX,FY,FZ:DUR_S`` -> (at, force, duration)."""
    try:
        at, f, d = spec.split(":")
        fx, fy, fz = (float(v) for v in f.split(","))
        at_f, d_f = float(at), float(d)
    except ValueError:
        raise ValueError(f"push {spec!r}: expected AT_S:FX,FY,FZ:DUR_S, e.g. 3.0:0,40,0:0.1") from None
    if not all(math.isfinite(v) for v in (at_f, fx, fy, fz, d_f)) or at_f < 0 or not 0 < d_f <= 5:
        raise ValueError(f"push {spec!r}: times must be >= 0, duration in (0, 5] s, forces finite")
    return at_f, (fx, fy, fz), d_f


@dataclass(frozen=True)
class NetFaultConfig:
    """Injected trouble on the sensor topic (for reliability tests); off by default."""

    drop: float = 0.0
    delay_s: float = 0.0
    jitter_s: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0

    def validate(self) -> None:
        for n in ("drop", "duplicate", "reorder"):
            check(0.0 <= getattr(self, n) <= 0.5, n, "must be a probability in [0, 0.5]")
        check(0.0 <= self.delay_s <= 0.05, "delay_s", "must be in [0, 0.05] s")
        check(0.0 <= self.jitter_s <= self.delay_s or self.jitter_s == 0.0, "jitter_s", "must be in [0, delay_s]")


@dataclass(frozen=True)
class MismatchConfig:
    """How the emulated body differs from the nominal model the controller
    uses, drawn from the run's seed (realistic plant). A real robot's CAD masses
    are wrong by a few percent (cables, fasteners, electronics), and more in the
    trunk, which carries the computer, batteries and wiring."""

    mass_std: float = 0.05
    """Each link's mass (and inertia) is scaled by 1 + N(0, mass_std), clipped to
    +-mass_max: a relative number."""
    mass_max: float = 0.10
    trunk_com_m: float = 0.015
    """The pelvis and chest CoMs move by a random vector of length up to this, m."""
    payload_kg: float = 0.0
    """A payload fixed to the chest (e.g. a camera or battery), kg (0 = none)."""
    payload_pos_m: tuple[float, float, float] = (-0.08, 0.0, 0.25)
    """Where the payload sits in the chest frame, m."""

    def validate(self) -> None:
        check(0.0 <= self.mass_std <= 0.3, "mass_std", "must be in [0, 0.3]")
        check(0.0 <= self.mass_max <= 0.5, "mass_max", "must be in [0, 0.5]")
        check(0.0 <= self.trunk_com_m <= 0.1, "trunk_com_m", "must be in [0, 0.1] m")
        check(0.0 <= self.payload_kg <= 20.0, "payload_kg", "must be in [0, 20] kg")


@dataclass(frozen=True)
class SensorModelConfig:
    """Sensor errors beyond the white noise of ``[sim.noise]`` (realistic plant).

    The numbers stand for the sensors of a 2010-era humanoid: a MEMS rate gyro
    and accelerometer on the pelvis (turn-on bias and in-run drift as in a
    tactical-grade MEMS IMU datasheet), six-axis strain-gauge F/T sensors in the
    ankles (offset after mounting and thermal drift of a few newtons), 17-bit
    absolute joint encoders, each read by a real I/O board."""

    gyro_bias_std_rad_s: float = 0.003
    """Turn-on gyro bias per axis, drawn from the seed, rad/s (about 0.2 deg/s)."""
    gyro_bias_walk_rad_s: float = 2e-4
    """Gyro bias random walk, rad/s per sqrt(s): the bias wanders by ~1.5e-3 rad/s a minute."""
    accel_bias_std_m_s2: float = 0.03
    """Turn-on accelerometer bias per axis, m/s^2 (3 mg)."""
    ft_force_offset_std_n: float = 2.0
    """F/T force offset per axis after mounting, N."""
    ft_torque_offset_std_nm: float = 0.2
    """F/T torque offset per axis, N m."""
    ft_force_drift_n: float = 0.05
    """F/T force drift, random walk, N per sqrt(s) (about 0.4 N a minute)."""
    ft_torque_drift_nm: float = 0.005
    """F/T torque drift, random walk, N m per sqrt(s)."""
    encoder_bits: int = 17
    """Joint encoder resolution, bits per turn at the joint (0 = not quantised);
    joint velocities are then differences of quantised angles."""
    imu_latency_s: float = 0.002
    """Age of the IMU reading when the controller gets it, s (sampling at 1 kHz
    plus the board's transfer; rounded to the physics step)."""
    imu_bandwidth_hz: float = 100.0
    """First-order low-pass of the IMU's digital filter, Hz (0 = none)."""
    ft_latency_s: float = 0.001
    """Age of the F/T reading, s (1 kHz A/D, rounded to the physics step)."""
    ft_bandwidth_hz: float = 300.0
    """First-order low-pass of the F/T amplifier, Hz (0 = none)."""

    def validate(self) -> None:
        for n in (
            "gyro_bias_std_rad_s",
            "gyro_bias_walk_rad_s",
            "accel_bias_std_m_s2",
            "ft_force_offset_std_n",
            "ft_torque_offset_std_nm",
            "ft_force_drift_n",
            "ft_torque_drift_nm",
            "imu_bandwidth_hz",
            "ft_bandwidth_hz",
        ):
            check(getattr(self, n) >= 0.0, n, "must be >= 0")
        check(self.encoder_bits == 0 or 8 <= self.encoder_bits <= 24, "encoder_bits", "must be 0 or in [8, 24]")
        check(0.0 <= self.imu_latency_s <= 0.02, "imu_latency_s", "must be in [0, 0.02] s")
        check(0.0 <= self.ft_latency_s <= 0.02, "ft_latency_s", "must be in [0, 0.02] s")


@dataclass(frozen=True)
class ActuatorModelConfig:
    """The position servos' motor limits (realistic plant).

    A harmonic-drive joint of a humanoid of this size reaches 5-7 rad/s at the
    joint with no load (e.g. a 150 W brushless motor through 1:100-160); its
    torque falls with speed along the motor's voltage line. Here the torque
    available in the direction of motion falls linearly from the joint's peak
    torque (the model's ``forcerange``) at standstill to zero at the no-load
    speed, which is therefore also the joint's velocity limit. Walking needs at
    most about 2.6 rad/s (knee) and 55 N m."""

    leg_speed_rad_s: float = 6.0
    """No-load speed of the hip pitch, knee and ankle joints, rad/s."""
    hip_speed_rad_s: float = 5.0
    """No-load speed of the hip yaw and roll joints, rad/s."""
    waist_speed_rad_s: float = 4.0
    arm_speed_rad_s: float = 6.0
    """Shoulders, elbows, wrists and neck, rad/s."""
    torque_speed: bool = True
    """Apply the torque-speed line (False: only the constant torque limits)."""

    def validate(self) -> None:
        for n in ("leg_speed_rad_s", "hip_speed_rad_s", "waist_speed_rad_s", "arm_speed_rad_s"):
            check(0.5 <= getattr(self, n) <= 50.0, n, "must be in [0.5, 50] rad/s")


@dataclass(frozen=True)
class RealisticConfig:
    """The realistic plant (``sim.plant = "realistic"``): what makes the
    emulated robot like a real one. ``ideal`` leaves all of it out."""

    delay_ticks: int = 1
    """A command takes effect this many whole ticks after the sensor tick it
    answers (a real robot loses about one control period between reading its
    sensors and its servos acting on the new reference)."""
    mismatch: MismatchConfig = field(default_factory=MismatchConfig)
    sensors: SensorModelConfig = field(default_factory=SensorModelConfig)
    actuators: ActuatorModelConfig = field(default_factory=ActuatorModelConfig)

    def validate(self) -> None:
        check(0 <= self.delay_ticks <= 3, "delay_ticks", "must be in [0, 3]")


PLANTS = ("ideal", "realistic")


@dataclass(frozen=True)
class SimConfig:
    """The robot emulator."""

    mode: Literal["lockstep", "realtime"] = "lockstep"
    model: str | None = None
    """Path of the scene MJCF; None = the bundled hrp4c_like scene."""
    dt: float = 0.005
    """Control tick, s."""
    substeps: int = 5
    """Physics steps per tick (timestep = dt / substeps)."""
    terrain: str = "flat"
    """``flat``, ``slope:DEG`` (uphill along +x), ``cross:DEG`` (rising to the left) or ``rough:AMPLITUDE_M:SEED``."""
    slope_start_m: float = 0.6
    """Where a slope starts along +x, m (the robot starts at x = 0)."""
    seed: int = 0
    """Seed of the sensor noise, and of the realistic plant's model mismatch and sensor errors."""
    plant: Literal["ideal", "realistic"] = "realistic"
    """``realistic``: actuation delay, model mismatch, sensor drift and quantisation,
    motor torque-speed limits (``[sim.realistic]``); ``ideal``: none of them,
    for comparisons and regressions."""
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    realistic: RealisticConfig = field(default_factory=RealisticConfig)
    watchdog_s: float = 0.1
    """No command for this long (wall clock in realtime) -> servos hold."""
    republish_s: float = 0.05
    """Lockstep: while waiting for a command, republish the sensors this often (s)."""
    settle_s: float = 3.0
    """After a reset, simulate this long holding the stand posture before tick 0,
    so the robot starts at rest on the floor (s)."""
    status_period_s: float = 0.1
    rt_priority: int = 80
    """Realtime mode: SCHED_FIFO priority of the tick thread (1-99, 0 = none),
    where the OS permits it (else one warning)."""
    rt_cpu: int | None = 0
    """Realtime mode: pin the tick thread to this CPU (None = not pinned)."""
    spin_s: float = 0.0003
    """Realtime mode: spin this long before each deadline instead of sleeping
    (sleep overshoots by tens of microseconds or more), s."""
    publish_truth: bool = True
    pipeline: bool = True
    """With an actuation delay (``delay_ticks`` >= 1): step tick k's physics
    while the controller answers tick k's sensors (that answer acts a tick
    later anyway). Lockstep: the physics is the same as one tick at a time;
    only the two processes overlap (off, or with injected network faults: one
    tick at a time). Realtime: the answer to tick k is due at tick k+1's cutoff,
    not tick k's (off: tick k's, the delay line then holding it a tick)."""
    pushes: tuple[PushConfig, ...] = ()
    net_faults: NetFaultConfig = field(default_factory=NetFaultConfig)

    def validate(self) -> None:
        check(0.0005 <= self.dt <= 0.05, "dt", "must be in [0.0005, 0.05] s")
        check(1 <= self.substeps <= 50, "substeps", "must be in [1, 50]")
        check(0.0002 <= self.dt / self.substeps <= 0.0025, "substeps", "dt/substeps must be 0.2 to 2.5 ms")
        check(self.watchdog_s > 0.0, "watchdog_s", "must be > 0")
        check(0 <= self.rt_priority <= 99, "rt_priority", "must be in [0, 99]")
        check(self.rt_cpu is None or self.rt_cpu >= 0, "rt_cpu", "must be >= 0")
        check(0.0 <= self.spin_s <= 0.002, "spin_s", "must be in [0, 0.002] s")
        check(self.republish_s > 0.0, "republish_s", "must be > 0")

        try:
            parse_terrain(self.terrain)
        except ValueError as e:
            raise ConfigError(f"terrain: {e}") from None


@dataclass(frozen=True)
class ControllerConfig:
    """The controller daemon."""

    mode: Literal["lockstep", "realtime"] = "lockstep"
    """lockstep: each sensor message is answered, however long it takes to come;
    realtime: ticks are also supervised on absolute 5 ms deadlines (late ticks counted)."""
    dt: float = 0.005
    sensor_timeout_s: float = 0.05
    """No new sensors for this long (wall clock) -> state no_sensors, command held."""
    calibrate_s: float = 1.0
    """Standing still at start: gyro bias and attitude from the IMU, s (robot time)."""
    ramp_s: float = 1.0
    """Joint interpolation from the measured posture to the stand pattern, s."""
    settle_s: float = 2.0
    """Standing with the stabilizer before a walk may start, s."""
    autostart: str = ""
    """Built-in pattern to start once standing ("" = none)."""
    telemetry: bool = True
    rt_priority: int = 80
    """Realtime mode: SCHED_FIFO priority of the tick thread (1-99, 0 = none),
    where the OS permits it (else one warning)."""
    rt_cpu: int | None = 1
    """Realtime mode: pin the tick thread to this CPU (None = not pinned)."""
    lock_memory: bool = True
    """Realtime mode: mlockall, so the tick never waits for a page fault."""
    gains: Gains = field(default_factory=Gains)
    thresholds: Thresholds = field(default_factory=Thresholds)
    landing: LandingParams = field(default_factory=LandingParams)

    def validate(self) -> None:
        check(self.sensor_timeout_s > 0, "sensor_timeout_s", "must be > 0")
        check(0 <= self.rt_priority <= 99, "rt_priority", "must be in [0, 99]")
        check(self.rt_cpu is None or self.rt_cpu >= 0, "rt_cpu", "must be >= 0")
        check(self.calibrate_s >= 0 and self.ramp_s >= 0 and self.settle_s >= 0, "calibrate_s", "times must be >= 0")
        if self.autostart:
            check(self.autostart in BUILTIN_PATTERNS, "autostart", f"must be one of {list(BUILTIN_PATTERNS)} or empty")
        # types and ranges here; the closed loop's stability (eq. 27) is the
        # controller's own rule (controller.params.check_config, at its start)
        ps = ParamSet(self.gains, self.thresholds, self.landing)
        try:
            validate_ranges(ps, get_params(ps))
        except ParamError as e:
            raise ConfigError(f"gains: {e}") from None


@dataclass(frozen=True)
class RecorderConfig:
    folder: str = "sessions"
    """Where session files go (relative to the working directory)."""
    chunk_size: int = 4 << 20
    """Largest chunk, uncompressed bytes. The MCAP writer keeps one index entry
    (about 1 kB) per chunk in memory until the file is finished, so small chunks
    make a long session's memory grow: 64 kB chunks at 1.25 MB/s grew the
    recorder by about 80 MB an hour. Chunks are closed by ``flush_s`` first."""
    flush_s: float = 1.0
    """A chunk is closed at least this often, s: what a crash can lose."""
    compression: Literal["zstd", "lz4", "none"] = "zstd"
    scene_rate_hz: float = 20.0
    """Rate of the Foxglove 3D messages (frames, markers)."""
    nice: int = 10
    """Lower the recorder's priority by this much, so it never takes the tick's CPU (0 = no)."""

    def validate(self) -> None:
        check(4096 <= self.chunk_size <= 64 << 20, "chunk_size", "must be in [4096, 67108864] bytes")
        check(0.0 <= self.flush_s <= 60.0, "flush_s", "must be in [0, 60] s")
        check(0.0 <= self.scene_rate_hz <= 200.0, "scene_rate_hz", "must be in [0, 200] Hz")
        check(0 <= self.nice <= 19, "nice", "must be in [0, 19]")


@dataclass(frozen=True)
class DashboardConfig:
    host: str = "127.0.0.1"
    port: int = 8080
    token: str = ""
    """Write token required for actions when serving beyond loopback ($LIPTRACK_TOKEN)."""
    rate_hz: float = 30.0
    window_s: float = 8.0
    nice: int = 10
    """Lower the dashboard's priority by this much, so it never takes the tick's CPU (0 = no)."""

    def validate(self) -> None:
        check(0 < self.port < 65536, "port", "must be a TCP port")
        check(1.0 <= self.rate_hz <= 120.0, "rate_hz", "must be in [1, 120]")
        check(0 <= self.nice <= 19, "nice", "must be in [0, 19]")


@dataclass(frozen=True)
class Config:
    """Everything, as in ``config/liptrack.toml``."""

    network: NetworkConfig = field(default_factory=NetworkConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    recorder: RecorderConfig = field(default_factory=RecorderConfig)
    dashboard: DashboardConfig = field(default_factory=DashboardConfig)


def load_config(path: str | Path | None = None) -> Config:
    """Load the configuration.

    ``path`` if given, else ``$LIPTRACK_CONFIG``, else ``config/liptrack.toml``
    of this checkout if present, else the built-in defaults. ``$LIPTRACK_CONNECT``
    (comma-separated locators) adds endpoints to ``network.connect``.
    """
    if path is None:
        path = os.environ.get(CONFIG_ENV) or (DEFAULT_CONFIG_FILE if DEFAULT_CONFIG_FILE.exists() else None)
    cfg = load_toml(path, Config) if path is not None else Config()
    extra = os.environ.get(CONNECT_ENV)
    if extra:
        eps = tuple(e.strip() for e in extra.split(",") if e.strip())
        cfg = replace(cfg, network=replace(cfg.network, connect=cfg.network.connect + eps))
    return cfg
