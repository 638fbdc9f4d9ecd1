"""A client that knows only the contract: zenoh + msgpack, nothing from the project.

Usage:
  plain_client.py ENDPOINT publish-all PREFIX      publish one valid map per message type and
                                                   malformed payloads under PREFIX/<Kind>
  plain_client.py ENDPOINT tokens KEYEXPR          print the liveliness tokens matching KEYEXPR
  plain_client.py ENDPOINT listen KEY N TIMEOUT    print how many valid msgpack maps arrived on KEY
"""

import json
import math
import sys
import time

import msgpack
import zenoh

NAMES = [f"{f}_{j}" for f in "ABCD" for j in ("base", "pivot", "roller")]
POSE = {"pos_m": [0.001, 0.0, -0.002], "quat_wxyz": [1.0, 0.0, 0.0, 0.0]}
VALID = {
    "RollerState": {"stamp_s": 1.0, "names": NAMES, "position": [0.0] * 12, "velocity": [0.0] * 12},
    "JointCommand": {"stamp_s": 1.0, "names": ["A_pivot"], "position": [0.3]},
    "ObjectPose": {"stamp_s": 1.0, "pose": POSE, "source": "plain"},
    "PlanRequest": {"object": "cube", "start": POSE, "goal": POSE},
    "PlanReply": {"found": False, "waypoints": [], "scores": [], "iterations": 5, "nodes": 1, "planning_time_s": 0.1},
    "ManipulateRequest": {"object": "cube", "goal": POSE, "use_planner": False, "timeout_s": 5.0},
    "ManipulateReply": {"success": False, "reason": "timeout", "final": POSE, "pos_error_m": 0.01,
                        "orientation_error": 0.2, "steps": 10, "waypoints": []},
    "ResetRequest": {"object": "mug", "pose": POSE, "seed": 1},
    "ResetReply": {"ok": True, "pose": POSE},
    "ErrorReply": {"error": "bad_quaternion", "detail": "norm 0"},
    "ProgressEvent": {"stamp_s": 1.0, "phase": "start", "waypoint_index": 0, "waypoint_count": 1,
                      "pos_error_m": 0.0, "orientation_error": 0.0, "steps": 0},
    "PlanEvent": {"stamp_s": 1.0, "found": False, "waypoints": [], "tree_pos_m": [[0, 0, 0]], "tree_parent": [-1]},
    "LogEvent": {"stamp_s": 1.0, "level": "info", "text": "hello"},
    "StopCommand": {"stamp_s": 1.0, "action": "stop"},
    "FaultRequest": {"drop_rate": 0.01},
    "EmulatorStatus": {"stamp_s": 1.0, "dynamixel_replies": 1, "teensy_replies": 1, "dropped": 0, "corrupted": 0,
                       "servo_last_rx_s": [1.0] * 4, "servo_watchdog_trip_s": [-1.0] * 4, "teensy_last_rx_s": 1.0,
                       "teensy_watchdog_trip_s": -1.0, "servo_goal_min": [0.0] * 4, "servo_goal_max": [0.0] * 4,
                       "channel_target_min": [0.0] * 8, "channel_target_max": [0.0] * 8, "position": [0.0] * 12,
                       "velocity": [0.0] * 12, "hw_error": [0] * 4, "teensy_rx_errors": 0},
    "StatusRequest": {},
    "CancelRequest": {},
    "CancelReply": {"cancelled": False},
    "SwapRequest": {"to": "sim"},
    "SwapReply": {"ok": True, "backend": "sim"},
    "CameraImage": {"stamp_s": 1.0, "frame": 0, "width": 2, "height": 2, "fx": 1.0, "fy": 1.0, "cx": 1.0, "cy": 1.0,
                    "data": b"\xff\xd8\xff\xd9"},
    "ImuSample": {"stamp_s": 1.0, "gyro_rad_s": [0.0, 0.1, 0.0]},
    "TagDetections": {"stamp_s": 1.0, "ids": [4], "corners_px": [[0, 0, 1, 0, 1, 1, 0, 1]]},
}
MALFORMED = [
    b"\xc1\xc1\xc1",  # never-used msgpack byte
    b"",
    msgpack.packb([1, 2, 3]),
    msgpack.packb({"stamp_s": "yesterday"}),
    msgpack.packb({"stamp_s": math.nan, "pose": POSE}),
    msgpack.packb({"stamp_s": 1.0, "pose": {"pos_m": [0, 0, 0], "quat_wxyz": [0, 0, 0, 0]}}),
    b"{not json",
]


def main() -> int:
    ep, cmd = sys.argv[1], sys.argv[2]
    cfg = zenoh.Config()
    cfg.insert_json5("mode", '"client"')
    cfg.insert_json5("connect/endpoints", json.dumps([ep]))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    s = zenoh.open(cfg)
    try:
        if cmd == "publish-all":
            prefix = sys.argv[3]
            time.sleep(0.5)  # let the subscription propagate
            for kind, payload in VALID.items():
                for bad in MALFORMED:
                    s.put(f"{prefix}/{kind}", bad)
                s.put(f"{prefix}/{kind}", msgpack.packb(payload), encoding=zenoh.Encoding("application/msgpack"))
            time.sleep(0.5)
        elif cmd == "tokens":
            replies = s.liveliness().get(sys.argv[3], timeout=3.0)
            for r in replies:
                if r.ok is not None:
                    print(str(r.ok.key_expr))
        elif cmd == "listen":
            key, want, timeout = sys.argv[3], int(sys.argv[4]), float(sys.argv[5])
            got = []
            sub = s.declare_subscriber(key, lambda smp: got.append(msgpack.unpackb(smp.payload.to_bytes())))
            deadline = time.monotonic() + timeout
            while len(got) < want and time.monotonic() < deadline:
                time.sleep(0.01)
            sub.undeclare()
            print(len([g for g in got if isinstance(g, dict)]))
    finally:
        s.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
