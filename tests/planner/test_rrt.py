"""Algorithm 1 against synthetic classifiers whose reachable sets are known exactly."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from rg_common.geometry import Pose, quat_angle_between, quat_from_axis_angle
from rg_common.hand import in_workspace
from rg_common.quat import quat_angle_many
from rg_planner.core import (
    ConstantScorer,
    PlannerConfig,
    Scorer,
    SmoothScorer,
    ThresholdScorer,
    plan,
)

from tests.planner._support import FAST, FakeClock, RecordingScorer, cube_quarter_turn, random_queries, rows

REACH = ThresholdScorer()  # reachable iff rotation < 40 deg and translation < 1 cm


def assert_valid_path(result, start: Pose, goal: Pose, scorer: ThresholdScorer = REACH) -> None:
    assert result.found
    assert result.waypoints[0] is start and result.waypoints[-1] is goal
    assert len(result.edge_scores) == len(result.nominal_edge_scores) == len(result.waypoints) - 1
    pts = rows(result.waypoints)
    assert scorer.reachable(pts[:-1], pts[1:]).all(), "an edge outside the known reachable set"
    assert all(s > FAST.threshold for s in result.nominal_edge_scores)


def test_synthetic_scorers_follow_the_protocol():
    for s in (REACH, SmoothScorer(), ConstantScorer()):
        assert isinstance(s, Scorer)


def test_cube_quarter_turn_every_edge_reachable():
    start, goal = cube_quarter_turn()
    r = plan(start, goal, REACH, None, FAST, seed=0)
    assert_valid_path(r, start, goal)
    assert 3 <= len(r.waypoints) - 1 <= FAST.max_path_edges  # 90 deg needs >= 3 edges of < 40 deg
    assert r.iterations <= FAST.max_iterations and r.nodes >= 1 and r.planning_time_s >= 0.0


def test_random_queries_every_edge_reachable_and_ends_exact():
    for i, (start, goal) in enumerate(random_queries(12, seed=1, min_rot_rad=0.5, max_rot_rad=2.5)):
        r = plan(start, goal, REACH, None, FAST, seed=i)
        assert r.found, i
        assert_valid_path(r, start, goal)
        assert len(r.waypoints) >= 3  # Algorithm 1 connects through at least one new node


def test_same_seed_same_path_other_seed_other_tree():
    start, goal = cube_quarter_turn()
    a = plan(start, goal, REACH, None, FAST, seed=5)
    b = plan(start, goal, REACH, None, FAST, seed=5)
    c = plan(start, goal, REACH, None, FAST, seed=6)
    assert a.waypoints == b.waypoints and a.edge_scores == b.edge_scores
    assert (a.iterations, a.nodes, a.scorer_calls) == (b.iterations, b.nodes, b.scorer_calls)
    np.testing.assert_array_equal(a.trace.poses, b.trace.poses)
    assert not np.array_equal(a.trace.poses, c.trace.poses) or a.waypoints != c.waypoints


def test_global_rng_is_neither_used_nor_touched():
    start, goal = cube_quarter_turn()
    np.random.seed(0)
    a = plan(start, goal, REACH, None, FAST, seed=3)
    np.random.seed(1)
    state = np.random.get_state()[1].copy()
    b = plan(start, goal, REACH, None, FAST, seed=3)
    assert a.waypoints == b.waypoints
    np.testing.assert_array_equal(np.random.get_state()[1], state)


def _totals(queries, config):
    results = [plan(s, g, REACH, None, config, seed=i) for i, (s, g) in enumerate(queries)]
    found = [r for r in results if r.found]
    return (len(found), sum(r.scorer_calls for r in results),
            float(np.mean([len(r.waypoints) - 1 for r in found])) if found else math.inf)


@pytest.mark.slow
def test_goal_bias_and_rejection_shorten_planning():
    queries = random_queries(20, seed=7, min_rot_rad=math.radians(60), max_rot_rad=math.radians(120))
    base = dataclasses.replace(FAST, max_iterations=200)
    found, calls, edges = _totals(queries, base)
    found_ng, calls_ng, _ = _totals(queries, dataclasses.replace(base, p_goal=0.0))
    found_nr, calls_nr, edges_nr = _totals(queries, dataclasses.replace(base, p_reject=0.0))
    assert found == len(queries)
    # goal bias: far more queries solved, with a fraction of the classifier calls
    assert found_ng < found and 3 * calls < calls_ng
    # rejection: fewer classifier calls and shorter paths (paper: "converge faster ... shorter path")
    assert found_nr == len(queries)
    assert calls < 0.9 * calls_nr and edges < edges_nr


@pytest.mark.parametrize("scorer", [ConstantScorer(0.0), ThresholdScorer(math.radians(1.0), 0.001)],
                         ids=["zero-everywhere", "tiny-motions-only"])
def test_impossible_query_fails_within_the_budget(scorer):
    start, goal = cube_quarter_turn()
    cfg = dataclasses.replace(FAST, max_iterations=60, restarts=2)
    r = plan(start, goal, scorer, None, cfg, seed=0)
    assert not r.found and r.waypoints == () and r.edge_scores == () and r.best_restart is None
    assert r.iterations == 2 * cfg.max_iterations and not r.timed_out
    assert r.nodes == 2  # nothing but the roots: no 6 mm / 11 deg step is ever reachable


def test_timeout_on_the_injected_clock():
    start, goal = cube_quarter_turn()
    clock = FakeClock(dt_s=0.1)
    cfg = dataclasses.replace(FAST, timeout_s=1.0, restarts=3)
    r = plan(start, goal, ConstantScorer(0.0), None, cfg, seed=0, clock=clock)
    assert not r.found and r.timed_out
    assert 0 < r.iterations < 15 and len(r.restarts) == 1  # later restarts never start
    assert r.planning_time_s == pytest.approx(clock.t - clock.dt_s - 1000.0)
    again = plan(start, goal, ConstantScorer(0.0), None, cfg, seed=0, clock=FakeClock(dt_s=0.1))
    assert again.iterations == r.iterations


@pytest.mark.slow
def test_scorer_calls_per_iteration_bounded_by_directions_plus_one():
    start, goal = Pose.identity(), Pose.of((0.01, -0.01, 0.0), quat_from_axis_angle([1, 1, 0], math.radians(170)))
    scorer = ThresholdScorer(math.radians(25.0), 0.007)  # hard: many iterations
    n_dir = len(FAST.directions)
    for batch, first, bound in ((False, None, n_dir + 1), (True, None, 2), (False, 4, 2 * n_dir + 1), (True, 4, 3)):
        cfg = dataclasses.replace(FAST, batch_directions=batch, first_steps=first)
        previous = 0
        for k in range(1, 41):  # the K = k run is a prefix of the K = k + 1 run (same seed)
            r = plan(start, goal, scorer, None, dataclasses.replace(cfg, max_iterations=k), seed=2)
            assert r.scorer_calls - previous <= bound, (batch, k)
            previous = r.scorer_calls
        assert r.scorer_calls <= bound * r.iterations
    for i, (s, g) in enumerate(random_queries(8, seed=3, min_rot_rad=1.0, max_rot_rad=3.0)):
        rec = RecordingScorer(REACH)
        r = plan(s, g, rec, None, FAST, seed=i)
        assert len(rec.batches) == r.scorer_calls <= 3 * r.iterations  # batched, first_steps: 3 calls at most
        assert sum(rec.batches) == r.pairs_scored


def test_batching_directions_changes_calls_not_results():
    start, goal = cube_quarter_turn()
    a = plan(start, goal, REACH, None, FAST, seed=4)
    b = plan(start, goal, REACH, None, dataclasses.replace(FAST, batch_directions=True), seed=4)
    assert a.waypoints == b.waypoints and a.iterations == b.iterations and a.nodes == b.nodes
    assert b.scorer_calls <= a.scorer_calls


def test_restarts_keep_the_path_with_the_highest_minimum_edge_score():
    start, goal = cube_quarter_turn()
    scorer = SmoothScorer()
    cfg = dataclasses.replace(FAST, restarts=6)
    r = plan(start, goal, scorer, None, cfg, seed=11)
    found = [s for s in r.restarts if s.found]
    assert len(found) >= 2 and len({s.min_edge_score for s in found}) >= 2  # a real choice
    assert r.min_edge_score == max(s.min_edge_score for s in found)
    assert r.restarts[r.best_restart].min_edge_score == r.min_edge_score
    pts = rows(r.waypoints)  # the reported scores are the classifier's scores of these edges
    np.testing.assert_allclose(r.edge_scores, scorer.score(None, pts[:-1], pts[1:]))
    single = plan(start, goal, scorer, None, FAST, seed=11)  # = restart 0
    assert single.min_edge_score == r.restarts[0].min_edge_score
    assert r.min_edge_score >= single.min_edge_score
    assert r.iterations == sum(s.iterations for s in r.restarts)


def test_robust_scores_rank_but_never_exceed_nominal():
    start, goal = cube_quarter_turn()
    cfg = dataclasses.replace(FAST, restarts=3, robust_copies=10)
    r = plan(start, goal, SmoothScorer(), None, cfg, seed=0)
    assert r.found
    assert all(rb <= nom for rb, nom in zip(r.edge_scores, r.nominal_edge_scores))
    assert r.edge_scores != r.nominal_edge_scores  # the perturbations do lower some scores
    off = plan(start, goal, SmoothScorer(), None, dataclasses.replace(cfg, robust_copies=0), seed=0)
    assert off.edge_scores == off.nominal_edge_scores
    full = plan(start, goal, SmoothScorer(), None, dataclasses.replace(cfg, robust_pruning=False), seed=0)
    assert full.scorer_calls == off.scorer_calls + sum(s.found for s in full.restarts)  # one batch per path
    assert (full.waypoints, full.edge_scores) == (r.waypoints, r.edge_scores)


REFERENCE = dict(batch_directions=False, first_steps=None, reuse_scores=False, robust_pruning=False)
"""Algorithm 1 scored the plain way: every step of every direction, one call per direction, no
memory of pairs, every robustness copy scored."""


@pytest.mark.parametrize("scorer", [SmoothScorer(), ThresholdScorer()], ids=["smooth", "threshold"])
def test_scoring_shortcuts_change_pairs_not_results(scorer):
    """batch_directions, first_steps, reuse_scores and robust_pruning (issue 20's speed-ups) give
    the plain scoring's paths, scores, trees and restart choice, with fewer pairs scored."""
    cfg = dataclasses.replace(FAST, restarts=4, robust_copies=6)
    queries = [cube_quarter_turn()] + random_queries(5, seed=21, min_rot_rad=0.4, max_rot_rad=2.8)
    fewer = 0
    for i, (start, goal) in enumerate(queries):
        fast = plan(start, goal, scorer, None, cfg, seed=i)
        ref = plan(start, goal, scorer, None, dataclasses.replace(cfg, **REFERENCE), seed=i)
        assert fast.found == ref.found and fast.best_restart == ref.best_restart, i
        assert rows(fast.waypoints).tolist() == rows(ref.waypoints).tolist(), i
        assert fast.edge_scores == ref.edge_scores and fast.nominal_edge_scores == ref.nominal_edge_scores, i
        assert (fast.iterations, fast.nodes) == (ref.iterations, ref.nodes), i
        for a, b in zip(fast.traces, ref.traces):
            np.testing.assert_array_equal(a.poses, b.poses)
            np.testing.assert_array_equal(a.parents, b.parents)
        assert fast.pairs_scored <= ref.pairs_scored, i
        fewer += fast.pairs_scored < ref.pairs_scored
    assert fewer >= len(queries) // 2  # the shortcuts do save pairs


def test_repeated_pairs_are_scored_once():
    """reuse_scores: the restarts share a root, so the same pairs come again; each reaches the
    scorer once per query, and only the pairs the scorer saw are counted."""
    start, goal = cube_quarter_turn()
    cfg = dataclasses.replace(FAST, restarts=5)
    seen: list[bytes] = []

    class Unique(RecordingScorer):
        def score(self, cloud, starts, goals):
            seen.extend(np.hstack([starts, goals]).tobytes() for starts, goals in [(s[None], g[None]) for s, g in zip(starts, goals)])
            return super().score(cloud, starts, goals)

    rec = Unique(REACH)
    r = plan(start, goal, rec, None, cfg, seed=3)
    assert len(seen) == len(set(seen)) == r.pairs_scored == sum(rec.batches)
    again = plan(start, goal, REACH, None, dataclasses.replace(cfg, reuse_scores=False), seed=3)
    assert again.pairs_scored > r.pairs_scored and rows(again.waypoints).tolist() == rows(r.waypoints).tolist()


def test_first_steps_must_be_positive():
    for bad in (0, -2, 1.5):
        with pytest.raises(ValueError):
            PlannerConfig(first_steps=bad)
    assert PlannerConfig(first_steps=None).first_steps is None


def test_trace_is_a_star_tree_rooted_at_the_start():
    start, goal = cube_quarter_turn()
    r = plan(start, goal, REACH, None, dataclasses.replace(FAST, restarts=2), seed=8)
    for trace, stats in zip(r.traces, r.restarts):
        parents = trace.parents
        assert parents[0] == -1 and np.all(parents[1:] >= 0) and np.all(parents[1:] < np.arange(1, len(trace)))
        np.testing.assert_allclose(trace.poses[0], rows([start])[0])
        assert len(trace) == stats.nodes + int(stats.found)
        np.testing.assert_array_equal(trace.depths[1:], trace.depths[parents[1:]] + 1)
        # star: the nodes one iteration added all hang off the same p_near
        for k in np.unique(trace.iterations_added[1:]):
            members = np.flatnonzero(trace.iterations_added == k)
            members = members[members != len(trace) - 1] if stats.found else members
            assert len(set(parents[members])) <= 1
        # every tree edge is reachable and no longer than one direction's maximum extension
        child, par = trace.poses[1:], trace.poses[parents[1:]]
        assert REACH.reachable(par, child).all()
        assert np.all(trace.edge_scores[1:] > FAST.threshold)
        assert all(in_workspace(p) for p in trace.positions_m)
    best = r.trace
    np.testing.assert_allclose(best.poses[list(best.path_indices)], rows(r.waypoints), atol=1e-12)
    assert best.path_indices[0] == 0 and best.path_indices[-1] == len(best) - 1


def test_direct_connection_only_when_asked():
    start = Pose.identity()
    goal = Pose.of((0.004, 0.0, 0.0), quat_from_axis_angle([0, 1, 0], math.radians(30)))
    faithful = plan(start, goal, REACH, None, FAST, seed=0)
    assert faithful.found and len(faithful.waypoints) >= 3
    direct = plan(start, goal, REACH, None, dataclasses.replace(FAST, direct_connect_first=True), seed=0)
    assert direct.waypoints == (start, goal) and direct.iterations == 0 and direct.scorer_calls == 1
    once = plan(start, goal, REACH, None, PlannerConfig(direct_connect_first=True), seed=0)
    assert once.waypoints == (start, goal) and once.scorer_calls == 1  # checked once, not per restart
    far = plan(*cube_quarter_turn(), REACH, None, dataclasses.replace(FAST, direct_connect_first=True), seed=0)
    assert far.found and len(far.waypoints) >= 4


def test_start_equal_to_goal_is_a_trivial_path():
    start = Pose.of((0.001, 0.0, 0.0), quat_from_axis_angle([0, 0, 1], 0.3))
    r = plan(start, start, ConstantScorer(0.0), None, FAST, seed=0)
    assert r.found and r.waypoints == (start, start) and r.scorer_calls == 0


def test_max_path_edges_is_respected():
    start, goal = Pose.identity(), Pose.of((0.0, 0.0, 0.0), quat_from_axis_angle([0, 0, 1], math.radians(150)))
    for limit in (5, 6):
        r = plan(start, goal, REACH, None, dataclasses.replace(FAST, max_path_edges=limit), seed=1)
        assert r.found and len(r.waypoints) - 1 <= limit
        assert_valid_path(r, start, goal)


def test_expansion_steps_have_the_configured_sizes():
    start, goal = cube_quarter_turn()
    r = plan(start, goal, ThresholdScorer(math.pi, 1.0), None, dataclasses.replace(FAST, max_iterations=30,
             p_goal=0.0, max_path_edges=1), seed=0)  # everything reachable, no goal connection
    t = r.trace
    par = t.poses[t.parents[1:]]
    d = np.linalg.norm(t.positions_m[1:] - par[:, :3], axis=1)
    a = np.array([quat_angle_between(x, y) for x, y in zip(par[:, 3:], t.quats_wxyz[1:])])
    assert d.max() <= FAST.max_extend_pos_m + 1e-12 and a.max() <= FAST.max_extend_rot_rad + 1e-9
    # distances along a direction are whole steps (the last one may be the remainder to the target)
    for k in np.unique(t.iterations_added[1:]):
        idx = np.flatnonzero(t.iterations_added == k) - 1
        rot_only = idx[d[idx] < 1e-12]
        if rot_only.size >= 2:
            np.testing.assert_allclose(np.sort(a[rot_only])[0], FAST.step_rot_rad, atol=1e-9)


def test_bad_scorer_output_and_bad_arguments_raise():
    class Wrong:
        def score(self, cloud, starts, goals):
            return np.ones(len(starts) + 1)

    class NotFinite:
        def score(self, cloud, starts, goals):
            return np.full(len(starts), np.nan)

    start, goal = cube_quarter_turn()
    for bad in (Wrong(), NotFinite()):
        with pytest.raises(ValueError):
            plan(start, goal, bad, None, FAST, seed=0)
    with pytest.raises(ValueError):
        plan(start, goal, REACH, None, FAST, seed=-1)


def test_cloud_is_passed_through_untouched():
    seen = []

    class Spy:
        def score(self, cloud, starts, goals):
            seen.append(cloud)
            return REACH.score(cloud, starts, goals)

    handle = object()
    plan(*cube_quarter_turn(), Spy(), handle, FAST, seed=0)
    assert seen and all(c is handle for c in seen)


def test_default_config_quarter_turn_uses_ten_restarts():
    start, goal = cube_quarter_turn()
    r = plan(start, goal, REACH, None, PlannerConfig(), seed=0, clock=FakeClock())
    assert r.found and len(r.restarts) == 10 and r.planning_time_s == 0.0
    assert_valid_path(r, start, goal)


def test_stop_after_found_returns_the_first_path_of_the_restarts():
    start, goal = cube_quarter_turn()
    cfg = dataclasses.replace(FAST, restarts=6)
    every = plan(start, goal, REACH, None, cfg, seed=2)
    first = plan(start, goal, REACH, None, dataclasses.replace(cfg, stop_after_found=1), seed=2)
    k = next(i for i, s in enumerate(every.restarts) if s.found)
    assert len(first.restarts) == k + 1 and first.best_restart == k
    tree_k = every.traces[k]  # the same tree (same seeds): the first path is its path
    np.testing.assert_allclose(rows(first.waypoints), tree_k.poses[list(tree_k.path_indices)], atol=1e-12)
    alone = plan(start, goal, ConstantScorer(0.0), None, dataclasses.replace(cfg, max_iterations=5, stop_after_found=1), seed=0)
    assert not alone.found and len(alone.restarts) == 6  # nothing found: every restart runs
    with pytest.raises(ValueError):
        PlannerConfig(stop_after_found=0)


def _is_subsequence(short, long) -> bool:
    it = iter(rows(long))
    return all(any(np.allclose(p, q, atol=1e-12) for q in it) for p in rows(short))


def test_shortcut_skips_waypoints_only_along_reachable_edges():
    """With a classifier whose reachable set is known (rotation < 40 deg, translation < 1 cm),
    the shortcut path keeps the tree path's waypoints in order, every edge stays reachable, its
    minimum score does not drop, and it never has fewer edges than the 40 deg limit allows."""
    shortcut = dataclasses.replace(FAST, shortcut=True)
    saved = 0
    for start, goal in random_queries(12, seed=3, min_rot_rad=math.radians(100), max_rot_rad=math.radians(170)):
        a = plan(start, goal, REACH, None, FAST, seed=1)
        b = plan(start, goal, REACH, None, shortcut, seed=1)
        assert a.found and b.found
        assert_valid_path(b, start, goal)
        assert _is_subsequence(b.waypoints, a.waypoints)
        assert min(b.edge_scores) >= min(a.edge_scores)
        assert len(b.waypoints) - 1 >= math.ceil(quat_angle_between(start.quat, goal.quat) / math.radians(40))
        saved += len(a.waypoints) - len(b.waypoints)
    assert saved > 0  # the tree's paths do have skippable waypoints


def test_shortcut_with_everything_reachable_is_one_edge():
    start, goal = cube_quarter_turn()
    r = plan(start, goal, ConstantScorer(0.9), None, dataclasses.replace(FAST, shortcut=True), seed=0)
    assert r.found and r.waypoints == (start, goal) and r.edge_scores == (0.9,)


def test_shortcut_robust_copies_never_lower_the_ranking_minimum():
    start, goal = cube_quarter_turn()
    cfg = dataclasses.replace(FAST, robust_copies=10)
    a = plan(start, goal, SmoothScorer(), None, cfg, seed=2)
    b = plan(start, goal, SmoothScorer(), None, dataclasses.replace(cfg, shortcut=True), seed=2)
    assert a.found and b.found and len(b.waypoints) <= len(a.waypoints)
    assert min(b.edge_scores) >= min(a.edge_scores)
    assert all(s > cfg.threshold for s in b.nominal_edge_scores)


def test_a_restarts_tree_does_not_depend_on_how_many_restarts_are_allowed():
    """Restart i draws from child i of the query seed (SeedSequence(seed).spawn(n)[i], made when
    needed): the trees of a 2-restart plan are the first two of a 50-restart plan."""
    start, goal = cube_quarter_turn()
    cfg = dataclasses.replace(FAST, max_iterations=3)
    few = plan(start, goal, REACH, None, dataclasses.replace(cfg, restarts=2), seed=5, clock=FakeClock())
    many = plan(start, goal, REACH, None, dataclasses.replace(cfg, restarts=50), seed=5, clock=FakeClock())
    assert len(many.restarts) == 50
    for a, b in zip(few.traces, many.traces[:2]):
        np.testing.assert_array_equal(a.poses, b.poses)
    assert not np.array_equal(many.traces[0].poses, many.traces[1].poses)


class BandScorer:
    """Reachable (1) iff the rotation lies in [lo, hi]; a classifier that is not monotone along a
    ray: short steps fail where longer ones pass."""

    def __init__(self, lo_rad: float, hi_rad: float) -> None:
        self.lo, self.hi = lo_rad, hi_rad

    def score(self, cloud, starts, goals):
        a = quat_angle_many(np.asarray(starts)[:, 3:], np.asarray(goals)[:, 3:])
        return ((a >= self.lo) & (a <= self.hi)).astype(float)


def test_without_the_cut_an_expansion_keeps_the_steps_past_a_rejected_one():
    """One iteration toward the goal (p_goal = 1) of a 150 degree pure rotation: the rotation
    direction's steps are 11, 22, ... 110, 120 deg (the extension limit); with a classifier that accepts only 30-60 deg,
    Algorithm 1's cut keeps none of them, every-step scoring keeps exactly the 33, 44, 55 deg steps
    (each an edge from the root). The weighted direction is the same ray and the translation
    direction does not move, so those three poses come twice (weighted first); none connects to
    the goal (95-117 deg away)."""
    start, goal = Pose.identity(), Pose.of((0.0, 0.0, 0.0), quat_from_axis_angle([0, 0, 1], math.radians(150)))
    band = BandScorer(math.radians(30.0), math.radians(60.0))
    one = dataclasses.replace(FAST, max_iterations=1, p_goal=1.0)
    cut = plan(start, goal, band, None, one, seed=0)
    assert not cut.found and len(cut.trace) == 1
    keep = plan(start, goal, band, None, dataclasses.replace(one, cut_at_first_failure=False), seed=0)
    tr = keep.trace
    assert not keep.found and np.all(tr.parents[1:] == 0)
    angles = np.degrees(quat_angle_many(tr.poses[0, 3:], tr.poses[1:, 3:]))
    np.testing.assert_allclose(angles, [33.0, 44.0, 55.0] * 2, atol=1e-9)


def test_midpoint_candidates_find_the_two_edge_path_when_half_the_motion_is_reachable():
    """REACH accepts turns below 40 deg: a 70 degree turn fails as one edge, and its middle pose
    (35 deg from both ends, the first candidate) makes a two-edge path without a tree; a
    170 degree turn has no such path (one of two edges always turns >= 85 deg) and is searched."""
    start = Pose.identity()
    goal = Pose.of((0.004, 0.0, 0.0), quat_from_axis_angle([0, 1, 0], math.radians(70)))
    cfg = dataclasses.replace(FAST, direct_connect_first=True, midpoint_candidates=8)
    rec = RecordingScorer(REACH)
    r = plan(start, goal, rec, None, cfg, seed=0)
    assert r.found and len(r.waypoints) == 3 and r.iterations == 0 and rec.batches == [1, 16]
    mid = r.waypoints[1]
    np.testing.assert_allclose(mid.position, [0.002, 0.0, 0.0], atol=1e-12)
    assert quat_angle_between(start.quat, mid.quat) == pytest.approx(math.radians(35), abs=1e-9)
    assert quat_angle_between(mid.quat, goal.quat) == pytest.approx(math.radians(35), abs=1e-9)
    assert_valid_path(r, start, goal)
    far = Pose.of((0.004, 0.0, 0.0), quat_from_axis_angle([0, 1, 0], math.radians(170)))
    r = plan(start, far, REACH, None, cfg, seed=0)
    assert r.iterations > 0  # the midpoints failed: a tree was grown
    assert_valid_path(r, start, far)
    off = plan(start, goal, REACH, None, dataclasses.replace(cfg, midpoint_candidates=0), seed=0)
    assert off.iterations > 0
    one = plan(start, goal, REACH, None, dataclasses.replace(cfg, max_path_edges=1, max_iterations=20), seed=0)
    assert not one.found and one.iterations > 0  # a two-edge path would break the limit
    with pytest.raises(ValueError):
        PlannerConfig(midpoint_candidates=-1)
