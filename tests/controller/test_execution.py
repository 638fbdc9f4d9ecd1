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
