"""Executing a path: the choice of the next waypoint, and ``WaypointPolicy`` in the MuJoCo sim
with a waypoint the hand cannot reach (4 cm along x: twice the workspace's half extent, beyond
what the fingers can push the cube)."""

from __future__ import annotations

import pytest

from rg_common.geometry import Pose
from rg_controller.core import ControllerConfig, Termination
from rg_controller.core.execution import ExecutionConfig, WaypointFailure, next_waypoint
from rg_controller.policy import WaypointPolicy

T = Termination
NEXT, GOAL, STOP = (ExecutionConfig(m) for m in WaypointFailure)


@pytest.mark.parametrize("cfg", [NEXT, GOAL, STOP])
def test_a_reached_waypoint_leads_to_the_next_and_the_reached_goal_ends(cfg):
    assert next_waypoint(cfg, 0, 3, T.REACHED) == 1
    assert next_waypoint(cfg, 1, 3, T.REACHED) == 2
    assert next_waypoint(cfg, 2, 3, T.REACHED) is None


@pytest.mark.parametrize("failure", [T.STUCK, T.TIMEOUT])
def test_an_unreached_intermediate_waypoint_is_passed_as_configured(failure):
    assert next_waypoint(NEXT, 0, 4, failure) == 1
    assert next_waypoint(GOAL, 0, 4, failure) == 3
    assert next_waypoint(STOP, 0, 4, failure) is None


@pytest.mark.parametrize("cfg", [NEXT, GOAL, STOP])
@pytest.mark.parametrize("failure", [T.STUCK, T.TIMEOUT, T.DROPPED])
def test_the_goal_episode_is_final_whatever_its_outcome(cfg, failure):
    assert next_waypoint(cfg, 3, 4, failure) is None


def test_a_drop_ends_the_manipulation_unless_asked_to_continue():
    assert next_waypoint(NEXT, 0, 3, T.DROPPED) is None
    assert next_waypoint(GOAL, 1, 3, T.DROPPED) is None
    assert next_waypoint(ExecutionConfig("next", continue_after_drop=True), 0, 3, T.DROPPED) == 1


def test_bad_calls_are_refused():
    with pytest.raises(ValueError):
        next_waypoint(NEXT, 3, 3, T.REACHED)
    with pytest.raises(ValueError):
        next_waypoint(NEXT, 0, 3, T.RUNNING)
    with pytest.raises(ValueError):
        ExecutionConfig("sideways")


# ------------------------------------------------------------------ in the sim
BEYOND_REACH = Pose.of([0.04, 0.0, 0.0], [1, 0, 0, 0])
CFG = ControllerConfig(max_steps=600)


def _run(sim, waypoints_after_reset, execution: ExecutionConfig) -> WaypointPolicy:
    from rg_lab.batch import EpisodeSpec, run_episode

    settled = sim.reset("cube", Pose.identity(), 0).pose
    wps = tuple(settled if w is None else w for w in waypoints_after_reset)
    policy = WaypointPolicy(wps, CFG, execution=execution)
    traj = run_episode(sim, EpisodeSpec("cube", Pose.identity(), seed=0, steps=CFG.max_steps * len(wps) + 1), policy)
    assert traj.grasp_ok
    return policy


@pytest.mark.slow
def test_the_policy_passes_an_unreachable_waypoint_and_reaches_the_goal(sim):
    policy = _run(sim, (BEYOND_REACH, None), NEXT)  # None: back to the settled start
    (i0, t0, n0), (i1, t1, n1) = policy.outcomes
    assert (i0, i1) == (0, 1)
    assert t0 in (T.STUCK, T.TIMEOUT) and n0 > 0
    assert t1 is T.REACHED
    assert policy.termination is T.REACHED
    assert (policy.reached_waypoints, policy.passed_waypoints) == (1, 1)
    assert policy.total_steps == n0 + n1


@pytest.mark.slow
def test_stop_mode_ends_at_the_unreachable_waypoint(sim):
    policy = _run(sim, (BEYOND_REACH, None), STOP)
    assert [i for i, _, _ in policy.outcomes] == [0]
    assert policy.termination in (T.STUCK, T.TIMEOUT)
    assert (policy.reached_waypoints, policy.passed_waypoints) == (0, 0)


@pytest.mark.slow
def test_goal_mode_skips_the_rest_of_the_path(sim):
    other_side = Pose.of([-0.04, 0.0, 0.0], [1, 0, 0, 0])
    policy = _run(sim, (BEYOND_REACH, other_side, None), GOAL)
    assert [i for i, _, _ in policy.outcomes] == [0, 2]
    assert policy.termination is T.REACHED
    assert (policy.reached_waypoints, policy.passed_waypoints) == (1, 2)


# ------------------------------------------------------------------ closed loop: re-planning
def _drive_until_plan_or_end(run, pose=Pose.identity()):
    import numpy as np

    q = np.zeros(12)
    for _ in range(100):
        out = run.step(q, pose, q if run.state is None else None)
        if out.needs_plan or out.targets is None:
            return out
    raise AssertionError("the run neither ended nor asked for a plan")


FAR = Pose.of([0.01, 0.0, 0.0], [1, 0, 0, 0])
SHORT = ControllerConfig(max_steps=3)  # the object never moves here: every far waypoint times out


def test_a_failed_waypoint_asks_for_a_plan_and_the_new_path_replaces_the_rest():
    from rg_controller.core.execution import WaypointRun, WaypointStatus as S

    run = WaypointRun((FAR, FAR), SHORT, ExecutionConfig(max_replans=2))
    out = _drive_until_plan_or_end(run)
    assert out.needs_plan and out.targets is None and run.index == 0 and not run.done
    assert out.ended[-1].termination is T.TIMEOUT and out.ended[-1].replan
    here = Pose.identity()  # the new path: straight to where the object already is
    run.replan((here,))
    out = _drive_until_plan_or_end(run)
    assert run.done and run.success and run.termination is T.REACHED
    assert run.waypoints == (FAR, here) and run.replans == 1
    assert run.waypoint_status() == (S.REPLANNED, S.REACHED)
    with pytest.raises(RuntimeError):
        run.replan((here,))


def test_without_a_new_path_the_failure_rules_apply():
    from rg_controller.core.execution import WaypointRun, WaypointStatus as S

    run = WaypointRun((FAR, FAR), SHORT, ExecutionConfig(max_replans=2))
    assert _drive_until_plan_or_end(run).needs_plan
    run.replan(None)  # no path: the NEXT rule passes waypoint 0
    assert run.index == 1 and run.passed_waypoints == 1
    assert _drive_until_plan_or_end(run).needs_plan  # the goal failed too: one more try
    run.replan(None)
    assert run.done and not run.success and run.termination is T.TIMEOUT and run.replans == 0
    assert run.waypoint_status() == (S.PASSED, S.FAILED)


def test_replans_are_bounded():
    from rg_controller.core.execution import WaypointRun, WaypointStatus as S

    run = WaypointRun((FAR,), SHORT, ExecutionConfig(max_replans=2))
    asked = 0
    while True:
        out = _drive_until_plan_or_end(run)
        if not out.needs_plan:
            break
        asked += 1
        run.replan((FAR,))
    assert asked == 2 and run.replans == 2 and run.done and run.termination is T.TIMEOUT
    assert run.waypoint_status() == (S.REPLANNED, S.REPLANNED, S.FAILED)
    # without re-planning (the default) the run never asks
    plain = WaypointRun((FAR,), SHORT)
    assert not _drive_until_plan_or_end(plain).needs_plan and plain.done
    with pytest.raises(ValueError):
        ExecutionConfig(max_replans=-1)


def test_a_replan_starts_inside_the_workspace_box():
    import math

    import numpy as np

    from rg_common import hand
    from rg_controller.core.execution import replan_start

    hx, hy, hz = hand.WORKSPACE_HALF_EXTENT_M
    q = (math.cos(0.3), 0.0, math.sin(0.3), 0.0)
    inside = Pose.of([hx - 0.001, 0.0, -hz + 0.001], q)
    assert replan_start(inside, 0.01) is inside
    # 4 mm beyond +x and 3 mm below -z: the box's corner point nearest it, same orientation
    out = replan_start(Pose.of([hx + 0.004, 0.002, -hz - 0.003], q), 0.01)
    assert out is not None and np.allclose(out.position, [hx, 0.002, -hz], atol=1e-12)
    assert np.allclose(out.quat, q, atol=1e-12)
    assert replan_start(Pose.of([0.0, hy + 0.0101, 0.0], q), 0.01) is None  # left the hand's reach
    assert replan_start(Pose.of([0.0, hy + 0.001, 0.0], q), 0.0) is None  # 0: only from inside the box
    assert replan_start(Pose.of([math.nan, 0.0, 0.0], q), 0.01) is None
    for bad in (-0.001, math.inf, math.nan):
        with pytest.raises(ValueError):
            ExecutionConfig(replan_outside_m=bad)


def test_a_run_outside_the_box_replans_from_the_box_and_drives_back_into_it_first():
    import numpy as np

    from rg_common import hand
    from rg_controller.core.execution import WaypointRun, WaypointStatus as S

    hx = hand.WORKSPACE_HALF_EXTENT_M[0]
    outside = Pose.of([hx + 0.003, 0.0, 0.0], [1, 0, 0, 0])  # the object, 3 mm beyond +x
    run = WaypointRun((FAR,), SHORT, ExecutionConfig(max_replans=1))
    assert _drive_until_plan_or_end(run, outside).needs_plan
    start = run.plan_start(outside)
    assert start is not None and np.allclose(start.position, [hx, 0.0, 0.0])
    run.replan((FAR,))  # the planner's path from ``start``
    assert run.waypoints == (FAR, start, FAR) and run.index == 1 and run.replans == 1
    # the shift back (3 mm: within the 5 mm tolerance) is reached at once, then the goal is driven
    _drive_until_plan_or_end(run, outside)
    assert run.done and run.waypoint_status() == (S.REPLANNED, S.REACHED, S.FAILED)
    # too far out: no start, and the run goes on by the failure rules
    run = WaypointRun((FAR,), SHORT, ExecutionConfig(max_replans=1))
    gone = Pose.of([hx + 0.02, 0.0, 0.0], [1, 0, 0, 0])
    assert _drive_until_plan_or_end(run, gone).needs_plan and run.plan_start(gone) is None
    run.replan(None)
    assert run.done and run.replans == 0 and run.waypoint_status() == (S.FAILED,)
    with pytest.raises(RuntimeError):
        run.plan_start(gone)


def test_an_abort_while_waiting_for_a_plan_ends_the_run_with_the_failure():
    from rg_controller.core.execution import WaypointRun, WaypointStatus as S

    run = WaypointRun((FAR, FAR), SHORT, ExecutionConfig(max_replans=1))
    assert _drive_until_plan_or_end(run).needs_plan
    run.abort()
    assert run.done and run.termination is T.TIMEOUT and run.waypoint_status() == (S.FAILED, S.NOT_DRIVEN)


@pytest.mark.slow
def test_the_policy_replans_from_the_current_pose_in_the_sim(sim):
    """An unreachable waypoint (4 cm along x) fails with the cube pushed just past the
    workspace box's +x face; the planner is asked from the nearest pose inside the box and
    answers with the settled start: the run drives back into the box, then to the start."""
    from rg_common import hand
    from rg_lab.batch import EpisodeSpec, run_episode
    from rg_controller.core.execution import WaypointStatus as S

    settled = sim.reset("cube", Pose.identity(), 0).pose
    asked = []

    def planner(pose):
        asked.append(pose)
        return (settled,)

    policy = WaypointPolicy((BEYOND_REACH, BEYOND_REACH), CFG, execution=ExecutionConfig(max_replans=1), planner=planner)
    traj = run_episode(sim, EpisodeSpec("cube", Pose.identity(), seed=0, steps=3 * CFG.max_steps + 1), policy)
    assert traj.grasp_ok and policy.termination is T.REACHED
    # where the failed episode left the cube: beyond the box's +x face, by less than 10 mm
    k = policy.outcomes[0][2]
    hx = hand.WORKSPACE_HALF_EXTENT_M[0]
    left = traj.object_pos_m[k]
    assert hx < left[0] < hx + 0.010 and hand.in_workspace(left, margin_m=0.010)
    assert len(asked) == 1 and abs(asked[0].position[0] - hx) < 1e-12
    assert abs(asked[0].position[1] - left[1]) < 1e-9 and abs(asked[0].position[2] - left[2]) < 1e-9
    assert policy.run.waypoints[1] == asked[0]
    assert policy.run.waypoint_status() == (S.REPLANNED, S.REACHED, S.REACHED)
