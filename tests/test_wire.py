"""The wire schema (issue 2): every message round-trips, has a JSON schema, and
bad payloads are rejected."""

import json
import math

import msgspec
import pytest

from controller import wire


def sample(t: type) -> msgspec.Struct:
    n = wire.NUM_JOINTS
    z3, z2, z4, z6 = [0.1, 0.2, 0.3], [0.1, 0.2], [1.0, 0.0, 0.0, 0.0], [1.0, 2.0, 3.0, 0.1, 0.2, 0.3]
    if t is wire.Sensors:
        return wire.Sensors(tick=5, t=0.025, q=[0.1] * n, dq=[0.0] * n, gyro=z3, accel=[0, 0, 9.81], ft_r=z6, ft_l=z6)
    if t is wire.Command:
        return wire.Command(tick=5, q_ref=[0.2] * n, reset_count=1)
    if t is wire.Truth:
        return wire.Truth(
            tick=1,
            t=0.005,
            base_pos=z3,
            base_quat=z4,
            base_linvel=z3,
            base_angvel=z3,
            com=z3,
            com_vel=z3,
            cop=z2,
            grf=z3,
            contact_r=True,
            contact_l=False,
            sole_pos_r=z3,
            sole_quat_r=z4,
            sole_pos_l=z3,
            sole_quat_l=z4,
            push=z3,
        )
    if t is wire.SimStatus:
        return wire.SimStatus(
            tick=1,
            t=0.005,
            mode="lockstep",
            state="running",
            terrain="flat",
            dt=0.005,
            substeps=5,
            ticks_total=1,
            late_commands=0,
            stale_commands=0,
            bad_messages=0,
            watchdog_trips=0,
            reset_count=1,
            step_time_s=1e-4,
        )
    if t is wire.Event:
        return wire.Event(source="sim", kind="push", message="hi", data={"a": 1})
    if t is wire.SimControlRequest:
        return wire.SimControlRequest(op="push", force=z3, duration_s=0.1)
    if t is wire.SimControlReply:
        return wire.SimControlReply(ok=True, status=sample(wire.SimStatus))
    if t is wire.Telemetry:
        return wire.Telemetry(
            tick=1,
            t=0.005,
            state="standing",
            stabilizer=True,
            support="double",
            zmp_ref=z2,
            zmp_mod=z2,
            zmp_meas=None,
            com_ref=z2,
            com=z2,
            com_vel_ref=z2,
            com_vel=z2,
            capture_point=z2,
            cp_margin=-0.05,
            hull=[z2, z2, z2],
            f_ref_r=z3,
            f_ref_l=None,
            f_r=z3,
            f_l=z3,
            tau_ref_r=z3,
            tau_ref_l=None,
            tau_r=z3,
            tau_l=z3,
            alpha=0.5,
            foot_r=z2,
            foot_l=z2,
            z_ctrl=0.0,
            pelvis_roll_ctrl=0.0,
            chest_mod=z2,
            chest_rpy=z3,
            chest_rpy_ref=z3,
            pelvis_rpy=z3,
            pelvis_rpy_ref=z3,
            landing=None,
            gyro_bias=z3,
            K=z3,
            params_version=0,
            ground=[0, 0, 0, 0],
            world_from_pattern=z3,
            compute_s=1e-4,
            timing={"ik": 1e-5},
            latency_s=1e-4,
            late_ticks=0,
            stale_sensors=0,
            duplicate_sensors=0,
            bad_messages=0,
            sensor_gaps=0,
        )
    if t is wire.CtrlStatus:
        return wire.CtrlStatus(state="walking", pattern="walk")
    if t is wire.CtrlControlRequest:
        return wire.CtrlControlRequest(op="start", pattern="walk", overrides={"steps": 4})
    if t is wire.CtrlControlReply:
        return wire.CtrlControlReply(ok=False, error="no", status=sample(wire.CtrlStatus))
    if t is wire.Push:
        return wire.Push(at_s=2.5, force=[0.0, 40.0, 0.0], duration_s=0.1)
    if t is wire.TrialRequest:
        return wire.TrialRequest(
            id="t1", scenario="walk", overrides={"steps": 4.0}, pushes=[sample(wire.Push)], gains={"k_c": 4.0}
        )
    if t is wire.TrialResult:
        return wire.TrialResult(fell=False, steps_completed=4, distance_m=0.9, zmp_rms_m=None)
    if t is wire.TrialReply:
        return wire.TrialReply(id="t1", ok=True, worker="w1", host="b", result=sample(wire.TrialResult))
    if t is wire.WorkerInfo:
        return wire.WorkerInfo(name="w1", host="b", slots=2, busy=1)
    raise AssertionError(f"no sample for {t}")


@pytest.mark.parametrize("t", wire.MESSAGE_TYPES, ids=lambda t: t.__name__)
def test_roundtrip_and_schema(t):
    m = sample(t)
    b = wire.encode(m)
    assert wire.decode(b, t) == m
    obj = json.loads(b)
    assert obj["v"] == wire.SCHEMA_VERSION
    schema = wire.json_schema(t)
    assert schema["type"] == "object" and set(obj) <= set(schema["properties"])
    json.dumps(schema)  # serialisable for MCAP


def test_every_message_type_is_listed():
    structs = {
        v
        for v in vars(wire).values()
        if isinstance(v, type) and issubclass(v, msgspec.Struct) and v.__module__ == wire.__name__
    }
    assert structs == set(wire.MESSAGE_TYPES)


def test_joint_order_unique_and_complete():
    assert len(set(wire.JOINT_NAMES)) == wire.NUM_JOINTS == 29
    assert all(wire.JOINT_INDEX[n] == i for i, n in enumerate(wire.JOINT_NAMES))


def test_keys_are_under_the_robot_namespace():
    k = wire.Keys("r2")
    keys = [v for n, v in vars(k).items() if isinstance(v, str) and n not in ("robot", "ns")]
    assert all(v.startswith("liptrack/r2/") for v in keys)
    assert len(set(keys)) == len(keys)
    for bad in ("", "a/b", "x*", "_workers"):
        with pytest.raises(ValueError):
            wire.Keys(bad)


def test_worker_keys_beside_the_robots():
    w = wire.WorkerKeys("hostb")
    assert w.trial.startswith(wire.WORKERS_NS + "/") and w.alive.startswith(wire.WORKERS_NS + "/alive/")
    assert wire.WorkerKeys.name_of_alive(w.alive) == "hostb"
    # no robot's namespace can contain a worker key
    assert not wire.WORKERS_NS.startswith(wire.Keys("r2").ns)
    for bad in ("", "a/b", "x*"):
        with pytest.raises(ValueError):
            wire.WorkerKeys(bad)


good = wire.encode(sample(wire.Sensors))


@pytest.mark.parametrize(
    "payload",
    [
        b"",
        b"\x00\xff\xfe",
        b"{",
        good[:-10],
        b"[]",
        b'{"v":1}',
        good.replace(b'"v":1', b'"v":2'),
        good.replace(b'"tick":5', b'"tick":-1'),
        good.replace(b'"t":0.025', b'"t":1e999'),
        good.replace(b'"t":0.025', b'"t":NaN'),
        good.replace(b'"gyro":[0.1,0.2,0.3]', b'"gyro":[0.1,0.2]'),
        good.replace(b'"gyro":[0.1,0.2,0.3]', b'"gyro":["a",0.2,0.3]'),
        good.replace(b'"tick":5', b'"tick":5,"extra":1'),
        b'{"v":1,' + b" " * (wire.MAX_PAYLOAD_BYTES + 1) + b"}",
    ],
)
def test_bad_payloads_rejected(payload):
    with pytest.raises(wire.WireError):
        wire.decode(payload, wire.Sensors)


def test_nan_cannot_be_encoded_into_a_valid_message():
    m = sample(wire.Sensors)
    m.t = math.nan
    with pytest.raises(wire.WireError):
        wire.decode(wire.encode(m), wire.Sensors)
