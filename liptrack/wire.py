"""The wire schema: every message liptrack puts on Zenoh, defined once.

All processes (emulator, controller, recorder, dashboard, tests, a real robot's
driver) import this module and nothing else to talk to each other. Payloads are
JSON objects encoded by msgspec; :func:`json_schema` gives the JSON Schema of
each type, which is what the MCAP recorder registers so standard tools
(Foxglove, ``mcap`` CLI) can read the same bytes.

Conventions (see ``docs/robot-interface.md``):

* Units are SI: m, s, rad, N, N m. Angles are radians.
* World frame: z up, x forward at the robot's start, right-handed.
* Quaternions are ``[w, x, y, z]``.
* Joint vectors follow :data:`JOINT_NAMES`.
* Every message carries ``v`` (the schema version) and a tick index.

This module imports only msgspec, so it is cheap to import anywhere.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal, TypeVar

import msgspec
from msgspec import Meta, Struct

SCHEMA_VERSION = 2
"""Bumped on any incompatible change of a message below (2: the emulator reports
its plant, MuJoCo warnings and divergences in Truth and SimStatus; PatternInfo;
the batch-trial worker messages are gone: batches run on Ray)."""

JOINT_NAMES: tuple[str, ...] = (
    "r_hip_yaw",
    "r_hip_roll",
    "r_hip_pitch",
    "r_knee",
    "r_ankle_pitch",
    "r_ankle_roll",
    "l_hip_yaw",
    "l_hip_roll",
    "l_hip_pitch",
    "l_knee",
    "l_ankle_pitch",
    "l_ankle_roll",
    "waist_yaw",
    "waist_pitch",
    "waist_roll",
    "neck_yaw",
    "neck_pitch",
    "r_shoulder_pitch",
    "r_shoulder_roll",
    "r_shoulder_yaw",
    "r_elbow",
    "r_wrist_yaw",
    "r_wrist_pitch",
    "l_shoulder_pitch",
    "l_shoulder_roll",
    "l_shoulder_yaw",
    "l_elbow",
    "l_wrist_yaw",
    "l_wrist_pitch",
)
"""The one joint order of every joint vector on the wire."""

NUM_JOINTS = len(JOINT_NAMES)
JOINT_INDEX: dict[str, int] = {n: i for i, n in enumerate(JOINT_NAMES)}

BUILTIN_PATTERNS: tuple[str, ...] = ("stand", "walk", "turn", "pavement")
"""Names of the controller's built-in walking patterns (``start`` actions, ``autostart``)."""

MAX_PAYLOAD_BYTES = 1 << 20
"""Payloads larger than this are dropped unread (bad input, issue 10)."""

Vec2 = Annotated[list[float], Meta(min_length=2, max_length=2)]
Vec3 = Annotated[list[float], Meta(min_length=3, max_length=3)]
Quat = Annotated[list[float], Meta(min_length=4, max_length=4)]
Wrench = Annotated[list[float], Meta(min_length=6, max_length=6)]
JointVec = Annotated[list[float], Meta(min_length=NUM_JOINTS, max_length=NUM_JOINTS)]
Tick = Annotated[int, Meta(ge=0)]


# --------------------------------------------------------------------------
# Key expressions
# --------------------------------------------------------------------------
PREFIX = "liptrack"


class Keys:
    """Key expressions of one robot, under ``liptrack/<robot>``."""

    def __init__(self, robot: str = "hrp4c_like") -> None:
        if not robot or any(c in robot for c in "/*$?#") or robot.startswith("_"):
            raise ValueError(f"robot name {robot!r} must be a non-empty key chunk not starting with '_'")
        self.robot = robot
        ns = f"{PREFIX}/{robot}"
        self.ns = ns
        self.all = f"{ns}/**"
        # emulator (or real robot driver)
        self.sensors = f"{ns}/sim/sensors"
        self.truth = f"{ns}/sim/truth"
        self.sim_status = f"{ns}/sim/status"
        self.sim_events = f"{ns}/sim/events"
        self.sim_control = f"{ns}/sim/control"
        self.alive_sim = f"{ns}/alive/sim"
        # controller
        self.command = f"{ns}/ctrl/command"
        self.telemetry = f"{ns}/ctrl/telemetry"
        self.ctrl_control = f"{ns}/ctrl/control"
        self.params = f"{ns}/ctrl/params"
        self.pattern = f"{ns}/ctrl/pattern"
        self.events = f"{ns}/ctrl/events"
        self.alive_ctrl = f"{ns}/alive/ctrl"
        # recorder, dashboard
        self.alive_recorder = f"{ns}/alive/recorder"
        self.alive_dashboard = f"{ns}/alive/dashboard"
        self.alive_all = f"{ns}/alive/*"


# --------------------------------------------------------------------------
# Robot interface: sensors in, joint references out
# --------------------------------------------------------------------------
class Sensors(Struct, kw_only=True, forbid_unknown_fields=True):
    """What the robot senses at the start of a control tick (``<ns>/sim/sensors``).

    Published once per 5 ms tick. ``tick`` counts ticks since the robot's last
    reset; ``t = tick * dt`` in s. The controller answers with a
    :class:`Command` carrying the same ``tick``.
    """

    v: int = SCHEMA_VERSION
    tick: Tick
    t: float
    """Robot time, s."""
    q: JointVec
    """Joint encoder angles, rad, in JOINT_NAMES order."""
    dq: JointVec
    """Joint velocities, rad/s (encoder differences)."""
    gyro: Vec3
    """Pelvis IMU angular velocity in the IMU (pelvis) frame, rad/s."""
    accel: Vec3
    """Pelvis IMU specific force (acceleration minus gravity) in the IMU frame,
    m/s^2: reads about [0, 0, +9.81] at rest."""
    ft_r: Wrench
    """Right ankle force/torque sensor: wrench [fx, fy, fz, tx, ty, tz] (N, N m)
    exerted on the ankle by the sole (and the ground through it), in the
    sensor frame ``r_ft``, torque about the sensor origin. Standing: fz > 0.
    It includes the weight of the sole below the sensor."""
    ft_l: Wrench
    """Left ankle force/torque sensor, as ``ft_r``."""
    reset_count: int = 0
    """Incremented at every reset of the robot, so a subscriber can tell a new
    start from a stale message."""


class Command(Struct, kw_only=True, forbid_unknown_fields=True):
    """Joint position references for one tick (``<ns>/ctrl/command``)."""

    v: int = SCHEMA_VERSION
    tick: Tick
    """The sensor tick this command answers."""
    q_ref: JointVec
    """Joint position references, rad, in JOINT_NAMES order."""
    reset_count: int = 0
    """The sensor ``reset_count`` this command answers."""


class Truth(Struct, kw_only=True, forbid_unknown_fields=True):
    """Simulator ground truth (``<ns>/sim/truth``): for logs and evaluation only.

    The controller never subscribes to it.
    """

    v: int = SCHEMA_VERSION
    tick: Tick
    t: float
    base_pos: Vec3
    """Pelvis origin in the world, m."""
    base_quat: Quat
    """Pelvis orientation, world from pelvis, [w, x, y, z]."""
    base_linvel: Vec3
    """Pelvis linear velocity in the world, m/s."""
    base_angvel: Vec3
    """Pelvis angular velocity in the pelvis frame, rad/s."""
    com: Vec3
    """Whole-body centre of mass in the world, m."""
    com_vel: Vec3
    """Centre-of-mass velocity in the world, m/s."""
    cop: Vec2 | None
    """Centre of pressure of the total ground reaction on the floor (world x, y),
    m; None without contact."""
    grf: Vec3
    """Total ground reaction force in the world, N."""
    contact_r: bool
    contact_l: bool
    sole_pos_r: Vec3
    """Right sole frame (below the ankle, on the sole's bottom) in the world, m."""
    sole_quat_r: Quat
    sole_pos_l: Vec3
    sole_quat_l: Quat
    push: Vec3
    """Push force applied to the pelvis right now, world frame, N."""
    reset_count: int = 0
    physics_warnings: int = 0
    """MuJoCo warnings (any kind) since the robot's last reset."""
    physics_errors: int = 0
    """Times the physics diverged since the emulator started: each time MuJoCo
    reset the state and the emulator reset the robot (a run with one is failed)."""


Mode = Literal["lockstep", "realtime"]


class SimStatus(Struct, kw_only=True, forbid_unknown_fields=True):
    """Emulator status (``<ns>/sim/status``), about 10 Hz and on every change."""

    v: int = SCHEMA_VERSION
    tick: Tick
    t: float
    mode: Mode
    state: Literal["waiting", "running", "watchdog"]
    """``waiting``: lockstep, no command yet for this tick; ``watchdog``:
    commands stopped, servos hold the last posture."""
    terrain: str
    dt: float
    substeps: int
    ticks_total: int
    late_commands: int
    """Realtime: ticks that reused the previous command because this tick's
    was late or missing."""
    stale_commands: int
    """Commands dropped because their tick or reset_count was not current."""
    bad_messages: int
    """Payloads that failed to decode or validate."""
    watchdog_trips: int
    reset_count: int
    step_time_s: float
    """Mean wall time of one tick's physics, s."""
    plant: str = "ideal"
    """The plant profile: ``realistic`` or ``ideal`` (``sim.plant``)."""
    physics_warnings: int = 0
    """MuJoCo warnings (any kind) since the emulator started."""
    physics_errors: int = 0
    """Divergences (the robot was reset) since the emulator started."""
    sensors_sent: int = 0
    """Sensor messages published (lockstep republishes included)."""
    sensors_republished: int = 0
    """Of those, lockstep's republishes of a tick's sensors (no command came in
    ``republish_s``): a controller sees each as a duplicate."""
    commands_applied: int = 0
    """Ticks whose physics ran with a fresh command answering their sensors."""
    ticks_without_command: int = 0
    """Ticks that ran without one (``ticks_total - commands_applied``): late,
    lost or watchdog ticks."""
    overruns: int = 0
    """Realtime: deadlines missed because a tick overran its 5 ms."""
    late_applied: int = 0
    """Realtime: commands that arrived after their tick's cutoff and were
    applied at the next tick (a servo keeps the newest reference it has)."""
    publish_lag_hist: list[int] = []
    """Realtime: how late each tick's sensors were published after the tick's
    absolute deadline, counted in the bins of
    :data:`liptrack.maths.timing_hist.EDGES_MS` since the emulator started
    (the tick's own jitter, as the robot sees it)."""
    command_latency_hist: list[int] = []
    """Realtime: from a tick's sensors published to the command answering them
    received, in the same bins (late commands included; lost ones not)."""


class Event(Struct, kw_only=True, forbid_unknown_fields=True):
    """Something worth a line in the log (``<ns>/sim/events``, ``<ns>/ctrl/events``)."""

    v: int = SCHEMA_VERSION
    source: str
    kind: str
    message: str
    tick: int = 0
    t: float = 0.0
    data: dict[str, Any] = {}


class SimControlRequest(Struct, kw_only=True, forbid_unknown_fields=True):
    """Request to the emulator's queryable ``<ns>/sim/control``.

    ``op``: ``status``; ``reset`` (optionally with ``terrain``, ``seed``);
    ``push`` (``force`` N world frame and ``duration_s``, starting at the next
    tick, or at robot time ``at_s``); ``terrain`` (``terrain``; resets the
    robot).
    """

    op: Literal["status", "reset", "push", "terrain"]
    v: int = SCHEMA_VERSION
    terrain: str | None = None
    seed: int | None = None
    force: Vec3 | None = None
    duration_s: float | None = None
    at_s: float | None = None


class SimControlReply(Struct, kw_only=True):
    ok: bool
    error: str | None = None
    status: SimStatus | None = None
    v: int = SCHEMA_VERSION


# --------------------------------------------------------------------------
# Controller
# --------------------------------------------------------------------------
CtrlState = Literal["idle", "calibrating", "standing", "walking", "fallen", "no_sensors"]


class Telemetry(Struct, kw_only=True, forbid_unknown_fields=True):
    """Every internal signal of one controller tick (``<ns>/ctrl/telemetry``).

    Ground-frame quantities (Fig. 8) are in the ground frame of this tick:
    x forward along the support foot (double support: the mean heading),
    origin on the sole (double support: the soles' midpoint). ``ground``
    places that frame in the pattern's world (x, y, z m, yaw rad), and
    ``world_from_pattern`` places the pattern in the session's world.
    """

    v: int = SCHEMA_VERSION
    tick: Tick
    t: float
    reset_count: int = 0
    state: str
    reason: str | None = None
    stabilizer: bool
    pattern: str | None = None
    pattern_t: float = 0.0
    pattern_duration: float = 0.0
    support: str
    zmp_ref: Vec2
    zmp_mod: Vec2
    """p^d*, the modified ZMP of eq. (26) (clipped to the support polygon)."""
    zmp_meas: Vec2 | None
    com_ref: Vec2
    com: Vec2
    com_vel_ref: Vec2
    com_vel: Vec2
    capture_point: Vec2
    cp_margin: float
    """Distance of the capture point outside the support polygon, m (negative inside)."""
    hull: list[Vec2]
    """Support polygon, ground frame."""
    f_ref_r: Vec3 | None
    f_ref_l: Vec3 | None
    f_r: Vec3
    f_l: Vec3
    tau_ref_r: Vec3 | None
    """Right foot torque target (eq. 6/10-13), sole frame, about the sole point, N m."""
    tau_ref_l: Vec3 | None
    tau_r: Vec3
    tau_l: Vec3
    alpha: float | None
    foot_r: Vec2
    """Right foot damping outputs (dphi, dtheta), rad (eqs. 16-17)."""
    foot_l: Vec2
    z_ctrl: float
    """Force difference control output, m (eq. 18)."""
    pelvis_roll_ctrl: float
    """phi_ctrl of eq. (21), rad."""
    chest_mod: Vec2
    """Chest posture modification (dphi_C, dtheta_C), rad (eqs. 1-2)."""
    chest_rpy: Vec3
    chest_rpy_ref: Vec3
    pelvis_rpy: Vec3
    """Estimated pelvis roll, pitch, yaw (Kalman filter), rad."""
    pelvis_rpy_ref: Vec3
    landing: Vec3 | None
    gyro_bias: Vec3
    K: Vec3
    params_version: int
    ground: Quat
    world_from_pattern: Vec3
    compute_s: float
    """Wall time of this tick's computation, s."""
    timing: dict[str, float]
    latency_s: float
    """Sensor message arrival to command publication, s."""
    late_ticks: int
    stale_sensors: int
    duplicate_sensors: int
    bad_messages: int
    sensor_gaps: int


class Landing(Struct, kw_only=True, forbid_unknown_fields=True):
    """One planned footstep of a pattern: where and when a swing foot lands."""

    v: int = SCHEMA_VERSION
    side: Literal["right", "left"]
    pos: Vec2
    """Sole point (x, y) in the pattern frame, m."""
    yaw: float
    """Sole heading in the pattern frame, rad."""
    k: int
    """Pattern sample at which it lands (the single support before it ends)."""


PATTERN_INFO_MAX_SAMPLES = 12000
"""A longer pattern is sent every ``stride``-th sample, so the message stays
well under :data:`MAX_PAYLOAD_BYTES`."""


class PatternInfo(Struct, kw_only=True, forbid_unknown_fields=True):
    """A walking pattern as the controller starts it (``<ns>/ctrl/pattern``).

    What evaluation needs to judge the walk from the emulator's truth: the
    pattern's CoM, ZMP and footsteps in the pattern frame, and where the
    controller places that frame in its world (``world_from_pattern``, the
    same as in :class:`Telemetry`). Sample ``i`` is played at sensor tick
    ``tick + i * stride``. Published once per pattern start.
    """

    v: int = SCHEMA_VERSION
    tick: Tick
    """Sensor tick at which the pattern's sample 0 is played."""
    reset_count: int = 0
    name: str
    dt: float
    """Time between the pattern's samples, s."""
    n: int
    """Number of samples of the pattern (before striding)."""
    stride: int = 1
    world_from_pattern: Vec3
    """The pattern frame in the controller's world: x, y (m), yaw (rad). The
    controller's world is the frame of its first (stand) pattern, which the
    robot's start pose defines."""
    com: list[Vec3]
    """Reference CoM in the pattern frame, m, every ``stride``-th sample."""
    zmp: list[Vec2]
    """Reference ZMP in the pattern frame, m."""
    support: list[int]
    """0 double, 1 right, 2 left support."""
    feet0: list[Vec2]
    """Right and left sole points (x, y) at sample 0, pattern frame, m."""
    landings: list[Landing]


class CtrlStatus(Struct, kw_only=True):
    state: str
    reason: str | None = None
    stabilizer: bool = True
    pattern: str | None = None
    pattern_t: float = 0.0
    pattern_duration: float = 0.0
    tick: int = 0
    params_version: int = 0
    ticks_total: int = 0
    sim_alive: bool = False
    memory: dict[str, float] = {}
    """The controller process's memory figures (``liptrack.memstats``): kB and counts."""
    v: int = SCHEMA_VERSION


class CtrlControlRequest(Struct, kw_only=True, forbid_unknown_fields=True):
    """Request to the controller's queryable ``<ns>/ctrl/control``.

    ``op``: ``status``; ``start`` (``pattern``: a built-in name, or
    ``pattern_file``: a path on the controller's host, or ``pattern_csv``: the
    file's text; ``overrides``: gait parameters such as ``steps``);
    ``stop`` (stand at the next double support); ``stabilizer`` (``on``);
    ``reset`` (back to idle: recalibrate and stand up again).
    """

    op: Literal["status", "start", "stop", "stabilizer", "reset"]
    v: int = SCHEMA_VERSION
    pattern: str | None = None
    pattern_file: str | None = None
    pattern_csv: str | None = None
    overrides: dict[str, float] | None = None
    on: bool | None = None


class CtrlControlReply(Struct, kw_only=True):
    ok: bool
    error: str | None = None
    status: CtrlStatus | None = None
    v: int = SCHEMA_VERSION


MESSAGE_TYPES: tuple[type[Struct], ...] = (
    Sensors,
    Command,
    Truth,
    SimStatus,
    Event,
    SimControlRequest,
    SimControlReply,
    Telemetry,
    Landing,
    PatternInfo,
    CtrlStatus,
    CtrlControlRequest,
    CtrlControlReply,
)
"""Every message type; the round-trip test walks this."""


# --------------------------------------------------------------------------
# Encoding and validation
# --------------------------------------------------------------------------
class WireError(ValueError):
    """A payload that is not a valid message of the expected type."""


_encoder = msgspec.json.Encoder()
_decoders: dict[type, msgspec.json.Decoder] = {}

T = TypeVar("T", bound=Struct)


def encode(msg: Struct) -> bytes:
    """Encode a message to JSON bytes."""
    return _encoder.encode(msg)


def _finite(x: Any, path: str) -> None:
    """Raise WireError if any number in ``x`` is NaN or infinite."""
    if isinstance(x, float):
        if not math.isfinite(x):
            raise WireError(f"non-finite number at {path}")
    elif isinstance(x, list):
        try:
            ok = math.isfinite(math.fsum(x))
        except (TypeError, OverflowError, ValueError):
            ok = False
        if not ok:
            for i, e in enumerate(x):
                _finite(e, f"{path}[{i}]")
            if any(isinstance(e, float) for e in x):
                # fsum overflowed on finite values: absurd magnitudes
                raise WireError(f"numbers out of range at {path}")
    elif isinstance(x, Struct):
        for f in x.__struct_fields__:
            v = getattr(x, f)
            if isinstance(v, float | list | Struct | dict):
                _finite(v, f"{path}.{f}")
    elif isinstance(x, dict):
        for k, e in x.items():
            _finite(e, f"{path}.{k}")


def decode(payload: bytes | bytearray | memoryview, type_: type[T]) -> T:
    """Decode and validate a payload as ``type_``.

    Raises :class:`WireError` for anything that is not a valid message: bad
    JSON, wrong fields or lengths, a different schema version, non-finite
    numbers, or a payload over :data:`MAX_PAYLOAD_BYTES`.
    """
    if len(payload) > MAX_PAYLOAD_BYTES:
        raise WireError(f"payload of {len(payload)} bytes is over {MAX_PAYLOAD_BYTES}")
    dec = _decoders.get(type_)
    if dec is None:
        dec = _decoders[type_] = msgspec.json.Decoder(type_)
    try:
        msg = dec.decode(payload)
    except (msgspec.DecodeError, msgspec.ValidationError) as e:
        raise WireError(f"{type_.__name__}: {e}") from None
    if getattr(msg, "v", SCHEMA_VERSION) != SCHEMA_VERSION:
        raise WireError(f"{type_.__name__}: schema version {msg.v}, expected {SCHEMA_VERSION}")
    _finite(msg, type_.__name__)
    return msg


def json_schema(type_: type[Struct]) -> dict[str, Any]:
    """JSON Schema (draft 2020-12) of a message type, self-contained."""
    (schema,), components = msgspec.json.schema_components([type_])
    schema = dict(schema)
    if components:
        schema["$defs"] = components
        # msgspec refers to "#/$defs/X" by default
    return _inline_ref(schema, components)


def _inline_ref(schema: dict[str, Any], components: dict[str, Any]) -> dict[str, Any]:
    ref = schema.get("$ref")
    if ref and ref.startswith("#/$defs/"):
        name = ref.split("/")[-1]
        out = dict(components[name])
        out["title"] = name
        if len(components) > 1:
            out["$defs"] = components
        return out
    return schema
