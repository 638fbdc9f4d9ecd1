"""Wire format: golden bytes, hand-written maps, JSON rule, and rejection of bad payloads."""

from __future__ import annotations

import base64
import json
import math
from pathlib import Path

import msgpack
import numpy as np
import pytest

from rg_common import codec
from rg_common import messages as m
from rg_common.errors import MessageError
from rg_common.hand import JOINT_NAMES
from tests.common.examples import BINARY_KINDS, EXAMPLES, IDENT_MAP, POSE_MAP

GOLDEN = Path(__file__).resolve().parent.parent / "golden"
CLASSES = {cls.KIND: cls for cls in m.ALL_MESSAGES}


def test_every_message_type_has_an_example():
    assert set(EXAMPLES) == set(CLASSES)


@pytest.mark.parametrize("kind", sorted(EXAMPLES))
def test_golden_bytes_do_not_drift(kind):
    msg, wire_map = EXAMPLES[kind]
    golden = (GOLDEN / f"{kind}.msgpack").read_bytes()
    assert codec.encode(msg) == golden, "wire format changed: bump SCHEMA_VERSION and regenerate on purpose"
    assert msgpack.unpackb(golden) == wire_map
    assert codec.decode(CLASSES[kind], golden) == msg


@pytest.mark.parametrize("kind", sorted(EXAMPLES))
def test_plain_client_maps_decode(kind):
    """Maps built by a client that knows only the contract (no schema field) decode."""
    msg, wire_map = EXAMPLES[kind]
    plain = {k: v for k, v in wire_map.items() if k != "schema"}
    assert codec.decode(CLASSES[kind], msgpack.packb(plain)) == msg
    if kind in BINARY_KINDS:  # bytes travel in JSON as base64 (msgspec's rule)
        plain = {k: base64.b64encode(v).decode() if isinstance(v, bytes) else v for k, v in plain.items()}
    assert codec.decode(CLASSES[kind], json.dumps(plain).encode()) == msg


def test_json_first_byte_rule():
    assert codec.is_json(b'  {"a": 1}')
    assert not codec.is_json(msgpack.packb({"a": 1}))
    msg, _ = EXAMPLES["ResetRequest"]
    assert codec.decode(m.ResetRequest, codec.encode_json(msg)) == msg


def test_plan_request_with_points_round_trips():
    pts = np.random.default_rng(0).uniform(-0.03, 0.03, size=(100, 3))
    req = m.PlanRequest(m.pose_from_wire(IDENT_MAP), m.pose_from_wire(POSE_MAP), points=pts)
    back = codec.decode(m.PlanRequest, codec.encode(req))
    np.testing.assert_array_equal(back.points, pts)
    assert back.object is None


def _state_map(**over):
    d = {"stamp_s": 1.0, "names": list(JOINT_NAMES), "position": [0.0] * 12, "velocity": [0.0] * 12}
    d.update(over)
    return d


BAD = [
    ("RollerState", _state_map(position=[0.0] * 11), "bad_shape"),
    ("RollerState", _state_map(position=[0.0] * 11 + [math.nan]), "non_finite"),
    ("RollerState", _state_map(velocity=[0.0] * 11 + [math.inf]), "non_finite"),
    ("RollerState", _state_map(position=["0"] * 12), "invalid_message"),
    ("RollerState", _state_map(names=list(reversed(JOINT_NAMES))), "bad_shape"),
    ("RollerState", {k: v for k, v in _state_map().items() if k != "stamp_s"}, "missing_field"),
    ("RollerState", _state_map(stamp_s=True), "invalid_message"),
    ("RollerState", _state_map(schema=99), "bad_schema"),
    ("RollerState", [1, 2, 3], "invalid_message"),
    ("JointCommand", {"stamp_s": 1.0, "names": ["A_base"], "position": [1.0]}, "out_of_range"),
    ("JointCommand", {"stamp_s": 1.0, "names": ["D_base"], "position": [0.05]}, "out_of_range"),
    ("JointCommand", {"stamp_s": 1.0, "names": ["X_base"], "position": [0.0]}, "unknown_value"),
    ("JointCommand", {"stamp_s": 1.0, "names": ["A_base", "A_base"], "position": [0.0, 0.0]}, "bad_shape"),
    ("JointCommand", {"stamp_s": 1.0, "names": ["A_roller"], "position": [math.nan]}, "non_finite"),
    ("ObjectPose", {"stamp_s": 1.0, "pose": {"pos_m": [0, 0, 0], "quat_wxyz": [0, 0, 0, 0]}}, "bad_quaternion"),
    ("ObjectPose", {"stamp_s": 1.0, "pose": {"pos_m": [0, 0, 0], "quat_wxyz": [1, 0, 0, 1]}}, "bad_quaternion"),
    ("ObjectPose", {"stamp_s": 1.0, "pose": {"pos_m": [0, 0], "quat_wxyz": [1, 0, 0, 0]}}, "bad_shape"),
    ("ObjectPose", {"stamp_s": 1.0, "pose": {"pos_m": [5, 0, 0], "quat_wxyz": [1, 0, 0, 0]}}, "out_of_range"),
    ("ObjectPose", {"stamp_s": 1.0}, "missing_field"),
    ("PlanRequest", {"start": IDENT_MAP, "goal": POSE_MAP}, "missing_field"),
    ("PlanRequest", {"object": "banana", "start": IDENT_MAP, "goal": POSE_MAP}, "unknown_value"),
    ("PlanRequest", {"points": [[0, 0, 0]] * 10, "start": IDENT_MAP, "goal": POSE_MAP}, "bad_shape"),
    ("PlanRequest", {"points": [[0, 0, math.nan]] * 64, "start": IDENT_MAP, "goal": POSE_MAP}, "non_finite"),
    ("PlanRequest", {"points": [[0, 0]] * 64, "start": IDENT_MAP, "goal": POSE_MAP}, "bad_shape"),
    ("PlanRequest", {"object": "cube", "start": IDENT_MAP, "goal": POSE_MAP, "max_iterations": 10**9}, "out_of_range"),
    ("PlanRequest", {"object": "cube", "start": IDENT_MAP, "goal": POSE_MAP, "timeout_s": -1}, "out_of_range"),
    ("ManipulateRequest", {"object": "cube", "goal": POSE_MAP, "use_planner": "yes"}, "invalid_message"),
    ("ResetRequest", {"object": "cube", "pose": {"pos_m": [0, 0, 0], "quat_wxyz": [0, 0, 0, 0]}}, "bad_quaternion"),
]


@pytest.mark.parametrize("kind,wire,code", BAD, ids=[f"{k}-{c}-{i}" for i, (k, _, c) in enumerate(BAD)])
def test_malformed_payloads_raise_the_clear_error(kind, wire, code):
    payloads = [msgpack.packb(wire)] + ([json.dumps(wire).encode()] if isinstance(wire, dict) else [])
    for payload in payloads:
        with pytest.raises(MessageError) as e:
            codec.decode(CLASSES[kind], payload)
        assert e.value.code == code, str(e.value)
        assert str(e.value)  # a message a human can read


def test_random_bytes_only_ever_raise_message_error():
    rng = np.random.default_rng(1)
    for _ in range(2000):
        blob = rng.integers(0, 256, size=int(rng.integers(0, 64)), dtype=np.uint8).tobytes()
        for cls in m.ALL_MESSAGES:
            try:
                codec.decode(cls, blob)
            except MessageError:
                pass


def test_oversized_payload_rejected_before_parsing():
    with pytest.raises(MessageError) as e:
        codec.decode(m.RollerState, b"\x00" * (codec.MAX_PAYLOAD_BYTES + 1))
    assert e.value.code == "too_large"


def test_stream_types_cover_log_keys():
    assert codec.stream_type_for("rg/rg3/event/sim/log") is m.LogEvent
    assert codec.stream_type_for("rg/rg3/state/rollers") is m.RollerState
    assert codec.stream_type_for("rg/rg3/state/unknown") is None


def test_deeply_nested_json_is_malformed_not_a_crash():
    with pytest.raises(MessageError) as e:
        codec.decode(m.PlanRequest, b"{\"a\":" + b"[" * 100_000 + b"]" * 100_000 + b"}")
    assert e.value.code == "malformed"


def test_error_details_do_not_echo_huge_values():
    wire = {"object": "x" * 5_000_000, "pose": IDENT_MAP}
    with pytest.raises(MessageError) as e:
        codec.decode(m.ResetRequest, msgpack.packb(wire))
    assert e.value.code == "unknown_value"
    assert len(str(e.value)) < 500


def test_roller_state_target_is_optional_and_round_trips():
    msg = m.RollerState(1.0, (0.0,) * 12, (0.0,) * 12, target=tuple(0.1 * i for i in range(12)))
    back = codec.decode(m.RollerState, codec.encode(msg))
    assert back.target == msg.target
    assert codec.decode(m.RollerState, codec.encode(m.RollerState(1.0, (0.0,) * 12, (0.0,) * 12))).target is None
