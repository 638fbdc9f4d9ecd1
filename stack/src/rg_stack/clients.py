"""Command-line clients of the stack: ``rg manipulate``, ``rg plan``, ``rg reset``, ``rg cancel``
(``srv/manipulate/cancel``) and ``rg stop`` (the e-stop, ``cmd/stop``)."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from typing import TypeVar

import numpy as np
import zenoh

from rg_common import codec, keys
from rg_common.errors import MessageError
from rg_common.geometry import Pose, quat_from_rotvec, quat_normalize, quat_to_rotvec
from rg_common.messages import (
    CancelReply,
    CancelRequest,
    ErrorReply,
    ManipulateReply,
    ManipulateRequest,
    Message,
    PlanReply,
    PlanRequest,
    ResetReply,
    ResetRequest,
    StopCommand,
)
from rg_common.objects import OBJECT_NAMES
from rg_common.zconfig import add_zenoh_args, config_from_args

R = TypeVar("R", bound=Message)


class ServiceError(RuntimeError):
    def __init__(self, error: str, detail: str):
        super().__init__(f"{error}: {detail}")
        self.error = error
        self.detail = detail


def call(session: zenoh.Session, key: str, request: Message, reply_cls: type[R], timeout_s: float) -> R:
    """Send one request and decode the reply; raises ServiceError for reply_err / no answer."""
    replies = list(session.get(key, payload=codec.encode(request), encoding=codec.MSGPACK_ENCODING, timeout=timeout_s))
    if not replies:
        raise ServiceError("no_reply", f"nobody answered {key} within {timeout_s} s (is the service running?)")
    r = replies[0]
    if r.ok is not None:
        return codec.decode(reply_cls, r.ok.payload.to_bytes())
    raw = r.err.payload.to_bytes()
    try:
        err = codec.decode(ErrorReply, raw)
    except MessageError:
        raise ServiceError("error", raw.decode(errors="replace")) from None
    raise ServiceError(err.error, err.detail)


# ------------------------------------------------------------------ pose arguments
def add_pose_args(p: argparse.ArgumentParser, name: str, required: bool = False) -> None:
    p.add_argument(f"--{name}-pos-m", nargs=3, type=float, default=None, metavar=("X", "Y", "Z"),
                   help=f"{name} position in the grasp frame (m; default 0 0 0)")
    g = p.add_mutually_exclusive_group(required=False)
    g.add_argument(f"--{name}-rotvec-deg", nargs=3, type=float, default=None, metavar=("RX", "RY", "RZ"),
                   help=f"{name} orientation as a rotation vector in degrees (axis * angle)")
    g.add_argument(f"--{name}-quat", nargs=4, type=float, default=None, metavar=("W", "X", "Y", "Z"),
                   help=f"{name} orientation as a unit quaternion wxyz")


def pose_from_args(args: argparse.Namespace, name: str) -> Pose:
    pos = getattr(args, f"{name}_pos_m") or [0.0, 0.0, 0.0]
    rv = getattr(args, f"{name}_rotvec_deg")
    q = getattr(args, f"{name}_quat")
    if q is not None:
        quat = quat_normalize(q)
    elif rv is not None:
        quat = quat_from_rotvec(np.radians(rv))
    else:
        quat = np.array([1.0, 0.0, 0.0, 0.0])
    return Pose.of(pos, quat)


def describe_pose(p: Pose) -> str:
    rv = np.degrees(quat_to_rotvec(p.quat))
    ang = float(np.linalg.norm(rv))
    axis = rv / ang if ang > 1e-9 else np.zeros(3)
    pos_mm = 1000 * p.position + 0.0  # + 0.0 turns -0.0 into 0.0
    where = f"pos [{pos_mm[0]:+.1f}, {pos_mm[1]:+.1f}, {pos_mm[2]:+.1f}] mm"
    if ang < 0.05:
        return f"{where}, no rotation"
    return f"{where}, rot {ang:.1f} deg about [{axis[0]:+.2f}, {axis[1]:+.2f}, {axis[2]:+.2f}]"


def _floor_str(x: float, decimals: int) -> str:
    """``x`` with ``decimals`` decimals, rounded down: a value below a threshold never prints as
    the threshold itself (0.049996 with five decimals rounds to 0.05000, here 0.04999)."""
    if not math.isfinite(x):
        return str(x)
    # the 1e-9 keeps a value stored just below a printed decimal (0.14 mm = 0.13999...) at it
    return f"{math.floor(x * 10 ** decimals + 1e-9) / 10 ** decimals:.{decimals}f}"


def describe_errors(pos_error_m: float, orientation_error: float) -> str:
    """Position and eq. 5 orientation errors for people, both rounded down (``_floor_str``) so
    that a success (e_p < 5 mm, e_q < 0.05) never prints as the threshold itself."""
    deg = math.degrees(4 * math.asin(min(1.0, orientation_error / math.sqrt(2))))
    return (f"position {_floor_str(1000 * pos_error_m, 2)} mm, orientation {_floor_str(orientation_error, 5)} "
            f"(eq. 5, {deg:.1f} deg)")


def _open(args: argparse.Namespace) -> zenoh.Session:
    return zenoh.open(config_from_args(args))


def _print(reply: Message, as_json: bool, human) -> None:
    if as_json:
        print(json.dumps(reply.to_wire(), indent=2))
    else:
        human(reply)


# ------------------------------------------------------------------ commands
def cmd_manipulate(args: argparse.Namespace) -> int:
    req = ManipulateRequest(args.object, pose_from_args(args, "goal"), use_planner=not args.no_planner, timeout_s=args.timeout_s)

    def human(r: ManipulateReply) -> None:
        print(f"{'SUCCESS' if r.success else 'FAILED'} ({r.reason}) after {r.steps} control steps")
        print(f"  final:  {describe_pose(r.final)}")
        print(f"  errors: {describe_errors(r.pos_error_m, r.orientation_error)}")
        for i, w in enumerate(r.waypoints):
            print(f"  waypoint {i}: {describe_pose(w)}")

    return _run(args, keys.srv_manipulate(args.hand), req, ManipulateReply, args.timeout_s + 10.0,
                lambda r: (_print(r, args.json, human), 0 if r.success else 1)[1])


def cmd_plan(args: argparse.Namespace) -> int:
    points = None
    if args.points:
        points = np.load(args.points)
    req = PlanRequest(start=pose_from_args(args, "start"), goal=pose_from_args(args, "goal"),
                      object=None if points is not None else args.object, points=points,
                      seed=args.seed, max_iterations=args.max_iterations, timeout_s=args.timeout_s)

    def human(r: PlanReply) -> None:
        print(f"{'found' if r.found else 'NOT found'}: {len(r.waypoints)} waypoints, {r.iterations} iterations, "
              f"{r.nodes} nodes, {r.planning_time_s:.3f} s")
        for i, w in enumerate(r.waypoints):
            score = f"  (edge score {r.scores[i - 1]:.3f})" if i > 0 and i - 1 < len(r.scores) else ""
            print(f"  {i}: {describe_pose(w)}{score}")

    return _run(args, keys.srv_plan(args.hand), req, PlanReply, args.timeout_s + 10.0,
                lambda r: (_print(r, args.json, human), 0 if r.found else 1)[1])


def cmd_reset(args: argparse.Namespace) -> int:
    req = ResetRequest(args.object, pose_from_args(args, "pose"), seed=args.seed)

    def human(r: ResetReply) -> None:
        print(f"{'ok' if r.ok else 'FAILED'}: settled at {describe_pose(r.pose)}")

    return _run(args, keys.srv_sim_reset(args.hand), req, ResetReply, 60.0, lambda r: (_print(r, args.json, human), 0 if r.ok else 1)[1])


def cmd_cancel(args: argparse.Namespace) -> int:
    def human(r: CancelReply) -> None:
        print(("cancelled: " if r.cancelled else "nothing to cancel: ") + r.detail)

    return _run(args, keys.srv_manipulate_cancel(args.hand), CancelRequest(args.reason), CancelReply, 5.0,
                lambda r: (_print(r, args.json, human), 0)[1])


STOP_REPEAT = 3
"""``rg stop`` puts its StopCommand this many times (a put is best effort; stop is idempotent)."""


def cmd_stop(args: argparse.Namespace) -> int:
    action = "resume" if args.resume else "stop"
    key = keys.cmd_stop(args.hand)
    try:
        with _open(args) as session:
            time.sleep(0.1)  # let the session's declarations reach the router before the puts
            for _ in range(STOP_REPEAT):
                session.put(key, codec.encode(StopCommand(time.time(), action, args.reason)), encoding=codec.MSGPACK_ENCODING)
                time.sleep(0.01)
    except zenoh.ZError as e:
        print(f"zenoh: {e}", file=sys.stderr)
        return 2
    print(f"rg stop: {action} published on {key}" + ("" if args.resume else
          " (hand_io and the sim hold every motor and refuse motion, the controller ends its manipulation; "
          "rg stop --resume to go on)"))
    return 0


def _run(args, key, req, reply_cls, timeout_s, show) -> int:
    try:
        with _open(args) as session:
            reply = call(session, key, req, reply_cls, timeout_s)
    except ServiceError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except zenoh.ZError as e:
        print(f"zenoh: {e}", file=sys.stderr)
        return 2
    return show(reply)


def register(sub) -> None:
    """Add the client subcommands to the ``rg`` parser."""

    def common(p):
        p.add_argument("--hand", default=keys.DEFAULT_HAND, help="hand id (default: %(default)s)")
        p.add_argument("--json", action="store_true", help="print the reply as JSON")
        add_zenoh_args(p)

    m = sub.add_parser("manipulate", help="move the held object to a goal pose (srv/manipulate)")
    m.add_argument("--object", default="cube", choices=OBJECT_NAMES)
    add_pose_args(m, "goal")
    m.add_argument("--no-planner", action="store_true", help="drive straight to the goal (the paper's condition 3)")
    m.add_argument("--timeout-s", type=float, default=120.0)
    common(m)
    m.set_defaults(func=cmd_manipulate)

    p = sub.add_parser("plan", help="ask the planner for waypoints (srv/plan)")
    p.add_argument("--object", default="cube", choices=OBJECT_NAMES)
    p.add_argument("--points", default=None, metavar="FILE.npy", help="object-frame point cloud (N x 3, m) instead of --object")
    add_pose_args(p, "start")
    add_pose_args(p, "goal")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--max-iterations", type=int, default=500)
    p.add_argument("--timeout-s", type=float, default=5.0)
    common(p)
    p.set_defaults(func=cmd_plan)

    r = sub.add_parser("reset", help="place an object in the simulated hand and grasp it (srv/sim/reset)")
    r.add_argument("--object", default="cube", choices=OBJECT_NAMES)
    add_pose_args(r, "pose")
    r.add_argument("--seed", type=int, default=0)
    common(r)
    r.set_defaults(func=cmd_reset)

    c = sub.add_parser("cancel", help="end the running manipulation; the hand holds (srv/manipulate/cancel)")
    c.add_argument("--reason", default="", help="logged by the controller")
    common(c)
    c.set_defaults(func=cmd_cancel)

    st = sub.add_parser("stop", help="e-stop: every motor holds, motion refused until --resume (cmd/stop)",
                        description="Publish StopCommand on rg/<hand>/cmd/stop: hand_io and the sim hold every joint "
                                    "and refuse motion commands, the controller ends its manipulation and refuses new "
                                    "ones, until 'rg stop --resume'.")
    st.add_argument("--resume", action="store_true", help="lift the e-stop")
    st.add_argument("--reason", default="operator", help="carried in the StopCommand (default: %(default)s)")
    common(st)
    st.set_defaults(func=cmd_stop)
