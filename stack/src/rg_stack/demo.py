"""``rg demo``: the main job, end to end, on one machine with no hardware.

Starts the simulated stack (its own router, sim, controller, planner, recorder), grasps an
object at a start pose (``srv/sim/reset``), plans and executes the move to a goal pose through
``srv/manipulate``, prints a summary (waypoints, final errors, steps, time), saves the Rerun
recording and stops every process. Defaults: the cube, from the grasp frame's origin to 90 deg
about z and 5 mm along x, with the planner (``--no-planner``: 30 deg, the controller alone).
"""

from __future__ import annotations

import argparse
import sys
import threading
import time

import zenoh

from rg_common import codec, keys
from rg_common.errors import MessageError
from rg_common.messages import ManipulateReply, ManipulateRequest, ProgressEvent, ResetReply, ResetRequest
from rg_common.objects import OBJECT_NAMES
from rg_common.runtime import configure_logging, install_stop_signals
from rg_common.zconfig import make_config

from .clients import add_pose_args, call, describe_errors, describe_pose, pose_from_args
from .launcher import Stack, plan_stack

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"


def register(sub) -> None:
    d = sub.add_parser("demo", help="the main job: one manipulation in the simulated stack, summary, recording",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    d.add_argument("--object", default="cube", choices=OBJECT_NAMES, help="object to grasp (default: %(default)s)")
    add_pose_args(d, "start")
    add_pose_args(d, "goal")
    d.add_argument("--seed", type=int, default=0, help="sim reset seed (default: %(default)s)")
    d.add_argument("--planner", action=argparse.BooleanOptionalAction, default=True,
                   help="plan waypoints with the RRT planner and the shipped unified model (default: on; "
                        "--no-planner drives straight: the paper's condition 3)")
    d.add_argument("--planner-args", default="", metavar="ARGS", help="extra arguments for rg-planner, e.g. '--scorer synthetic'")
    d.add_argument("--record", default="demo.rrd", metavar="FILE.rrd", help="Rerun recording to write (default: %(default)s; '' for none)")
    d.add_argument("--rate-factor", type=float, default=1.0, help="sim speed relative to real time (default: %(default)s)")
    d.add_argument("--timeout-s", type=float, default=120.0, help="manipulation timeout (default: %(default)s s)")
    d.add_argument("--listen", default=DEFAULT_ENDPOINT, metavar="ENDPOINT", help="the demo's router endpoint (default: %(default)s)")
    d.add_argument("--hand", default=keys.DEFAULT_HAND)
    d.add_argument("--log-level", default="WARNING", help="log level of the services (default: %(default)s)")
    d.set_defaults(func=cmd_demo)


DEFAULT_GOAL_POS_M = (0.005, 0.0, 0.0)
DEFAULT_GOAL_ROT_DEG = 90.0
"""Without goal flags (planner on): 90 degrees about z and 5 mm along x."""
DEFAULT_GOAL_ROT_DEG_NO_PLANNER = 30.0
"""... and with --no-planner: 30 degrees, a move the controller alone makes."""


def _default_goal(args: argparse.Namespace) -> None:
    if args.goal_pos_m is None and args.goal_rotvec_deg is None and args.goal_quat is None:
        args.goal_pos_m = list(DEFAULT_GOAL_POS_M)
        args.goal_rotvec_deg = [0.0, 0.0, DEFAULT_GOAL_ROT_DEG if args.planner else DEFAULT_GOAL_ROT_DEG_NO_PLANNER]


def cmd_demo(args: argparse.Namespace) -> int:
    configure_logging("rg-demo", args.log_level)
    _default_goal(args)
    start, goal = pose_from_args(args, "start"), pose_from_args(args, "goal")
    services = ["sim", "controller"] + (["planner"] if args.planner else [])
    record = args.record or None
    if record:
        services.append("recorder")
    extra = {
        "router": ["--log-level", args.log_level],
        "sim": ["--rate-factor", str(args.rate_factor), "--log-level", args.log_level],
        "controller": ["--log-level", args.log_level],
        "planner": args.planner_args.split() + ["--log-level", args.log_level],
        "recorder": ["--log-level", args.log_level],
    }
    plan = plan_stack(hand=args.hand, only=services, record=record, endpoint=args.listen, extra_args=extra)
    stop = threading.Event()
    install_stop_signals(stop)
    quiet = lambda s: None  # noqa: E731 - the summary is what the user wants to read
    t0 = time.monotonic()
    print(f"demo: starting {', '.join(plan.names)} on {args.listen} ...", flush=True)
    stack = Stack(plan, echo=quiet)
    stack.stop_event = stop
    try:
        with stack:
            if not stack.wait_alive(60.0):
                print("demo: the stack did not come up", file=sys.stderr)
                return 1
            with zenoh.open(make_config(connect=[args.listen])) as session:
                reset = call(session, keys.srv_sim_reset(args.hand), ResetRequest(args.object, start, args.seed), ResetReply, 60.0)
                if not reset.ok:
                    print(f"demo: grasp failed, object at {describe_pose(reset.pose)}", file=sys.stderr)
                    return 1
                print(f"demo: grasped {args.object} at {describe_pose(reset.pose)}", flush=True)
                print(f"demo: goal {describe_pose(goal)} ({'with' if args.planner else 'without'} the planner)", flush=True)
                t1 = time.monotonic()
                req = ManipulateRequest(args.object, goal, use_planner=args.planner, timeout_s=args.timeout_s)
                progress = session.declare_subscriber(keys.event_manipulate(args.hand), _print_progress)
                try:
                    reply = call(session, keys.srv_manipulate(args.hand), req, ManipulateReply, args.timeout_s + 15.0)
                finally:
                    progress.undeclare()
                elapsed = time.monotonic() - t1
    except (RuntimeError, zenoh.ZError) as e:  # ServiceError, ProcessExited, no router
        print(f"demo: {e}", file=sys.stderr)
        return 1
    _summary(reply, elapsed, time.monotonic() - t0, record)
    return 0 if reply.success else 1


def _print_progress(sample: zenoh.Sample) -> None:
    """The controller's progress events, as they come: each waypoint reached or passed."""
    try:
        e = codec.decode(ProgressEvent, sample.payload.to_bytes())
    except MessageError:
        return
    if e.phase in ("waypoint", "passed", "replanning"):
        what = {"waypoint": "reached", "passed": f"passed ({e.detail}: not reached, going on)",
                "replanning": f"not reached ({e.detail}): re-planning from here"}[e.phase]
        print(f"demo: waypoint {e.waypoint_index}/{e.waypoint_count} {what} after {e.steps} steps, "
              f"{1000 * e.pos_error_m:.1f} mm / {e.orientation_error:.3f} from it", flush=True)


def _summary(r: ManipulateReply, manip_s: float, total_s: float, record: str | None) -> None:
    print(f"demo: {'SUCCESS' if r.success else 'FAILED'} ({r.reason})")
    for i, w in enumerate(r.waypoints):
        print(f"  waypoint {i}: {describe_pose(w)}")
    print(f"  final:    {describe_pose(r.final)}")
    print(f"  errors:   {describe_errors(r.pos_error_m, r.orientation_error)}")
    print(f"  steps:    {r.steps} control steps; manipulation {manip_s:.1f} s, whole demo {total_s:.1f} s")
    if record:
        print(f"  recording: {record}  (open with: uv run rerun {record})")
