"""The batched grasp-feasibility test equals rg_common's grasp_feasibility pose by pose, and the
RRT's candidates are then feasible (issue 20)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from rg_common.contact_geometry import object_shape
from rg_common.feasibility import grasp_feasibility
from rg_common.geometry import Pose
from rg_common.hand import WORKSPACE_HALF_EXTENT_M
from rg_common.objects import OBJECT_NAMES
from rg_common.quat import random_quat_many
from rg_planner.core import ThresholdScorer, plan
from rg_planner.core import rrt
from rg_planner.core.feasible import GraspFeasibility

from tests.planner._support import FAST, cube_quarter_turn


def _check_against_grasp_feasibility(name: str, n: int) -> None:
    rng = np.random.default_rng(sum(map(ord, name)))
    half = np.asarray(WORKSPACE_HALF_EXTENT_M) + 0.01  # some outside the (margin-grown) box too
    poses = np.hstack([rng.uniform(-half, half, (n, 3)), random_quat_many(rng, n)])
    shape = object_shape(name)
    want = np.array([grasp_feasibility(shape, Pose.of(p[:3], p[3:])).ok for p in poses])
    got = GraspFeasibility(shape)(poses)
    assert 0 < want.sum() < len(want)  # both answers occur: the comparison means something
    np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("name", ["cube", "mug"])
def test_batched_feasibility_equals_grasp_feasibility(name):
    _check_against_grasp_feasibility(name, 24)


@pytest.mark.slow
@pytest.mark.parametrize("name", OBJECT_NAMES)
def test_batched_feasibility_equals_grasp_feasibility_all_objects(name):
    _check_against_grasp_feasibility(name, 150)


def test_batched_feasibility_refuses_bad_shapes():
    f = GraspFeasibility(object_shape("cube"))
    with pytest.raises(ValueError):
        f(np.zeros((3, 6)))
    assert f(np.zeros((0, 7))).shape == (0,)


def _candidates(feasible):
    """The random candidates (not the goal) a 2-restart search expands toward."""
    seen: list[np.ndarray] = []
    original = rrt.direction_steps

    def spy(near, cand, direction, cfg):
        seen.append(cand.copy())
        return original(near, cand, direction, cfg)

    start, goal = cube_quarter_turn()
    rrt.direction_steps = spy
    try:
        r = plan(start, goal, ThresholdScorer(), "cube", dataclasses.replace(FAST, restarts=2), seed=0, feasible=feasible)
    finally:
        rrt.direction_steps = original
    goal_row = np.concatenate([goal.position, goal.quat])
    return r, np.array([c for c in seen if not np.allclose(c, goal_row)])


def test_rrt_candidates_are_all_feasible():
    feasible = GraspFeasibility(object_shape("cube"))
    r, cands = _candidates(feasible)
    assert r.found and len(cands) >= 5
    assert feasible(cands).all()
    free, free_cands = _candidates(None)  # Algorithm 1 as written draws infeasible ones too
    assert free.found and not feasible(free_cands).all()
    again, _ = _candidates(feasible)  # seeded: the same path again
    assert [w.position.tolist() for w in again.waypoints] == [w.position.tolist() for w in r.waypoints]


def _tree_nodes(r) -> np.ndarray:
    """Every node the search added (not the root, not the goal of a found path)."""
    rows = []
    for t in r.traces:
        last = len(t.poses) - 1 if t.path_indices else len(t.poses)
        rows.append(t.poses[1:last])
    return np.vstack(rows)


def test_rrt_tree_steps_are_all_feasible():
    """With a feasibility test every expansion also stops at its first step the hand cannot
    hold (``feasible_steps``), so no waypoint is such a pose; candidates alone do not ensure it:
    a step toward a feasible candidate can cross poses the hand cannot hold."""
    feasible = GraspFeasibility(object_shape("mug"))  # the mug's handle: many poses the hand cannot hold
    start, goal = cube_quarter_turn()
    cfg = dataclasses.replace(FAST, restarts=3, max_iterations=300)
    r = plan(start, goal, ThresholdScorer(), "mug", cfg, seed=0, feasible=feasible)
    nodes = _tree_nodes(r)
    assert r.found and len(nodes) >= 10
    assert feasible(nodes).all()
    middle = np.array([np.concatenate([w.position, w.quat]) for w in r.waypoints[1:-1]]).reshape(-1, 7)
    assert feasible(middle).all()
    loose = plan(start, goal, ThresholdScorer(), "mug", dataclasses.replace(cfg, feasible_steps=False), seed=0,
                 feasible=feasible)
    assert not feasible(_tree_nodes(loose)).all()


def test_infeasible_everywhere_spends_iterations_without_error():
    start, goal = cube_quarter_turn()
    r = plan(start, goal, ThresholdScorer(), None, dataclasses.replace(FAST, max_iterations=20, p_goal=0.0), seed=0,
             feasible=lambda poses: np.zeros(len(poses), dtype=bool))
    assert not r.found and r.iterations == 20 and r.nodes == 1


def test_feasibility_cost_per_candidate_is_small():
    """Measured, not timed: one call per 32 candidates (the costly part is the call)."""
    calls = []
    f = GraspFeasibility(object_shape("mug"))

    def counting(poses):
        calls.append(len(poses))
        return f(poses)

    start, goal = cube_quarter_turn()
    r = plan(start, goal, ThresholdScorer(math.radians(30), 0.008), "mug",
             dataclasses.replace(FAST, max_iterations=200, feasible_steps=False), seed=1, feasible=counting)
    assert calls and set(calls) == {rrt.FEASIBLE_BATCH}
    assert len(calls) <= r.iterations  # far fewer calls than candidates
