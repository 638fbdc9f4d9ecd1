"""Controller service: runs the aim-and-roll core against whatever publishes ``state/rollers``.

* Reads the newest ``state/rollers`` and ``state/object_pose`` (stale samples are refused).
* Steps the core and publishes ``cmd/joints``.
* Holds (publishes nothing, so the hand keeps its last targets) and says so on
  ``event/controller/log`` when the state is older than ``--deadline-s`` or when two hand
  backends (sim and hand_io) are alive at once.
* Answers ``srv/manipulate``: straight to the goal (``use_planner: false``, the paper's
  condition 3) or through the waypoints of ``srv/plan`` (conditions 1 and 2). Requests are
  queued and served one at a time (one hand, one motion). An intermediate waypoint that cannot
  be reached (stuck, timed out) is passed on the way to the goal (``--on-waypoint-failure``,
  ``core.execution``); a drop ends the motion. When the planner finds no path the goal is
  driven to straight (``--no-straight-without-plan``: answer ``no plan found`` instead); an
  unreachable planner is an error either way.
* A motion in flight when the hand backend changes (``rg swap``, a backend restarting) ends at
  once with reason ``backend_changed`` (the new hand's object pose would otherwise read as a
  jump, i.e. a false drop); ask again once the new backend is alive.
* ``srv/manipulate/cancel`` ends the running manipulation at the next hand state sample
  (within one control period): no joint command after it, so the hand holds where it is; the
  manipulation answers ``success: false, reason: cancelled``.
* ``cmd/stop`` (e-stop, ``StopCommand``): ``stop`` ends the running manipulation the same way
  (reason ``estop``) and refuses new ones (``reply_err`` code ``estopped``) until ``resume``.
* Trusted pose only: with a stack key (``rg_common.trust``; ``rg up`` makes one per run) a
  ``state/object_pose`` sample counts only when it is tagged by the tracker or a hand backend
  (``POSE_SOURCES``) and is not older than the newest accepted one by more than
  ``REPLAY_SLACK_S`` (a replayed old pose); anything else is ignored and counted.
* Success only on a pose measured after the last joint command: when the core reports the goal
  reached on a pose stamped before the last command, the controller waits for a newer pose
  and judges that one (reason ``unconfirmed`` when there is none or it is off the goal).
* Progress events on ``event/controller/progress``.
* The core steps once per control period of the hand's own clock (``stamp_s`` of
  ``state/rollers``), so it keeps in step with a sim running faster than real time.
* An episode continues from the targets the hand reports (``RollerState.target``, e.g. the
  grasp's squeeze), else from the last full command on ``cmd/joints``, else from the
  measured joints.
"""

from __future__ import annotations

import argparse
import logging
import math
import threading
import time
from dataclasses import dataclass, replace
from typing import ClassVar

import numpy as np
import zenoh

from rg_common import codec, hand, keys
from rg_common.clock import hand_time
from rg_common.contact_geometry import BoxShape, object_shape
from rg_common.feasibility import require_feasible
from rg_common.errors import MessageError
from rg_common.geometry import Pose, pose_errors
from rg_common.latest import Latest
from rg_common.messages import (
    ErrorReply,
    JointCommand,
    ManipulateReply,
    CancelReply,
    CancelRequest,
    ManipulateRequest,
    ObjectPose,
    PlanReply,
    PlanRequest,
    ProgressEvent,
    RollerState,
    StopCommand,
)
from rg_common.runtime import ServiceNode

from .core import ControllerConfig, Termination
from .core.execution import ExecutionConfig, WaypointFailure, WaypointRun
from .core.termination import is_reached


def known_shape(name: str | None) -> BoxShape | None:
    """The named object's convex parts for the core's contact geometry (``rg_common``), or None
    for an unknown object (the core then uses the sphere model)."""
    try:
        return object_shape(name) if name else None
    except KeyError:
        return None

log = logging.getLogger("rg.controller")
HAND_BACKENDS = ("sim", "hand_io")
START_TIMEOUT_S = 2.0
"""How long a request waits for the first fresh state and pose."""
STAMP_SLACK_S = 1e-3
"""A state sample counts as the next control period when its stamp is at most this early."""
POSE_SOURCES = frozenset({"tracker", "sim", "hand_emulator"})
"""Services whose ``state/object_pose`` the controller trusts (checked with a stack key)."""
REPLAY_SLACK_S = 0.5
"""A tagged pose older than the newest accepted one by more than this is a replay: ignored."""
CANCEL_WAIT_S = 1.0
"""How long a cancel request waits for the manipulation to acknowledge that it ended."""


@dataclass(frozen=True)
class ServiceConfig:
    deadline_s: float = 0.1
    """State older than this (or no new sample for this long) means hold."""
    reach_margin: float = 0.0
    """``ControllerConfig.reach_margin``: 0 for the sim's true pose, 0.1 with a tracker."""
    pose_deadline_s: float = 0.2
    plan_timeout_s: float = 15.0
    max_steps_per_waypoint: int = 600
    max_steps_total: int = 6000
    execution: ExecutionConfig = ExecutionConfig()
    """What to do when an intermediate waypoint cannot be reached (``core.execution``)."""
    straight_without_plan: bool = True
    """When the planner finds no path: drive straight to the goal (as ``rg eval`` does), or
    answer ``no plan found`` without moving."""
    max_replans: int = 2
    """With the planner: when a waypoint is not reached (stuck, timed out, a slip), ask
    ``srv/plan`` again from the current pose, at most this many times per request (0: never)."""
    check_feasibility: bool = True
    """Refuse a goal the open hand could not hold there (``rg_common.feasibility``) with
    ``reply_err`` ``infeasible_pose``."""


def add_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--deadline-s", type=float, default=ServiceConfig.deadline_s,
                   help="hold when the hand state is older than this (default: %(default)s s)")
    p.add_argument("--pose-deadline-s", type=float, default=ServiceConfig.pose_deadline_s,
                   help="hold when the object pose is older than this (default: %(default)s s)")
    p.add_argument("--max-steps-per-waypoint", type=int, default=ServiceConfig.max_steps_per_waypoint,
                   help="control-step budget of each waypoint (default: %(default)s)")
    p.add_argument("--on-waypoint-failure", choices=[f.value for f in WaypointFailure],
                   default=ExecutionConfig.on_waypoint_failure.value,
                   help="when an intermediate waypoint cannot be reached (stuck, timed out): go on to the "
                        "next one, straight to the goal, or stop (default: %(default)s)")
    p.add_argument("--straight-without-plan", action=argparse.BooleanOptionalAction,
                   default=ServiceConfig.straight_without_plan,
                   help="when the planner finds no path, drive straight to the goal; --no-straight-without-plan "
                        "answers 'no plan found' without moving (default: straight)")
    p.add_argument("--reach-margin", type=float, default=0.0,
                   help="stop once the measured pose is within (1 - margin) x the tolerances (5 mm, 0.05): "
                        "0 for the sim's true pose, 0.1 with a tracker's noisy, late pose (default: %(default)s)")
    p.add_argument("--max-replans", type=int, default=ServiceConfig.max_replans,
                   help="with the planner: re-plan from the current pose when a waypoint is not reached, at most "
                        "this many times per request (default: %(default)s; 0: never)")
    p.add_argument("--replan-outside-mm", type=float, default=ExecutionConfig.replan_outside_m * 1000,
                   help="re-plan also when the object has left the workspace box by up to this much: from the "
                        "nearest pose inside the box, driven to first (default: %(default)s mm; 0: only from inside)")
    p.add_argument("--feasibility-check", action=argparse.BooleanOptionalAction, default=ServiceConfig.check_feasibility,
                   help="refuse goals the hand could not hold (reply_err infeasible_pose; default: on)")
    p.add_argument("--plan-timeout-s", type=float, default=ServiceConfig.plan_timeout_s,
                   help="how long to wait for srv/plan (default: %(default)s s)")


def service_config_from_args(args: argparse.Namespace) -> ServiceConfig:
    return ServiceConfig(deadline_s=args.deadline_s, pose_deadline_s=args.pose_deadline_s,
                         plan_timeout_s=args.plan_timeout_s, max_steps_per_waypoint=args.max_steps_per_waypoint,
                         execution=ExecutionConfig(WaypointFailure(args.on_waypoint_failure),
                                                   replan_outside_m=args.replan_outside_mm / 1000),
                         straight_without_plan=args.straight_without_plan, check_feasibility=args.feasibility_check,
                         max_replans=args.max_replans, reach_margin=args.reach_margin)


class ControllerReply(ManipulateReply, frozen=True):
    """The contract's ManipulateReply plus fields a client may ignore (the contract allows
    additions): ``waypoint_status`` per waypoint after the start in ``waypoints`` (``reached``,
    ``passed``, ``replanned``: not reached and a new path was planned from where the object
    was, ``failed``: the episode that ended the request, ``not_driven``), ``replans``: how many
    new paths were planned."""

    KIND: ClassVar[str] = "ManipulateReply"
    waypoint_status: tuple[str, ...] = ()
    replans: int = 0


class _Holding(Exception):
    """Inputs unusable right now (stale, two backends): hold and wait."""


class ControllerApp:
    def __init__(self, node: ServiceNode, cfg: ServiceConfig = ServiceConfig(), core: ControllerConfig | None = None):
        self.node = node
        self.cfg = cfg
        self.core = replace(core or ControllerConfig(), max_steps=cfg.max_steps_per_waypoint)
        if cfg.reach_margin:
            self.core = replace(self.core, reach_margin=cfg.reach_margin)
        h = node.hand
        self.rollers: Latest[RollerState] = node.subscribe_latest(keys.state_rollers(h), RollerState)
        node.clock = lambda: hand_time(self.rollers)  # the stack's one clock (rg_common.clock)
        self.pose: Latest[ObjectPose] = Latest()
        self._newest_pose_stamp = -math.inf
        self.replayed_poses = 0
        node.subscribe(keys.state_object_pose(h), ObjectPose, self._on_pose, trusted=POSE_SOURCES)
        if node.stack_key is None:
            log.warning("no stack key ($RG_STACK_KEY / $RG_STACK_KEY_FILE): state/object_pose is accepted from anyone")
        self.last_full_command: Latest[JointCommand] = Latest()
        node.subscribe(keys.cmd_joints(h), JointCommand, self._on_command)
        self.cmd_pub = node.publisher(keys.cmd_joints(h))
        self.progress_pub = node.publisher(keys.event_manipulate(h))
        self._backends: set[str] = set()
        self._backend_lock = threading.Lock()
        self.backend_changes = 0
        """Counts hand-backend tokens coming and going (a swap ends a motion in flight)."""
        node.watch_liveliness(keys.alive_all(h), self._on_alive)
        self.commands_sent = 0
        self.holding_reason = ""
        self._running = threading.Event()
        self._cancel = threading.Event()
        self._cancel_reason = ""
        self._estop: StopCommand | None = None
        node.subscribe(keys.cmd_stop(h), StopCommand, self._on_stop)
        node.serve(keys.srv_manipulate(h), ManipulateRequest, self.manipulate)
        node.serve(keys.srv_manipulate_cancel(h), CancelRequest, self.cancel)

    # ------------------------------------------------------------------ inputs
    def _on_command(self, msg: JointCommand, _key: str) -> None:
        if len(msg.names) == hand.N_JOINTS:
            self.last_full_command.put(msg)

    def _on_pose(self, msg: ObjectPose, _key: str) -> None:
        if self.node.stack_key is not None:
            if msg.stamp_s < self._newest_pose_stamp - REPLAY_SLACK_S:
                self.replayed_poses += 1
                return
            self._newest_pose_stamp = max(self._newest_pose_stamp, msg.stamp_s)
        self.pose.put(msg)

    def _on_stop(self, msg: StopCommand, _key: str) -> None:
        if msg.action == "stop":
            self._estop = msg
            if self._running.is_set():
                self._cancel_reason = "estop"
                self._cancel.set()
        else:
            self._estop = None
        self.node.log_event("warning" if msg.action == "stop" else "info",
                            f"e-stop: {msg.action}" + (f" ({msg.reason})" if msg.reason else ""))

    def cancel(self, req: CancelRequest) -> CancelReply:
        """``srv/manipulate/cancel``: end the running manipulation; answers once it has ended."""
        if not self._running.is_set():
            return CancelReply(False, "no manipulation running")
        t0 = time.monotonic()
        self._cancel_reason = "cancelled"
        self._cancel.set()
        deadline = t0 + CANCEL_WAIT_S
        while self._running.is_set() and time.monotonic() < deadline:
            time.sleep(0.001)
        if self._running.is_set():
            return CancelReply(True, f"cancel requested; the manipulation had not ended after {CANCEL_WAIT_S} s")
        self.node.log_event("info", "manipulation cancelled" + (f" ({req.reason})" if req.reason else ""))
        return CancelReply(True, f"manipulation ended {1e3 * (time.monotonic() - t0):.1f} ms after the request")

    def _on_alive(self, token: str, alive: bool) -> None:
        name = keys.service_of_alive_key(token)
        if name not in HAND_BACKENDS:
            return
        self._newest_pose_stamp = -math.inf  # a new backend has its own clock anchor
        with self._backend_lock:
            if alive:
                self._backends.add(name)
            else:
                self._backends.discard(name)
            self.backend_changes += 1

    def backends(self) -> set[str]:
        with self._backend_lock:
            return set(self._backends)

    def _hold(self, reason: str) -> None:
        if reason != self.holding_reason:
            self.node.log_event("warning", f"holding: {reason}")
            self.holding_reason = reason

    def _resume(self) -> None:
        if self.holding_reason:
            self.node.log_event("info", f"resuming after: {self.holding_reason}")
            self.holding_reason = ""

    def _inputs(self) -> tuple[RollerState, ObjectPose]:
        if len(self.backends()) > 1:
            raise _Holding(f"two hand backends alive ({', '.join(sorted(self.backends()))})")
        state = self.rollers.fresh(self.cfg.deadline_s)
        if state is None:
            raise _Holding(f"hand state older than {self.cfg.deadline_s} s")
        pose = self.pose.fresh(self.cfg.pose_deadline_s)
        if pose is None:
            raise _Holding(f"object pose older than {self.cfg.pose_deadline_s} s")
        if pose.stale:
            raise _Holding(f"object pose flagged stale by {pose.source} (no tag seen for {pose.quality.tag_age_s:.2f} s)")
        return state, pose

    # ------------------------------------------------------------------ service
    def manipulate(self, req: ManipulateRequest) -> ManipulateReply:
        if not hand.in_workspace(req.goal.position):
            raise MessageError(f"goal position {list(req.goal.pos_m)} outside the workspace "
                               f"±{hand.WORKSPACE_HALF_EXTENT_M} m", "out_of_workspace")
        if self.cfg.check_feasibility:
            require_feasible(req.object, req.goal)
        if self._estop is not None:
            raise MessageError("e-stop engaged" + (f" ({self._estop.reason})" if self._estop.reason else "")
                               + f": publish StopCommand resume on {keys.cmd_stop(self.node.hand)} first", "estopped")
        self._cancel.clear()
        self._running.set()
        try:
            return self._manipulate(req)
        finally:
            self._running.clear()
            self._cancel.clear()

    def _manipulate(self, req: ManipulateRequest) -> ManipulateReply:
        deadline = time.monotonic() + req.timeout_s
        # only samples published after the request arrived count: a pose from before a reset
        # (still younger than the deadline) would otherwise look like a jump, i.e. a drop
        counts = (self.rollers.count, self.pose.count)
        start_by = min(deadline, time.monotonic() + START_TIMEOUT_S)
        self.rollers.wait_newer(counts[0], max(0.0, start_by - time.monotonic()))
        self.pose.wait_newer(counts[1], max(0.0, start_by - time.monotonic()))
        try:
            _, pose0 = self._wait_inputs(start_by)
        except _Holding as e:
            raise MessageError(f"cannot start: {e}", "unavailable") from None
        start = pose0.pose
        if req.use_planner:
            plan = self._ask_plan(req.object, start, req.goal)
            if plan is None or (not plan.found and not self.cfg.straight_without_plan):
                e_p, e_q = pose_errors(req.goal, start)
                why = "planner unavailable" if plan is None else "no plan found"
                return ManipulateReply(False, why, start, e_p, e_q, 0, tuple(plan.waypoints) if plan else ())
            if plan.found:
                waypoints = tuple(plan.waypoints[1:-1]) + (req.goal,)
                reported = tuple(plan.waypoints[:-1]) + (req.goal,)
            else:
                self.node.log_event("info", f"no plan found in {plan.planning_time_s:.1f} s: driving straight to the goal")
                waypoints, reported = (req.goal,), (start, req.goal)
        else:
            waypoints = (req.goal,)
            reported = (start, req.goal)
        return self._drive(waypoints, reported, deadline, req.object, replan=req.use_planner)

    def _ask_plan(self, obj: str, start: Pose, goal: Pose) -> PlanReply | None:
        assert self.node.session is not None
        req = PlanRequest(start=start, goal=goal, object=obj)
        try:
            replies = list(self.node.session.get(keys.srv_plan(self.node.hand), payload=codec.encode(req),
                                                 encoding=codec.MSGPACK_ENCODING, timeout=self.cfg.plan_timeout_s))
        except zenoh.ZError as e:
            log.warning("srv/plan failed: %s", e)
            return None
        for r in replies:
            if r.ok is not None:
                try:
                    return codec.decode(PlanReply, r.ok.payload.to_bytes())
                except MessageError as e:
                    log.warning("bad PlanReply: %s", e)
            else:
                try:
                    err = codec.decode(ErrorReply, r.err.payload.to_bytes())
                    log.warning("srv/plan refused: %s: %s", err.error, err.detail)
                except MessageError:
                    log.warning("srv/plan error: %r", r.err.payload.to_bytes()[:200])
        return None

    def _wait_inputs(self, until: float) -> tuple[RollerState, ObjectPose]:
        while True:
            try:
                got = self._inputs()
                self._resume()
                return got
            except _Holding as e:
                self._hold(str(e))
                if time.monotonic() >= until or self.node.stopping:
                    raise
                self.rollers.wait_newer(self.rollers.count, 0.05)

    def _drive(self, waypoints: tuple[Pose, ...], reported: tuple[Pose, ...], deadline: float,
               object_name: str | None = None, replan: bool = False) -> ManipulateReply:
        """Drive through ``waypoints`` (the goal last) with the core's executor
        (``core.execution.WaypointRun``, the one the batch evaluation runs), one step per
        control period of the hand's clock (``stamp_s``): a waypoint that cannot be reached
        (stuck, timed out) is re-planned from the current pose (``replan``, at most
        ``max_replans`` times; the hand holds meanwhile) or passed on the way to the goal; the
        goal's episode decides success."""
        execution = replace(self.cfg.execution, max_replans=self.cfg.max_replans if replan and object_name else 0)
        run = WaypointRun(waypoints, self.core, execution, shape=known_shape(object_name))
        start = reported[0] if reported else waypoints[0]
        n = len(waypoints)
        self._progress("start", 0, n, waypoints[-1], None, 0)
        count = self.rollers.count
        period = self.core.control_period_s
        last_stamp = -math.inf
        last_cmd_stamp = -math.inf
        pose: Pose | None = None
        pose_stamp = -math.inf
        changes0 = self.backend_changes
        reason = ""
        while not run.done:
            if self._cancel.is_set():
                reason = self._cancel_reason or "cancelled"
                run.abort(Termination.TIMEOUT)
                break
            if self.node.stopping or time.monotonic() > deadline:
                run.abort(Termination.TIMEOUT)
                break
            if self.backend_changes != changes0:
                # another hand (or the same one restarted) would make the object's pose jump:
                # that is no drop, and no motion should continue on it unasked
                reason = "backend_changed"
                self.node.log_event("warning", "hand backend changed during the motion: stopped; ask again")
                run.abort(Termination.TIMEOUT)
                break
            if not self._wait_state(count, period):
                if not self._cancel.is_set():
                    self._hold(f"no hand state for {self.cfg.deadline_s} s")
                continue
            count = self.rollers.count
            try:
                rollers, obj = self._inputs()
            except _Holding as e:
                self._hold(str(e))
                continue
            self._resume()
            if rollers.stamp_s - last_stamp < period - STAMP_SLACK_S:
                continue  # the hand publishes faster than the control rate
            last_stamp = rollers.stamp_s
            pose, pose_stamp = obj.pose, obj.stamp_s
            # the hand's targets seed an episode only at its start (WaypointRun ignores them later)
            out = run.step(rollers.as_array(), pose, self._initial_targets() if run.state is None else None)
            if out.needs_plan:
                self._replan(run, object_name, pose, deadline)
                n = len(run.waypoints)
                waypoints = run.waypoints
                continue
            for end in out.ended:
                if end.next_index is not None:
                    self._progress("waypoint" if end.termination.success else "passed", end.index + 1, n,
                                   waypoints[end.index], pose, run.total_steps, end.termination.value)
            if out.targets is not None and not out.info.hold and not self._cancel.is_set():
                last_cmd_stamp = hand_time(self.rollers)
                self.cmd_pub.put(JointCommand.full(last_cmd_stamp, out.targets))
                self.commands_sent += 1
        last = run.outcomes[-1]
        success = run.success
        if success and pose_stamp <= last_cmd_stamp:
            confirmed = self._pose_after(last_cmd_stamp)
            if confirmed is None or not is_reached(self.core, *pose_errors(waypoints[-1], confirmed.pose)):
                success, reason = False, "unconfirmed"
            pose = confirmed.pose if confirmed is not None else pose
        # the last episode's event: the goal reached ("reached"), or why the motion ended there
        self._progress("done", last.index + 1, n, waypoints[last.index], pose, run.total_steps, last.termination.value)
        goal = waypoints[-1]
        if pose is None:
            pose = self.pose.get()[0].pose if self.pose.get() else goal
        e_p, e_q = pose_errors(goal, pose)
        if run.replans:
            reported = (start,) + run.waypoints
        return ControllerReply(success, reason or last.termination.value, pose, e_p, e_q, run.total_steps, reported,
                               waypoint_status=tuple(st.value for st in run.waypoint_status()), replans=run.replans)

    def _replan(self, run: WaypointRun, object_name: str | None, pose: Pose, deadline: float) -> None:
        """A waypoint was not reached: ask ``srv/plan`` from the current pose (the hand holds its
        targets meanwhile) and hand the new path, or None, to the run."""
        goal = run.waypoints[-1]
        failed = run.outcomes[-1]
        self._progress("replanning", failed.index + 1, len(run.waypoints), run.waypoints[failed.index], pose,
                       run.total_steps, failed.termination.value)
        plan = None
        start = run.plan_start(pose)  # the pose, or the nearest pose inside the workspace box
        if object_name and time.monotonic() < deadline and start is not None:
            plan = self._ask_plan(object_name, start, goal)
        if plan is not None and plan.found:
            path = tuple(plan.waypoints[1:-1]) + (goal,)
            self.node.log_event("info", f"re-planned from the current pose after {failed.termination.value}: "
                                        f"{len(path)} waypoints")
            run.replan(path)
        else:
            self.node.log_event("info", f"no new path after {failed.termination.value}: "
                                        f"{'object too far outside the workspace' if start is None else 'planner unavailable' if plan is None else 'no plan found'}")
            run.replan(None)
            end = run.outcomes[-1]
            if end.next_index is not None:  # passed, as without re-planning
                self._progress("passed", end.index + 1, len(run.waypoints), run.waypoints[end.index], pose,
                               run.total_steps, end.termination.value)

    def _wait_state(self, count: int, slice_s: float) -> bool:
        """Wait for a state sample newer than ``count`` (up to the deadline), in slices of one
        control period so that a cancel is seen at once."""
        end = time.monotonic() + self.cfg.deadline_s
        while not self._cancel.is_set():
            left = end - time.monotonic()
            if left <= 0:
                return False
            if self.rollers.wait_newer(count, min(slice_s, left)):
                return True
        return False

    def _pose_after(self, stamp_s: float) -> ObjectPose | None:
        """The first usable pose measured after ``stamp_s`` (None within the pose deadline)."""
        end = time.monotonic() + self.cfg.pose_deadline_s
        while True:
            got = self.pose.get()
            if got is not None and got[0].stamp_s > stamp_s and not got[0].stale:
                return got[0]
            left = end - time.monotonic()
            if left <= 0:
                return None
            self.pose.wait_newer(self.pose.count, left)

    def _initial_targets(self) -> np.ndarray | None:
        """What the joints are servoing to now: the hand's reported targets, else the last full
        command on cmd/joints, else None (the core then starts from the measurement)."""
        got = self.rollers.get()
        if got is not None and got[0].target is not None:
            return np.asarray(got[0].target)
        cmd = self.last_full_command.get()
        return np.asarray(cmd[0].position) if cmd else None

    def _progress(self, phase: str, index: int, count: int, goal: Pose, pose: Pose | None, steps: int, detail: str = "") -> None:
        e_p, e_q = pose_errors(goal, pose) if pose is not None else (0.0, 0.0)
        self.progress_pub.put(ProgressEvent(hand_time(self.rollers), phase, index, count, e_p, e_q, steps, detail, goal))
