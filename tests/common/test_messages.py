"""The msgspec-backed messages: errors name the field, domain checks, nulls, numpy values,
subclasses with extra fields, and the JSON and MessagePack encodings saying the same thing."""

from __future__ import annotations

import base64
import json
import math

import msgpack
import numpy as np
import pytest

from rg_common import codec
from rg_common import messages as m
from rg_common.errors import MessageError
from rg_common.geometry import Pose
from rg_common.hand import JOINT_NAMES
from tests.common.examples import EXAMPLES, IDENT_MAP, POSE_MAP

CLASSES = {cls.KIND: cls for cls in m.ALL_MESSAGES}


def _state_map(**over):
    d = {"stamp_s": 1.0, "names": list(JOINT_NAMES), "position": [0.0] * 12, "velocity": [0.0] * 12}
    d.update(over)
    return d


def _error(cls, wire) -> MessageError:
    """The error of both encodings of ``wire``, which must agree."""
    errors = []
    for payload in (msgpack.packb(wire), json.dumps(wire).encode()):
        with pytest.raises(MessageError) as e:
            codec.decode(cls, payload)
        errors.append(e.value)
    assert (errors[0].code, str(errors[0])) == (errors[1].code, str(errors[1]))
    return errors[0]


@pytest.mark.parametrize("cls,wire,path,code", [
    (m.RollerState, _state_map(position=[0.0, 0.0, 0.0, "x"] + [0.0] * 8), "RollerState.position[3]", "invalid_message"),
    (m.RollerState, _state_map(velocity=[0.0] * 5 + [math.nan] + [0.0] * 6), "RollerState.velocity[5]", "non_finite"),
    (m.RollerState, _state_map(effort=[0.0] * 3), "RollerState.effort", "bad_shape"),
    (m.RollerState, _state_map(stamp_s=-1.0), "RollerState.stamp_s", "out_of_range"),
    (m.ObjectPose, {"stamp_s": 1.0, "pose": {"pos_m": [0, 0, math.inf], "quat_wxyz": [1, 0, 0, 0]}}, "ObjectPose.pose.pos_m[2]", "non_finite"),
    (m.ObjectPose, {"stamp_s": 1.0, "pose": {"pos_m": [0, 0, 0], "quat_wxyz": [0, 0, 0, 0]}}, "ObjectPose.pose.quat_wxyz", "bad_quaternion"),
    (m.ObjectPose, {"stamp_s": 1.0, "pose": {"pos_m": [0, 0, 0], "quat_wxyz": [1, 0, 0]}}, "ObjectPose.pose.quat_wxyz", "bad_shape"),
    (m.ObjectPose, {"stamp_s": 1.0, "pose": IDENT_MAP, "source": 3}, "ObjectPose.source", "invalid_message"),
    (m.PlanReply, {"found": True, "waypoints": [IDENT_MAP, {"pos_m": [0, 0, 0], "quat_wxyz": [2, 0, 0, 0]}], "scores": [0.5],
                   "iterations": 1, "nodes": 2, "planning_time_s": 0.1}, "PlanReply.waypoints[1].quat_wxyz", "bad_quaternion"),
    (m.PlanReply, {"found": True, "waypoints": [IDENT_MAP], "scores": [], "iterations": -1, "nodes": 2, "planning_time_s": 0.1},
     "PlanReply.iterations", "out_of_range"),
    (m.PlanEvent, {"stamp_s": 1.0, "found": True, "waypoints": [], "tree_pos_m": [[0, 0, 0], [0, math.nan, 0]], "tree_parent": [-1, 0]},
     "PlanEvent.tree_pos_m[1][1]", "non_finite"),
    (m.PlanRequest, {"object": "cube", "start": IDENT_MAP, "goal": POSE_MAP, "seed": 1.5}, "PlanRequest.seed", "invalid_message"),
    (m.PlanRequest, {"points": [[0.0, 0.0, 2.0]] * 64, "start": IDENT_MAP, "goal": POSE_MAP}, "PlanRequest.points", "out_of_range"),
    (m.ManipulateRequest, {"object": "cube", "goal": POSE_MAP, "timeout_s": 0.0}, "ManipulateRequest.timeout_s", "out_of_range"),
    (m.ManipulateRequest, {"object": "cube"}, "ManipulateRequest.goal", "missing_field"),
    (m.LogEvent, {"stamp_s": 1.0, "level": "loud", "text": ""}, "LogEvent.level", "unknown_value"),
    (m.ErrorReply, {"error": 5}, "ErrorReply.error", "invalid_message"),
])
def test_errors_name_the_field(cls, wire, path, code):
    e = _error(cls, wire)
    assert e.code == code
    assert str(e).startswith(path + ":"), str(e)


def test_nan_rejected_in_both_encodings():
    assert _error(m.RollerState, _state_map(stamp_s=math.nan)).code == "non_finite"
    assert _error(m.JointCommand, {"stamp_s": 1.0, "names": ["A_base"], "position": [0.0], "velocity": [math.nan]}).code == "non_finite"


def test_zero_and_unnormalised_quaternions():
    with pytest.raises(MessageError) as e:
        m.pose_from_wire({"pos_m": [0, 0, 0], "quat_wxyz": [0, 0, 0, 0]}, "goal")
    assert e.value.code == "bad_quaternion" and str(e.value).startswith("goal.quat_wxyz: norm 0")
    # within the tolerance: normalised exactly as geometry's Pose.of does
    q = (0.9, 0.1, -0.2, 0.3)
    n = math.sqrt(sum(x * x for x in q))
    near = [x / n * 1.0004 for x in q]
    got = m.pose_from_wire({"pos_m": [0.0, 0.0, 0.0], "quat_wxyz": near})
    assert got == Pose.of((0.0, 0.0, 0.0), near)


def test_schema_absent_accepted_other_rejected():
    assert codec.decode(m.RollerState, msgpack.packb(_state_map())).names == JOINT_NAMES
    assert _error(m.RollerState, _state_map(schema=2)).code == "bad_schema"
    assert _error(m.RollerState, _state_map(schema="1")).code == "bad_schema"


def test_null_under_an_optional_key_means_absent():
    """As before: plain clients may send null for a field that has a default."""
    req = {"object": "cube", "points": None, "start": IDENT_MAP, "goal": POSE_MAP, "seed": None, "timeout_s": None, "schema": None}
    for payload in (msgpack.packb(req), json.dumps(req).encode()):
        got = codec.decode(m.PlanRequest, payload)
        assert (got.object, got.points, got.seed, got.timeout_s) == ("cube", None, 0, 5.0)
    assert _error(m.ObjectPose, {"stamp_s": None, "pose": IDENT_MAP}).code == "invalid_message"  # required stays required


def test_non_string_map_keys_are_malformed():
    with pytest.raises(MessageError) as e:
        codec.decode(m.RollerState, msgpack.packb({1: 2}))
    assert e.value.code == "malformed"


@pytest.mark.parametrize("kind", sorted(EXAMPLES))
def test_json_and_msgpack_say_the_same(kind):
    msg, wire_map = EXAMPLES[kind]
    json_map = {k: base64.b64encode(v).decode() if isinstance(v, bytes) else v for k, v in wire_map.items()}
    assert json.loads(codec.encode_json(msg)) == json_map
    assert wire_map == msgpack.unpackb(codec.encode(msg))
    assert msg.to_wire() == wire_map
    assert CLASSES[kind].from_wire(wire_map) == msg


def test_optional_none_fields_are_left_off_the_wire():
    cmd = m.JointCommand(1.0, ("A_base",), (0.0,))
    assert "velocity" not in msgpack.unpackb(codec.encode(cmd))
    assert msgpack.unpackb(codec.encode(m.JointCommand(1.0, ("A_base",), (0.0,), velocity=(0.5,))))["velocity"] == [0.5]
    state = msgpack.unpackb(codec.encode(m.RollerState(1.0, (0.0,) * 12, (0.0,) * 12)))
    assert list(state) == ["schema", "stamp_s", "names", "position", "velocity"]  # names always sent


def test_numpy_values_encode_as_plain_numbers():
    pos = np.linspace(0.0, 0.011, 12)
    msg = m.RollerState(np.float64(1.0), tuple(pos), tuple(np.zeros(12, dtype=np.float32)))
    assert msgpack.unpackb(codec.encode(msg)) == msgpack.unpackb(codec.encode(m.RollerState(1.0, tuple(pos.tolist()), (0.0,) * 12)))
    pose = Pose(np.array([0.0, 0.0, 0.001]), np.array([1.0, 0.0, 0.0, 0.0]))
    assert codec.decode(m.ObjectPose, codec.encode(m.ObjectPose(1.0, pose))).pose == Pose((0.0, 0.0, 0.001), (1.0, 0.0, 0.0, 0.0))


def test_plan_request_points_ignored_by_equality():
    pts = np.zeros((64, 3))
    a = m.PlanRequest(Pose.identity(), Pose.identity(), points=pts)
    b = m.PlanRequest(Pose.identity(), Pose.identity(), points=pts + 0.001)
    assert a == b and hash(a) == hash(b)
    assert a != m.PlanRequest(Pose.identity(), Pose.identity(), points=pts, seed=1)
    back = codec.decode(m.PlanRequest, codec.encode_json(b))
    assert isinstance(back.points, np.ndarray) and back.points.shape == (64, 3)


class _ExtendedReply(m.PlanReply, frozen=True):
    """A service's reply with fields a contract client ignores (as the planner's PlannerReply)."""

    extra: str = ""
    more: tuple[float, ...] = ()


def test_subclass_adds_fields_after_the_contract_ones():
    reply = _ExtendedReply(True, (Pose.identity(),), (), 1, 2, 0.5, extra="x", more=(1.0,))
    wire = msgpack.unpackb(codec.encode(reply))
    assert list(wire) == ["schema", "found", "waypoints", "scores", "iterations", "nodes", "planning_time_s", "extra", "more"]
    plain = codec.decode(m.PlanReply, codec.encode(reply))
    assert plain == m.PlanReply(True, (Pose.identity(),), (), 1, 2, 0.5)
    assert codec.decode(_ExtendedReply, codec.encode(reply)) == reply


def test_messages_are_frozen():
    msg, _ = EXAMPLES["RollerState"]
    with pytest.raises(AttributeError):
        msg.stamp_s = 2.0  # type: ignore[misc]


def test_object_pose_quality_is_optional_and_checked():
    from tests.common.examples import OBJECT_POSE_WITH_QUALITY
    msg, wire = OBJECT_POSE_WITH_QUALITY
    assert msgpack.unpackb(codec.encode(msg)) == wire
    assert codec.decode(m.ObjectPose, codec.encode(msg)) == msg and msg.stale
    old, _ = EXAMPLES["ObjectPose"]
    assert codec.decode(m.ObjectPose, codec.encode(old)).quality is None and not old.stale
    bad = dict(wire, quality=dict(wire["quality"], pos_sigma_m=float("nan")))
    with pytest.raises(MessageError, match="quality.pos_sigma_m"):
        codec.decode(m.ObjectPose, msgpack.packb(bad))


def test_imu_sample_rejects_non_finite_gyro():
    with pytest.raises(MessageError, match=r"gyro_rad_s\[1\]"):
        codec.decode(m.ImuSample, msgpack.packb({"stamp_s": 1.0, "gyro_rad_s": [0.0, float("nan"), 0.0]}))
