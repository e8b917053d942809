"""The wire schema (issue 2): every message round-trips, has a JSON schema, and
bad payloads are rejected."""

import json
import math

import msgspec
import pytest
from wire_samples import sample

from liptrack import wire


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
        good.replace(b'"v":%d' % wire.SCHEMA_VERSION, b'"v":%d' % (wire.SCHEMA_VERSION + 1)),  # another version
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
