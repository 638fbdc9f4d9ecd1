"""The pure mapping from (key, payload) to Rerun operations."""

from __future__ import annotations

import math

import msgpack
import numpy as np
import pytest
import rerun as rr
from rg_common import codec, keys
from rg_common import messages as m
from rg_common.geometry import Pose
from rg_common.hand import JOINT_NAMES
from rg_common.objects import OBJECTS
from rg_recorder.core import (
    LogOp,
    Mapper,
    Status,
    entity_path,
    message_ops,
    preview,
)

HAND = "rg3"
T0 = 1_700_000_000.0
H = math.sqrt(0.5)
POSE = Pose((0.001, -0.002, 0.003), (H, 0.0, 0.0, H))


def scalars(ops) -> dict[str, list[float]]:
    """path -> the values of its (temporal) Scalars row."""
    out = {}
    for o in ops:
        for a in o.archetypes:
            if isinstance(a, rr.Scalars) and not o.static:
                out[o.path] = a.scalars.as_arrow_array().to_numpy().tolist()
    return out


def series_names(ops) -> dict[str, list[str]]:
    return {o.path: a.names.as_arrow_array().to_pylist() for o in ops for a in o.archetypes if isinstance(a, rr.SeriesLines)}


def logs(ops) -> dict[str, LogOp]:
    """path -> its temporal LogOp (statics left out)."""
    return {o.path: o for o in ops if not o.static}


def archetype(op: LogOp, cls):
    found = [a for a in op.archetypes if isinstance(a, cls)]
    assert len(found) == 1, op
    return found[0]


def text_of(op: LogOp) -> tuple[str, str]:
    t = archetype(op, rr.TextLog)
    return str(t.text.as_arrow_array()[0]), str(t.level.as_arrow_array()[0])


def test_entity_path_mirrors_key():
    assert entity_path("rg/rg3/state/rollers") == "/rg/rg3/state/rollers"
    assert entity_path("rg/rg3/state/rollers", "position", "A_base") == "/rg/rg3/state/rollers/position/A_base"
    assert entity_path("rg/rg3/odd key:x") == "/rg/rg3/odd\\ key\\:x"


def test_roller_state_one_series_per_joint_and_field():
    pos = tuple(0.01 * i for i in range(12))
    vel = tuple(-0.1 * i for i in range(12))
    eff = tuple(0.5 * i for i in range(12))
    key = keys.state_rollers(HAND)
    ops = message_ops(key, m.RollerState(T0, pos, vel, eff))
    s = scalars(ops)
    assert s == {f"/{key}/position": pytest.approx(pos), f"/{key}/velocity": pytest.approx(vel), f"/{key}/effort": pytest.approx(eff)}
    names = series_names(ops)
    assert names == {p: list(JOINT_NAMES) for p in s}  # one named series per joint
    assert all(o.static for o in ops if o.path in names and isinstance(o.archetypes[0], rr.SeriesLines))
    assert set(scalars(message_ops(key, m.RollerState(T0, pos, vel)))) == {f"/{key}/position", f"/{key}/velocity"}


def test_joint_command_subset():
    key = keys.cmd_joints(HAND)
    (vals,) = scalars(message_ops(key, m.JointCommand(T0, ("A_pivot", "D_base"), (0.5, 0.01)))).values()
    by_name = dict(zip(JOINT_NAMES, vals))
    assert by_name["A_pivot"] == 0.5 and by_name["D_base"] == 0.01
    assert sum(math.isnan(v) for v in vals) == 10  # joints not commanded are gaps


def mesh_extent(op) -> np.ndarray:
    mesh = archetype(op, rr.Mesh3D)
    v = np.array(mesh.vertex_positions.as_arrow_array().to_pylist())
    return v.max(axis=0) - v.min(axis=0)


def test_object_pose_transform_quaternion_is_xyzw_and_shape():
    key = keys.state_object_pose(HAND)
    ops = message_ops(key, m.ObjectPose(T0, POSE, "tracker"))
    lg = logs(ops)
    tf = archetype(lg[f"/{key}"], rr.Transform3D)
    q = tf.quaternion.as_arrow_array().to_pylist()[0]
    assert q == pytest.approx([0.0, 0.0, H, H])  # wxyz (H, 0, 0, H) -> xyzw (0, 0, H, H)
    t = tf.translation.as_arrow_array().to_pylist()[0]
    assert t == pytest.approx(POSE.pos_m)
    # the object's own shape in its frame: the cube's mesh spans the facts sheet's size
    assert mesh_extent(lg[f"/{key}/shape"]) == pytest.approx(OBJECTS["cube"].size_m, abs=2e-3)
    s = scalars(ops)
    assert s[f"/{key}/pos_m"] == pytest.approx(POSE.pos_m)
    assert series_names(ops)[f"/{key}/pos_m"] == ["x", "y", "z"]
    assert f"/{key}/shape" not in logs(message_ops(key, m.ObjectPose(T0, POSE), shape=None))


def test_mapper_draws_the_named_object_and_only_on_change():
    key = keys.state_object_pose(HAND)
    mp = Mapper(HAND)
    wire = m.ObjectPose(T0, POSE, "sim").to_wire()
    first = mp.map_sample(key, codec.encode(m.ObjectPose(T0, POSE, "sim")), T0 + 1)
    lg = logs(first.ops)
    statics = {(o.path, type(o.archetypes[0]).__name__) for o in first.ops if o.static}
    assert statics == {(f"/{key}", "TransformAxes3D"), (f"/{key}/pos_m", "SeriesLines")}
    assert f"/{key}/shape" in lg
    again = mp.map_sample(key, codec.encode(m.ObjectPose(T0 + 0.1, POSE, "sim")), T0 + 1)
    assert f"/{key}/shape" not in logs(again.ops) and not any(o.static for o in again.ops)  # statics once
    # the pose's object field names the object: after a reset to the mug, the mug is drawn
    changed = logs(mp.map_sample(key, codec.encode(m.ObjectPose(T0 + 2, POSE, "sim", object="mug")), T0 + 2).ops)
    assert mesh_extent(changed[f"/{key}/shape"]) == pytest.approx(OBJECTS["mug"].size_m, abs=2e-3)
    # ... and an extra "object" field of a plain client's map too
    rect = msgpack.packb({**wire, "object": "rectangular"})
    r = logs(mp.map_sample(key, rect, T0 + 3).ops)
    assert mesh_extent(r[f"/{key}/shape"]) == pytest.approx(OBJECTS["rectangular"].size_m, abs=2e-3)
    mp2 = Mapper(HAND, default_object="rectangular")
    r = logs(mp2.map_sample(key, codec.encode(m.ObjectPose(T0, POSE, "tracker")), T0).ops)
    assert mesh_extent(r[f"/{key}/shape"]) == pytest.approx(OBJECTS["rectangular"].size_m, abs=2e-3)


def test_the_hand_is_posed_by_forward_kinematics_at_most_every_hand_period():
    from rg_common import hand
    from rg_recorder import scene

    key = keys.state_rollers(HAND)
    mp = Mapper(HAND)
    q = np.zeros(hand.N_JOINTS)

    def state(t, q):
        return codec.encode(m.RollerState(stamp_s=t, position=tuple(q), velocity=(0.0,) * hand.N_JOINTS))

    lg = logs(mp.map_sample(key, state(T0, q), T0).ops)
    rollers = archetype(lg["/scene/hand/rollers"], rr.Ellipsoids3D)
    centres = np.array(rollers.centers.as_arrow_array().to_pylist())
    for k, f in enumerate(hand.FINGERS):  # the hand specification's roller centres
        np.testing.assert_allclose(centres[k], hand.finger_frames(f, 0.0)[0], atol=1e-6)
    assert "/scene/hand/rollers" not in logs(mp.map_sample(key, state(T0 + 0.005, q), T0).ops)
    # a quarter turn of roller A moves its marker by r * sqrt(2) along the roller's surface
    q2 = q.copy()
    q2[hand.JOINT_INDEX["A_roller"]] = math.pi / 2
    g0, g1 = scene.hand_geometry(q), scene.hand_geometry(q2)
    assert np.linalg.norm(g1["marker"][0] - g0["marker"][0]) == pytest.approx(hand.ROLLER_RADIUS_M * math.sqrt(2))
    np.testing.assert_allclose(np.linalg.norm(g1["marker"] - g1["centre"], axis=1), hand.ROLLER_RADIUS_M)
    lg2 = logs(mp.map_sample(key, state(T0 + 0.03, q2), T0).ops)
    markers = np.array(archetype(lg2["/scene/hand/roller_markers"], rr.Points3D).positions.as_arrow_array().to_pylist())
    np.testing.assert_allclose(markers, g1["marker"], atol=1e-6)


def test_plan_waypoints_and_the_goal_are_oriented_ghosts_of_the_object():
    from rg_common.geometry import quat_from_axis_angle

    turn = Pose.of([0, 0, 0], quat_from_axis_angle([0, 0, 1], math.pi / 2))
    ev = m.PlanEvent(T0, True, (Pose.identity(), turn), ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0)), (-1, 0))
    lg = logs(message_ops(keys.event_plan(HAND), ev, shape="mug"))
    base = f"/{keys.event_plan(HAND)}/ghosts"
    q = archetype(lg[f"{base}/1"], rr.Transform3D).quaternion.as_arrow_array().to_pylist()[0]
    assert q == pytest.approx([0.0, 0.0, H, H])  # the 90-degree turn is drawn turned, not as a point
    assert mesh_extent(lg[f"{base}/1/shape"]) == pytest.approx(OBJECTS["mug"].size_m, abs=2e-3)
    prog = m.ProgressEvent(T0, "start", 0, 1, 0.01, 0.1, 0, "", turn)
    assert f"/{keys.event_manipulate(HAND)}/goal/0" in logs(message_ops(keys.event_manipulate(HAND), prog))


def test_stamp_and_arrival():
    mp = Mapper(HAND)
    r = mp.map_sample(keys.state_rollers(HAND), codec.encode(m.RollerState(T0 + 0.25, (0.0,) * 12, (0.0,) * 12)), T0 + 3)
    assert r.status is Status.OK and r.stamp_s == T0 + 0.25 and r.arrival_s == T0 + 3


def test_progress_and_log_events():
    key = keys.event_manipulate(HAND)
    ops = message_ops(key, m.ProgressEvent(T0, "waypoint", 2, 5, 0.003, 0.1, 120, "ok"))
    text, level = text_of(logs(ops)[f"/{key}"])
    assert "waypoint 2/5" in text and level == "INFO"
    assert scalars(ops) == {f"/{key}/pos_error_m": [0.003], f"/{key}/orientation_error": [0.1], f"/{key}/waypoint_index": [2.0]}
    lkey = keys.event_log("controller", HAND)
    text, level = text_of(logs(message_ops(lkey, m.LogEvent(T0, "warning", "holding: stale state")))[f"/{lkey}"])
    assert (text, level) == ("holding: stale state", "WARN")
    # LogEvent keys of any service are recognised
    r = Mapper(HAND).map_sample(keys.event_log("sim", HAND), codec.encode(m.LogEvent(T0, "error", "boom")), T0 + 1)
    assert r.status is Status.OK and r.stamp_s == T0


def test_plan_event_tree_and_path():
    key = keys.event_plan(HAND)
    tree = ((0.0, 0.0, 0.0), (0.01, 0.0, 0.0), (0.01, 0.01, 0.0))
    ev = m.PlanEvent(T0, True, (Pose.identity(), POSE), tree, (-1, 0, 1))
    lg = logs(message_ops(key, ev))
    nodes = archetype(lg[f"/{key}/tree/nodes"], rr.Points3D).positions.as_arrow_array().to_pylist()
    assert np.allclose(nodes, tree)
    edges = archetype(lg[f"/{key}/tree/edges"], rr.LineStrips3D).strips.as_arrow_array().to_pylist()
    assert len(edges) == 2 and np.allclose(edges[1], [tree[1], tree[2]])
    path = archetype(lg[f"/{key}/path"], rr.LineStrips3D).strips.as_arrow_array().to_pylist()
    assert np.allclose(path[0], [(0, 0, 0), POSE.pos_m])
    assert "found" in text_of(lg[f"/{key}"])[0]


@pytest.mark.parametrize("payload, status, needle", [
    (b"\xc1\xff\x00garbage", Status.INVALID, "c1 ff 00"),                      # not MessagePack
    (msgpack.packb({"stamp_s": 1.0, "names": ["x"]}), Status.INVALID, "names"),  # wrong shape
    (b"", Status.INVALID, "empty"),
])
def test_invalid_payload_on_known_key_is_text(payload, status, needle):
    mp = Mapper(HAND)
    key = keys.state_rollers(HAND)
    r = mp.map_sample(key, payload, T0 + 5)
    assert r.status is status and r.stamp_s == T0 + 5
    (op,) = r.ops
    text, level = text_of(op)
    assert op.path == f"/{key}" and level == "ERROR" and needle in text and key in text
    assert mp.counts[Status.INVALID] == 1


def test_unknown_key_is_text_with_preview():
    mp = Mapper(HAND)
    r = mp.map_sample("rg/rg3/state/mystery", msgpack.packb({"a": 1}), T0)
    (op,) = r.ops
    text, level = text_of(op)
    assert r.status is Status.UNKNOWN_KEY and "{'a': 1}" in text and level == "WARN"
    assert op.path == "/rg/rg3/state/mystery"
    assert preview(bytes(range(100))).startswith("100 bytes: 00 01 02") and preview(bytes(range(100))).endswith("...")


def test_liveliness_delete_and_note():
    mp = Mapper(HAND)
    key = keys.alive("sim", HAND)
    up = mp.map_liveliness(key, True, T0)
    down = mp.map_liveliness(key, False, T0 + 1)
    assert text_of(up.ops[0]) == (f"sim appeared ({key})", "INFO")
    assert text_of(down.ops[0])[1] == "WARN" and up.ops[0].path == f"/{key}"
    d = mp.map_sample(keys.state_rollers(HAND), b"", T0, delete=True)
    assert d.status is Status.DELETE
    n = mp.note("info", "hello", T0)
    assert n.ops[0].path == f"/{keys.event_log('recorder', HAND)}"
    assert mp.counts[Status.LIVELINESS] == 2 and "2 liveliness" in mp.summary()


def test_camera_image_tags_imu_and_pose_quality():
    img_key, tags_key, imu_key = keys.state_camera_image(HAND), keys.state_camera_tags(HAND), keys.state_imu(HAND)
    lg = logs(message_ops(img_key, m.CameraImage(T0, 1, 4, 4, 5.0, 5.0, 2.0, 2.0, b"\xff\xd8\xff\xd9")))
    assert isinstance(lg[f"/{img_key}"].archetypes[0], rr.EncodedImage)
    assert tags_key.startswith(img_key + "/")  # the outlines sit below the image: the viewer overlays them
    det = m.TagDetections(T0, (4, 9), ((0.0, 0.0, 1.0, 0.0, 1.0, 1.0, 0.0, 1.0),) * 2, (4,), 0.1)
    ops = message_ops(tags_key, det)
    strips = archetype(logs(ops)[f"/{tags_key}"], rr.LineStrips2D)
    assert strips.labels.as_arrow_array().to_pylist() == ["4", "9"]
    assert scalars(ops)[f"/{tags_key}/count"] == [1.0]
    assert scalars(message_ops(imu_key, m.ImuSample(T0, (0.1, 0.2, 0.3))))[f"/{imu_key}/gyro_rad_s"] == pytest.approx([0.1, 0.2, 0.3])
    pose_key = keys.state_object_pose(HAND)
    q = m.PoseQuality(0.001, 0.01, True, 0.5, 0)
    sc = scalars(message_ops(pose_key, m.ObjectPose(T0, POSE, "tracker/tags-imu", q)))
    assert sc[f"/{pose_key}/quality/stale"] == [1.0] and sc[f"/{pose_key}/quality/pos_sigma_m"] == [0.001]
