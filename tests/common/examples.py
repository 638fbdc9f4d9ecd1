"""Fixed example messages, one per type, with their wire maps written out by hand.

The hand-written maps are the independent statement of the wire format; the golden files in
tests/golden/ pin the exact bytes.
"""

from __future__ import annotations

import numpy as np

from rg_common import messages as m
from rg_common.geometry import Pose
from rg_common.hand import JOINT_NAMES

H = 0.7071067811865476  # cos(45 deg)
POSE = Pose((0.001, -0.002, 0.003), (H, 0.0, 0.0, H))
POSE_MAP = {"pos_m": [0.001, -0.002, 0.003], "quat_wxyz": [H, 0.0, 0.0, H]}
IDENT = Pose((0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0))
IDENT_MAP = {"pos_m": [0.0, 0.0, 0.0], "quat_wxyz": [1.0, 0.0, 0.0, 0.0]}
POS12 = tuple(0.01 * i for i in range(12))
VEL12 = tuple(-0.5 * i for i in range(12))
POINTS = np.array([[0.001 * i, -0.001 * i, 0.0005 * i] for i in range(64)])

BINARY_KINDS = frozenset({"CameraImage"})
"""Messages with a bytes field (MessagePack bin; base64 text in JSON)."""

EXAMPLES: dict[str, tuple[m.Message, dict]] = {
    "RollerState": (
        m.RollerState(1700000000.5, POS12, VEL12),
        {"schema": 1, "stamp_s": 1700000000.5, "names": list(JOINT_NAMES), "position": list(POS12), "velocity": list(VEL12)},
    ),
    "JointCommand": (
        m.JointCommand(1700000000.25, ("A_pivot", "D_base"), (0.5, 0.01)),
        {"schema": 1, "stamp_s": 1700000000.25, "names": ["A_pivot", "D_base"], "position": [0.5, 0.01]},
    ),
    "ObjectPose": (
        m.ObjectPose(1700000001.0, POSE, "sim_truth"),
        {"schema": 1, "stamp_s": 1700000001.0, "pose": POSE_MAP, "source": "sim_truth"},
    ),
    "PlanRequest": (
        m.PlanRequest(IDENT, POSE, object="cube", seed=3, max_iterations=200, timeout_s=2.0),
        {"schema": 1, "start": IDENT_MAP, "goal": POSE_MAP, "seed": 3, "max_iterations": 200, "timeout_s": 2.0, "object": "cube"},
    ),
    "PlanReply": (
        m.PlanReply(True, (IDENT, POSE), (0.9,), 12, 40, 0.25),
        {"schema": 1, "found": True, "waypoints": [IDENT_MAP, POSE_MAP], "scores": [0.9], "iterations": 12, "nodes": 40, "planning_time_s": 0.25},
    ),
    "ManipulateRequest": (
        m.ManipulateRequest("mug", POSE, use_planner=False, timeout_s=30.0),
        {"schema": 1, "object": "mug", "goal": POSE_MAP, "use_planner": False, "timeout_s": 30.0},
    ),
    "ManipulateReply": (
        m.ManipulateReply(True, "reached", POSE, 0.004, 0.03, 321, (IDENT, POSE)),
        {"schema": 1, "success": True, "reason": "reached", "final": POSE_MAP, "pos_error_m": 0.004, "orientation_error": 0.03,
         "steps": 321, "waypoints": [IDENT_MAP, POSE_MAP]},
    ),
    "ResetRequest": (
        m.ResetRequest("cube", IDENT, seed=7),
        {"schema": 1, "object": "cube", "pose": IDENT_MAP, "seed": 7},
    ),
    "ResetReply": (
        m.ResetReply(True, POSE),
        {"schema": 1, "ok": True, "pose": POSE_MAP},
    ),
    "ErrorReply": (
        m.ErrorReply("bad_quaternion", "goal.quat_wxyz: norm 0"),
        {"schema": 1, "error": "bad_quaternion", "detail": "goal.quat_wxyz: norm 0"},
    ),
    "ProgressEvent": (
        m.ProgressEvent(1700000002.0, "waypoint", 1, 3, 0.002, 0.01, 100, ""),
        {"schema": 1, "stamp_s": 1700000002.0, "phase": "waypoint", "waypoint_index": 1, "waypoint_count": 3, "pos_error_m": 0.002,
         "orientation_error": 0.01, "steps": 100, "detail": ""},
    ),
    "PlanEvent": (
        m.PlanEvent(1700000003.0, True, (IDENT, POSE), ((0.0, 0.0, 0.0), (0.001, -0.002, 0.003)), (-1, 0)),
        {"schema": 1, "stamp_s": 1700000003.0, "found": True, "waypoints": [IDENT_MAP, POSE_MAP],
         "tree_pos_m": [[0.0, 0.0, 0.0], [0.001, -0.002, 0.003]], "tree_parent": [-1, 0]},
    ),
    "LogEvent": (
        m.LogEvent(1700000004.0, "warning", "holding: state is 0.3 s old"),
        {"schema": 1, "stamp_s": 1700000004.0, "level": "warning", "text": "holding: state is 0.3 s old"},
    ),
    "StopCommand": (
        m.StopCommand(1700000005.0, "stop", "operator"),
        {"schema": 1, "stamp_s": 1700000005.0, "action": "stop", "reason": "operator"},
    ),
    "FaultRequest": (
        m.FaultRequest(0.01, 0.02, False, ("A_base",), 3),
        {"schema": 1, "drop_rate": 0.01, "crc_error_rate": 0.02, "teensy_unplugged": False, "overload": ["A_base"], "seed": 3},
    ),
    "EmulatorStatus": (
        m.EmulatorStatus(1700000006.0, 10, 11, 1, 2, (1.0,) * 4, (-1.0,) * 4, 1.5, -1.0, (0.0,) * 4, (0.1,) * 4, (0.0,) * 8,
                         (0.2,) * 8, POS12, VEL12, (0, 32, 0, 0), 3),
        {"schema": 1, "stamp_s": 1700000006.0, "dynamixel_replies": 10, "teensy_replies": 11, "dropped": 1, "corrupted": 2,
         "servo_last_rx_s": [1.0] * 4, "servo_watchdog_trip_s": [-1.0] * 4, "teensy_last_rx_s": 1.5,
         "teensy_watchdog_trip_s": -1.0, "servo_goal_min": [0.0] * 4, "servo_goal_max": [0.1] * 4,
         "channel_target_min": [0.0] * 8, "channel_target_max": [0.2] * 8, "position": list(POS12), "velocity": list(VEL12),
         "hw_error": [0, 32, 0, 0], "teensy_rx_errors": 3},
    ),
    "StatusRequest": (m.StatusRequest(), {"schema": 1}),
    "CancelRequest": (m.CancelRequest("operator"), {"schema": 1, "reason": "operator"}),
    "CancelReply": (m.CancelReply(True, "manipulation cancelled"), {"schema": 1, "cancelled": True, "detail": "manipulation cancelled"}),
    "SwapRequest": (m.SwapRequest("emulated", 30.0), {"schema": 1, "to": "emulated", "timeout_s": 30.0}),
    "SwapReply": (
        m.SwapReply(True, "emulated", "", ("sim",), ("hand_emulator", "hand_io"), (("controller", 12), ("planner", 13))),
        {"schema": 1, "ok": True, "backend": "emulated", "detail": "", "stopped": ["sim"], "started": ["hand_emulator", "hand_io"],
         "kept": [["controller", 12], ["planner", 13]]},
    ),
    "CameraImage": (
        m.CameraImage(1700000005.0, 12, 848, 480, 617.5, 617.5, 423.5, 239.5, b"\xff\xd8\xff\xd9"),
        {"schema": 1, "stamp_s": 1700000005.0, "frame": 12, "width": 848, "height": 480, "fx": 617.5, "fy": 617.5, "cx": 423.5,
         "cy": 239.5, "data": b"\xff\xd8\xff\xd9", "encoding": "jpeg", "dist": [0.0, 0.0, 0.0, 0.0, 0.0], "camera": "camera"},
    ),
    "ImuSample": (
        m.ImuSample(1700000006.0, (0.01, -0.02, 0.5), 3, (H, 0.0, 0.0, H)),
        {"schema": 1, "stamp_s": 1700000006.0, "gyro_rad_s": [0.01, -0.02, 0.5], "seq": 3, "quat_wxyz": [H, 0.0, 0.0, H]},
    ),
    "TagDetections": (
        m.TagDetections(1700000007.0, (4, 3), ((1.0, 2.0, 3.0, 2.0, 3.0, 3.0, 1.0, 3.0), (5.5, 6.0, 7.0, 6.0, 7.0, 7.0, 5.5, 7.0)),
                        (4,), 0.12),
        {"schema": 1, "stamp_s": 1700000007.0, "ids": [4, 3],
         "corners_px": [[1.0, 2.0, 3.0, 2.0, 3.0, 3.0, 1.0, 3.0], [5.5, 6.0, 7.0, 6.0, 7.0, 7.0, 5.5, 7.0]], "used": [4], "rms_px": 0.12},
    ),
}

OBJECT_POSE_WITH_QUALITY = (
    m.ObjectPose(1700000001.0, POSE, "tracker/tags-imu", m.PoseQuality(0.0005, 0.004, True, 0.4, 2)),
    {"schema": 1, "stamp_s": 1700000001.0, "pose": POSE_MAP, "source": "tracker/tags-imu",
     "quality": {"pos_sigma_m": 0.0005, "rot_sigma_rad": 0.004, "stale": True, "tag_age_s": 0.4, "tags": 2}},
)
