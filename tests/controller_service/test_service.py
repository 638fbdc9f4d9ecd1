"""The controller service driving the sim service through real Zenoh (both as subprocesses).

Acceptance of the controller issue: the cube, from the workspace centre, reaches 90 degrees
about each of x, y and z and a 1 cm translation along each axis within the success thresholds
(5 mm, eq. 5 error 0.05); stopping the sim mid-motion stops the commands; a restarted sim
serves a new request without restarting the controller.
"""

from __future__ import annotations

import threading
import math
import time

import msgpack
import pytest
from rg_common import codec, keys
from rg_common.geometry import Pose, pose_errors
from rg_common.messages import (
    ManipulateReply,
    ManipulateRequest,
    PlanReply,
    PlanRequest,
    ProgressEvent,
    ResetReply,
    ResetRequest,
)
from rg_common.runtime import answer_query
from rg_stack.clients import ServiceError, call

from tests.controller_goals import ACCEPTANCE_GOALS
from tests.zenoh_helpers import (
    Liveliness,
    client,
    python_module,
    router,
    spawn,
    stop,
    wait_for,
)

RATE = "2.0"  # the sim runs twice as fast as real time; the controller follows the sim's clock
GOALS = ACCEPTANCE_GOALS


@pytest.fixture(scope="module")
def stack():
    with router() as ep:
        procs = {"sim": spawn(python_module("rg_sim", "--connect", ep, "--rate-factor", RATE, "--log-level", "WARNING")),
                 "controller": spawn(python_module("rg_controller", "--connect", ep, "--log-level", "WARNING"))}
        try:
            with client(ep) as s:
                live = Liveliness(s, keys.alive_all())
                try:
                    assert wait_for(lambda: {keys.alive("sim"), keys.alive("controller")} <= set(live.present), 30.0), \
                        [p.poll() for p in procs.values()]
                finally:
                    live.close()
                yield ep, s, procs
        finally:
            for p in procs.values():
                stop(p)


def _reset(s, obj="cube") -> ResetReply:
    reply = call(s, keys.srv_sim_reset(), ResetRequest(obj, Pose.identity(), seed=0), ResetReply, 30.0)
    assert reply.ok
    return reply


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(GOALS))
def test_cube_reaches_goal_from_the_centre(stack, name):
    _, s, _ = stack
    _reset(s)
    reply = call(s, keys.srv_manipulate(), ManipulateRequest("cube", GOALS[name], use_planner=False, timeout_s=30.0),
                 ManipulateReply, 45.0)
    assert reply.success, reply
    assert reply.pos_error_m < 0.005 and reply.orientation_error < 0.05
    assert 0 < reply.steps <= 600


def test_goal_outside_the_workspace_is_refused(stack):
    _, s, _ = stack
    with pytest.raises(ServiceError) as e:
        call(s, keys.srv_manipulate(), ManipulateRequest("cube", Pose.of([0.05, 0, 0], [1, 0, 0, 0]), False, 5.0), ManipulateReply, 10.0)
    assert e.value.error == "out_of_workspace"
    # a goal the open hand could not hold (the rectangular prism turned 90 deg about z overlaps
    # fingers B and C even fully open) is refused before anything moves
    c = math.cos(math.pi / 4)
    with pytest.raises(ServiceError) as e:
        call(s, keys.srv_manipulate(), ManipulateRequest("rectangular", Pose.of([0, 0, 0], [c, 0, 0, c]), False, 5.0),
             ManipulateReply, 10.0)
    assert e.value.error == "infeasible_pose" and "finger B" in e.value.detail
    # a malformed request from a plain client gets the codec's error, the service lives on
    replies = list(s.get(keys.srv_manipulate(), payload=msgpack.packb({"object": "cube", "goal": {"pos_m": [0, 0, 0], "quat_wxyz": [0, 0, 0, 0]}}), timeout=10))
    assert replies[0].err is not None
    assert msgpack.unpackb(replies[0].err.payload.to_bytes())["error"] == "bad_quaternion"


@pytest.mark.slow
def test_sim_stopped_mid_motion_stops_commands_and_a_restarted_sim_is_served(stack):
    ep, s, procs = stack
    _reset(s)
    last = {"state": 0.0, "cmd": 0.0}
    subs = [s.declare_subscriber(keys.state_rollers(), lambda _x: last.__setitem__("state", time.monotonic())),
            s.declare_subscriber(keys.cmd_joints(), lambda _x: last.__setitem__("cmd", time.monotonic()))]
    try:
        goal = GOALS["rot +z 90"]
        result: dict = {}
        worker = threading.Thread(target=lambda: result.setdefault("r", _try_manipulate(s, goal, 4.0)))
        worker.start()
        assert wait_for(lambda: last["cmd"] > 0 and time.monotonic() - last["cmd"] < 0.05, 10.0), "controller never commanded"
        time.sleep(0.5)
        stop(procs["sim"])
        t_stop = time.monotonic()
        time.sleep(1.0)
        # the controller commands only on fresh state: its last command follows the last state
        # sample by less than the deadline (0.1 s) + 100 ms
        assert last["cmd"] - last["state"] < 0.2, (last, t_stop)
        worker.join(timeout=30)
        assert result["r"] is not None and not result["r"].success
        # restart the sim: the same controller serves a new request
        procs["sim"] = spawn(python_module("rg_sim", "--connect", ep, "--rate-factor", RATE, "--log-level", "WARNING"))
        live = Liveliness(s, keys.alive("sim"))
        try:
            assert wait_for(lambda: live.present, 30.0)
        finally:
            live.close()
        _reset(s)
        reply = call(s, keys.srv_manipulate(), ManipulateRequest("cube", GOALS["+1 cm x"], use_planner=False, timeout_s=30.0),
                     ManipulateReply, 45.0)
        assert reply.success, reply
    finally:
        for sub in subs:
            sub.undeclare()


def _try_manipulate(s, goal, timeout_s) -> ManipulateReply | None:
    try:
        return call(s, keys.srv_manipulate(), ManipulateRequest("cube", goal, use_planner=False, timeout_s=timeout_s),
                    ManipulateReply, timeout_s + 10)
    except ServiceError:
        return None


BEYOND_REACH = Pose.of([0.04, 0.0, 0.0], [1, 0, 0, 0])
"""Twice the workspace's half extent along x: the fingers cannot push the cube there."""


def _manipulate_with_scripted_planner(s, answers, goal: Pose = GOALS["rot +z 90"]):
    """The test plays the planner (a real queryable on srv/plan): the i-th request gets
    ``answers[i](request)``. Returns the requests, the reply (with the controller's added
    fields) and the progress events."""
    from rg_controller.app import ControllerReply

    asked: list[PlanRequest] = []

    def plan(req: PlanRequest) -> PlanReply:
        asked.append(req)
        return answers[min(len(asked), len(answers)) - 1](req)

    events: list[ProgressEvent] = []
    planner = s.declare_queryable(keys.srv_plan(), lambda q: answer_query(q, keys.srv_plan(), PlanRequest, plan))
    progress = s.declare_subscriber(keys.event_manipulate(), lambda smp: events.append(
        codec.decode(ProgressEvent, smp.payload.to_bytes())))
    try:
        reply = call(s, keys.srv_manipulate(), ManipulateRequest("cube", goal, use_planner=True, timeout_s=40.0),
                     ControllerReply, 60.0)
    finally:
        planner.undeclare()
        progress.undeclare()
    assert wait_for(lambda: any(e.phase == "done" for e in events), 5.0), events
    return asked, reply, [(e.phase, e.waypoint_index, e.detail) for e in events]


# out of reach (the cube ends about 1.8 cm short of it, stuck or timed out) but, unlike
# BEYOND_REACH, the push leaves the cube inside the workspace, where a planner can start
OUT_OF_REACH = Pose.of([0.035, 0.0, -0.01], [1, 0, 0, 0])


def _through_beyond_reach(req: PlanRequest) -> PlanReply:
    return PlanReply(True, (req.start, OUT_OF_REACH, req.goal), (0.9, 0.9), 1, 3, 0.0)


@pytest.mark.slow
def test_a_planned_waypoint_that_cannot_be_reached_is_replanned_from_where_the_object_is(stack):
    """The first path goes through a waypoint beyond the hand's reach; when the controller
    cannot reach it (stuck or timed out) it asks srv/plan again from the cube's current pose,
    drives the new path (straight to the goal) and reports the waypoint as re-planned."""
    _, s, _ = stack
    settled = _reset(s).pose
    straight = lambda req: PlanReply(True, (req.start, req.goal), (0.9,), 1, 2, 0.0)  # noqa: E731
    asked, reply, phases = _manipulate_with_scripted_planner(s, [_through_beyond_reach, straight])
    assert len(asked) == 2 and all(a.object == "cube" for a in asked)
    assert pose_errors(settled, asked[0].start)[0] < 0.005
    # re-planned from where the push towards the unreachable waypoint left the cube
    assert pose_errors(asked[0].start, asked[1].start)[0] > 0.001
    assert reply.success and reply.pos_error_m < 0.005 and reply.orientation_error < 0.05, reply
    assert reply.replans == 1 and reply.waypoint_status == ("replanned", "reached")
    assert len(reply.waypoints) == 3 and reply.waypoints[1] == OUT_OF_REACH
    replanning = [p for p in phases if p[0] == "replanning"]
    assert len(replanning) == 1 and replanning[0][1] == 1 and replanning[0][2] in ("stuck", "timeout"), phases
    assert phases[-1] == ("done", 2, "reached"), phases


@pytest.mark.slow
def test_a_replan_from_just_outside_the_workspace_starts_on_the_box_face(stack):
    """The cube grasped 3 mm beyond the box's +y face and pushed on toward twice the half extent (out of reach):
    the re-plan request starts from the nearest pose inside the box (y on the face, the cube's
    orientation), the path drives that shift first, then the goal (ExecutionConfig.replan_outside_m)."""
    from rg_common import hand

    _, s, _ = stack
    face_m = hand.WORKSPACE_HALF_EXTENT_M[1]
    outside = Pose.of([0.0, face_m + 0.003, 0.0], [1, 0, 0, 0])
    reset = call(s, keys.srv_sim_reset(), ResetRequest("cube", outside, seed=0), ResetReply, 30.0)
    assert reset.ok and reset.pose.pos_m[1] > face_m, reset
    pressed = Pose.of([0.0, 2 * face_m, 0.0], [1, 0, 0, 0])
    through = lambda req: PlanReply(True, (req.start, pressed, req.goal), (0.9, 0.9), 1, 3, 0.0)  # noqa: E731
    straight = lambda req: PlanReply(True, (req.start, req.goal), (0.9,), 1, 2, 0.0)  # noqa: E731
    asked, reply, phases = _manipulate_with_scripted_planner(s, [through, straight], GOALS["+1 cm y"])
    assert len(asked) == 2, phases
    start = asked[1].start
    assert start.pos_m[1] == pytest.approx(face_m, abs=1e-9), start  # on the face, not where the cube is
    assert hand.in_workspace(start.pos_m)
    assert reply.replans == 1 and reply.waypoint_status[0] == "replanned", reply
    # reported: the start, the pressed waypoint (re-planned), the shift onto the face, the goal
    assert len(reply.waypoints) == 4 and reply.waypoints[2].pos_m[1] == pytest.approx(face_m, abs=1e-9), reply.waypoints
    assert reply.waypoints[2].quat_wxyz == start.quat_wxyz
    assert reply.success, reply


@pytest.mark.slow
def test_without_a_new_path_the_unreached_waypoint_is_passed_on_the_way_to_the_goal(stack):
    """The re-plan finds nothing: the controller passes the waypoint and drives on to the goal.
    The goal is the 1 cm shift toward the waypoint (the cube, pushed toward the unreachable
    waypoint, stops about 1.8 cm short of it, ~7 mm past the goal): with the 90-degree turn the
    other tests use, the leg from there also stalled now and then on a loaded CI machine, and
    its own re-plan request made this test's count wrong (3 requests instead of 2)."""
    _, s, _ = stack
    _reset(s)
    nothing = lambda req: PlanReply(False, (), (), 500, 1, 1.0)  # noqa: E731
    asked, reply, phases = _manipulate_with_scripted_planner(s, [_through_beyond_reach, nothing], GOALS["+1 cm x"])
    assert len(asked) == 2
    assert reply.success, reply
    assert reply.replans == 0 and reply.waypoint_status == ("passed", "reached")
    assert len(reply.waypoints) == 3
    passed = [p for p in phases if p[0] == "passed"]
    assert len(passed) == 1 and passed[0][1] == 1 and passed[0][2] in ("stuck", "timeout"), phases
    assert phases[-1] == ("done", 2, "reached"), phases


def test_without_a_plan_the_controller_drives_straight_to_the_goal(stack):
    """A planner that finds nothing (found: false): the default service drives straight, as
    condition 3 and ``rg eval`` do, and reports start and goal as the waypoints."""
    _, s, _ = stack
    settled = _reset(s).pose
    goal = GOALS["+1 cm x"]

    def plan(req: PlanRequest) -> PlanReply:
        return PlanReply(False, (), (), 500, 1, 5.0)

    planner = s.declare_queryable(keys.srv_plan(), lambda q: answer_query(q, keys.srv_plan(), PlanRequest, plan))
    try:
        reply = call(s, keys.srv_manipulate(), ManipulateRequest("cube", goal, use_planner=True, timeout_s=30.0),
                     ManipulateReply, 45.0)
    finally:
        planner.undeclare()
    assert reply.success, reply
    assert reply.pos_error_m < 0.005 and reply.orientation_error < 0.05
    assert len(reply.waypoints) == 2
    assert pose_errors(settled, reply.waypoints[0])[0] < 0.005
    assert reply.waypoints[1] == goal
