"""High-level RRT planner: paper section IV-B, Algorithm 1, pure (numpy only).

One tree per restart:

    INIT(tree, p_init)
    for k in 1..K:                                   (stops early at the timeout)
        p_cand <- goal with probability P_goal, else uniform position in the workspace box and
                  uniform orientation in SO(3) (only grasp-feasible ones when ``feasible`` is
                  given: rejection sampling, 32 candidates per feasibility call; the steps
                  below are then also cut at the first one the hand cannot grasp)
        p_near <- nearest tree node to p_cand under eq. 1
        if rho(p_cand, goal) > rho(p_near, goal): with probability P_rej, continue
        for d in (weighted, rotation, translation):  targets (X_c, R_c), (X_n, R_c), (X_c, R_n)
            steps l = 1.. of fixed size toward the target (at most 70 mm / 120 deg, never past it)
            add each p_new with F(p_near, p_new) > thresh as a child of p_near (star); Algorithm 1
            stops at the first one that fails (``cut_at_first_failure``; by default every step is
            scored and kept on its own score: the classifier is not monotone along a ray)
            each added p_new: if F(p_new, goal) > thresh: return path root .. p_near, p_new, goal

Classifier batching: all steps of an expansion are scored in one call (with the cut: each
direction's first ``first_steps``, then the rest of those that passed); the goal checks of all
nodes the iteration added are scored in one call at its end, and the first success in
Algorithm 1's order (direction, then step) wins, with the nodes after it dropped, so the tree
and the path are what the sequential algorithm gives. At most ``len(directions) + 1`` calls per
iteration (2 with ``batch_directions`` and without the cut).

Where the paper leaves room (see PlannerConfig for the values):
- a direct start -> goal check before the loop (Algorithm 1 has none; ``direct_connect_first``,
  on by default since issue 20), then two-edge paths via a few poses around the middle of the
  motion (``midpoint_candidates``), and the found path shortcut where the classifier allows
  (``shortcut``; not in Algorithm 1 either);
- a rejected candidate uses up its iteration (line 8 is ``continue``), although the text says
  "resample";
- "reachable" is ``score > threshold`` (lines 13, 15), strictly;
- a step that lands on the goal itself ends the search without a goal check of the goal against
  itself; steps never go past the candidate;
- restarts, edge robustness and the path-length limit come from the authors' code, not the paper.

Nothing here logs, reads the wall clock (the clock is injected) or touches global RNG state.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from rg_common.geometry import Pose, quat_from_rotvec, quat_mul, random_quat

from rg_planner.core.config import (
    DIRECTION_ROTATION,
    DIRECTION_TRANSLATION,
    DIRECTION_WEIGHTED,
    PlannerConfig,
)
from rg_common.quat import (
    POS,
    POSE_DIM,
    QUAT,
    quat_angle_many,
    quat_from_axis_angle_many,
    quat_mul_many,
    random_quat_many,
    random_unit_vectors,
    slerp_many,
    weighted_distance,
)
from rg_planner.core.scorer import Scorer

Clock = Callable[[], float]
Feasible = Callable[[np.ndarray], np.ndarray]
"""``(n, 7)`` pose rows -> ``(n,)`` bool: poses the hand can grasp the object at (see ``feasible.py``)."""
FEASIBLE_BATCH = 32
"""Candidates drawn per feasibility call (the batched test costs ~0.7 ms a call + ~0.04 ms a pose)."""
FEASIBLE_MAX_BATCHES = 20
"""An iteration whose candidate finds no feasible pose in this many batches is spent."""
_EPS_POS_M = 1e-12
_EPS_ROT_RAD = 1e-9
_STEP_COUNT_SLACK = 1e-9
"""Guards ceil() against a fraction that is an exact multiple of the step up to rounding."""
_INITIAL_CAPACITY = 256
ROOT_PARENT = -1
_SHORTCUT_STREAM = 0x5C
"""Random stream (beside the query seed) for the robust copies of shortcut edges."""
_MIDPOINT_STREAM = 0x3D
"""Random stream (beside the query seed) for the midpoint candidates."""


# ------------------------------------------------------------------------------ results
@dataclass(frozen=True)
class TreeTrace:
    """One tree, as data for visualisation: node ``i`` has pose ``poses[i]`` ([x,y,z,w,qx,qy,qz]),
    parent ``parents[i]`` (-1 for the root, node 0 = start), the score of the edge from its parent
    (NaN for the root), the iteration that added it (0 for the root) and its depth.
    When a path was found the goal is the last node and ``path_indices`` lists the tree's path
    (before shortcutting: the plan's waypoints may skip some of its nodes, never add one)."""

    poses: np.ndarray
    parents: np.ndarray
    edge_scores: np.ndarray
    iterations_added: np.ndarray
    depths: np.ndarray
    path_indices: tuple[int, ...] = ()

    @property
    def positions_m(self) -> np.ndarray:
        return self.poses[:, POS]

    @property
    def quats_wxyz(self) -> np.ndarray:
        return self.poses[:, QUAT]

    def __len__(self) -> int:
        return int(self.parents.shape[0])


@dataclass(frozen=True)
class RestartStats:
    index: int
    found: bool
    iterations: int
    nodes: int
    rejections: int
    scorer_calls: int
    pairs_scored: int
    edges: int
    min_edge_score: float
    """Minimum ranking score (robust when robust_copies > 0) of the found path; NaN if none. Where
    ``robust_pruned``, an upper bound of it that is already below the winner's."""
    timed_out: bool
    robust_pruned: bool = False
    """The robust scoring of this path stopped early (``PlannerConfig.robust_pruning``): it
    could not win. ``scorer_calls``/``pairs_scored`` count the search only; the robustness calls
    are in the totals of :class:`PlanResult`."""


@dataclass(frozen=True)
class PlanResult:
    found: bool
    waypoints: tuple[Pose, ...]
    """Start first (the given start), goal last (the given goal); empty when not found."""
    edge_scores: tuple[float, ...]
    """Per edge: the score the path was ranked by (robust minimum when robust_copies > 0)."""
    nominal_edge_scores: tuple[float, ...]
    """Per edge: the classifier's score of the nominal edge, as seen during the search."""
    iterations: int
    """Total over restarts."""
    nodes: int
    """Total tree nodes over restarts (roots included, goals not)."""
    planning_time_s: float
    scorer_calls: int
    pairs_scored: int
    timed_out: bool
    best_restart: int | None
    restarts: tuple[RestartStats, ...]
    traces: tuple[TreeTrace, ...] = field(repr=False, default=())

    @property
    def trace(self) -> TreeTrace | None:
        """The winning restart's tree (the first restart's when nothing was found)."""
        if not self.traces:
            return None
        return self.traces[self.best_restart if self.best_restart is not None else 0]

    @property
    def min_edge_score(self) -> float:
        return min(self.edge_scores) if self.edge_scores else math.nan


# ------------------------------------------------------------------------------ internals
def _pose_row(p: Pose) -> np.ndarray:
    return np.concatenate([p.position, p.quat])


class _CountingScorer:
    """Calls the scorer with validated batches and counts calls and pairs.

    With ``reuse`` (``PlannerConfig.reuse_scores``) every pair's score is kept for the query and
    a pair asked again (bit-identical poses) is answered from memory, without a call when the
    whole batch is known: e.g. every restart's first expansion toward the goal from the common
    root asks the same pairs (16 % of a 90 degree cube query's pairs). ``calls`` and ``pairs``
    count what reached the scorer."""

    def __init__(self, scorer: Scorer, cloud: Any, reuse: bool = False) -> None:
        self._scorer = scorer
        self._cloud = cloud
        self._memo: dict[bytes, float] | None = {} if reuse else None
        self.calls = 0
        self.pairs = 0

    def _call(self, starts: np.ndarray, goals: np.ndarray) -> np.ndarray:
        n = starts.shape[0]
        self.calls += 1
        self.pairs += n
        out = np.asarray(self._scorer.score(self._cloud, starts, goals), dtype=float).reshape(-1)
        if out.shape != (n,):
            raise ValueError(f"scorer returned {out.shape} scores for {n} pairs")
        if not np.all(np.isfinite(out)):
            raise ValueError("scorer returned non-finite scores")
        return out

    def __call__(self, starts: np.ndarray, goals: np.ndarray) -> np.ndarray:
        if self._memo is None:
            return self._call(starts, goals)
        memo = self._memo
        pairs = np.ascontiguousarray(np.hstack([starts, goals]), dtype=float)
        keys = [row.tobytes() for row in pairs]
        out = np.empty(len(keys))
        todo: dict[bytes, list[int]] = {}
        for i, key in enumerate(keys):
            hit = memo.get(key)
            if hit is None:
                todo.setdefault(key, []).append(i)
            else:
                out[i] = hit
        if todo:
            first = [rows[0] for rows in todo.values()]
            fresh = self._call(starts[first], goals[first])
            for (key, rows), value in zip(todo.items(), fresh):
                memo[key] = float(value)
                out[rows] = value
        return out


class _Tree:
    def __init__(self, root: np.ndarray) -> None:
        self.poses = np.empty((_INITIAL_CAPACITY, POSE_DIM))
        self.parents = np.empty(_INITIAL_CAPACITY, dtype=np.int64)
        self.scores = np.empty(_INITIAL_CAPACITY)
        self.iters = np.empty(_INITIAL_CAPACITY, dtype=np.int64)
        self.depths = np.empty(_INITIAL_CAPACITY, dtype=np.int64)
        self.n = 0
        self.add(root[None, :], ROOT_PARENT, np.array([math.nan]), 0)

    def add(self, poses: np.ndarray, parent: int, scores: np.ndarray, iteration: int) -> None:
        m = poses.shape[0]
        if self.n + m > self.poses.shape[0]:
            cap = max(2 * self.poses.shape[0], self.n + m)
            for name in ("poses", "parents", "scores", "iters", "depths"):
                old = getattr(self, name)
                new = np.empty((cap,) + old.shape[1:], dtype=old.dtype)
                new[: self.n] = old[: self.n]
                setattr(self, name, new)
        sl = slice(self.n, self.n + m)
        self.poses[sl] = poses
        self.parents[sl] = parent
        self.scores[sl] = scores
        self.iters[sl] = iteration
        self.depths[sl] = 0 if parent == ROOT_PARENT else self.depths[parent] + 1
        self.n += m

    def nearest(self, target: np.ndarray, cfg: PlannerConfig) -> int:
        """NEARESTNODE under eq. 1. With ``max_path_edges`` set, nodes deeper than
        ``max_path_edges - 2`` are skipped (the root never is): no child of theirs could connect to
        the goal within the limit, and their own goal check ran when they were added."""
        p = self.poses[: self.n]
        d = weighted_distance(p[:, POS], p[:, QUAT], target[POS], target[QUAT],
                              cfg.metric_pos_scale_m, cfg.metric_rot_scale)
        if cfg.max_path_edges is not None:
            too_deep = self.depths[: self.n] > cfg.max_path_edges - 2
            too_deep[0] = False
            d = np.where(too_deep, np.inf, d)
        return int(np.argmin(d))

    def chain(self, index: int) -> list[int]:
        out = [index]
        while self.parents[out[-1]] != ROOT_PARENT:
            out.append(int(self.parents[out[-1]]))
        return out[::-1]

    def trace(self, goal: np.ndarray | None, goal_parent: int, goal_score: float, iteration: int) -> TreeTrace:
        n = self.n
        poses, parents = self.poses[:n].copy(), self.parents[:n].copy()
        scores, iters, depths = self.scores[:n].copy(), self.iters[:n].copy(), self.depths[:n].copy()
        path: tuple[int, ...] = ()
        if goal is not None:
            poses = np.vstack([poses, goal[None, :]])
            parents = np.append(parents, goal_parent)
            scores = np.append(scores, goal_score)
            iters = np.append(iters, iteration)
            depths = np.append(depths, depths[goal_parent] + 1)
            path = tuple(self.chain(goal_parent)) + (n,)
        return TreeTrace(poses, parents, scores, iters, depths, path)


def direction_steps(near: np.ndarray, cand: np.ndarray, direction: str, cfg: PlannerConfig) -> np.ndarray:
    """STEP(p_near, d, l) for l = 1..: fixed-size steps toward the direction's target, ``(n, 7)``."""
    if direction == DIRECTION_WEIGHTED:
        t_pos, t_quat = cand[POS], cand[QUAT]
    elif direction == DIRECTION_ROTATION:
        t_pos, t_quat = near[POS], cand[QUAT]
    elif direction == DIRECTION_TRANSLATION:
        t_pos, t_quat = cand[POS], near[QUAT]
    else:  # pragma: no cover - PlannerConfig validates the names
        raise ValueError(direction)
    dist = float(np.linalg.norm(t_pos - near[POS]))
    angle = float(quat_angle_many(near[QUAT], t_quat))
    moves_pos, moves_rot = dist > _EPS_POS_M, angle > _EPS_ROT_RAD
    if not (moves_pos or moves_rot):
        return np.empty((0, POSE_DIM))
    step = min(cfg.step_pos_m / dist if moves_pos else math.inf, cfg.step_rot_rad / angle if moves_rot else math.inf)
    reach = min(1.0, cfg.max_extend_pos_m / dist if moves_pos else math.inf,
                cfg.max_extend_rot_rad / angle if moves_rot else math.inf)
    n = max(1, math.ceil(reach / step - _STEP_COUNT_SLACK))
    fractions = np.minimum(np.arange(1, n + 1) * step, reach)
    out = np.empty((n, POSE_DIM))
    out[:, POS] = near[POS] + fractions[:, None] * (t_pos - near[POS])
    out[:, QUAT] = slerp_many(near[QUAT], t_quat, fractions) if moves_rot else near[QUAT]
    if reach >= 1.0:  # the last step lands on the target exactly
        out[-1, POS] = t_pos
        out[-1, QUAT] = t_quat
    return out


def _score_batch(near: np.ndarray, parts: list[np.ndarray], score: _CountingScorer, batch: bool) -> list[np.ndarray]:
    """Scores of ``near -> p`` for the poses of every part: one call (``batch``) or one per part."""
    if not batch:
        return [score(np.broadcast_to(near, s.shape).copy(), s) for s in parts]
    flat = np.vstack(parts)
    flat_scores = score(np.broadcast_to(near, flat.shape).copy(), flat)
    bounds = np.cumsum([0] + [s.shape[0] for s in parts])
    return [flat_scores[a:b] for a, b in itertools.pairwise(bounds)]


def _score_steps(near: np.ndarray, steps: list[np.ndarray], score: _CountingScorer, cfg: PlannerConfig) -> list[np.ndarray]:
    """The scores of each direction's steps as far as the expansion needs them: with
    ``cfg.first_steps = k`` the first ``k`` steps of every direction are scored first and the
    rest only for directions whose first ``k`` all passed (the rest of a direction that already
    failed would be cut anyway); unscored steps are NaN, which :func:`_cut` counts as a failure
    after the real first failure. Same cuts as scoring everything; fewer pairs, one call more
    where a direction passes its first ``k``."""
    k = cfg.first_steps
    if k is None or all(s.shape[0] <= k for s in steps):
        return _score_batch(near, steps, score, cfg.batch_directions)
    out = [np.full(s.shape[0], math.nan) for s in steps]
    head = _score_batch(near, [s[:k] for s in steps], score, cfg.batch_directions)
    more: list[int] = []
    for i, (s, sc) in enumerate(zip(steps, head)):
        out[i][: sc.shape[0]] = sc
        if s.shape[0] > k and bool(np.all(sc > cfg.threshold)):
            more.append(i)
    if more:
        tail = _score_batch(near, [steps[i][k:] for i in more], score, cfg.batch_directions)
        for i, sc in zip(more, tail):
            out[i][k:] = sc
    return out


def _leading(ok: np.ndarray) -> int:
    """Number of leading True entries (an expansion stops at its first failing step)."""
    bad = np.flatnonzero(~ok)
    return int(bad[0]) if bad.size else int(ok.shape[0])


def _cut(scores: np.ndarray, threshold: float) -> int:
    """Number of leading steps that are reachable (the expansion stops at the first failure)."""
    return _leading(scores > threshold)


@dataclass
class _Run:
    found: bool = False
    timed_out: bool = False
    iterations: int = 0
    rejections: int = 0
    path: np.ndarray | None = None  # (m, 7), start .. goal
    scores: np.ndarray | None = None  # (m - 1,)
    trace: TreeTrace | None = None


class _FeasibleCandidates:
    """Uniform candidates (position in the box, orientation on SO(3)) that ``feasible`` accepts,
    drawn ``FEASIBLE_BATCH`` at a time (one feasibility call per batch) and handed out in order."""

    def __init__(self, feasible: Feasible, half: np.ndarray, rng: np.random.Generator) -> None:
        self._feasible, self._half, self._rng = feasible, half, rng
        self._queue: list[np.ndarray] = []
        self.drawn = 0
        self.rejected = 0

    def next(self) -> np.ndarray | None:
        for _ in range(FEASIBLE_MAX_BATCHES):
            if self._queue:
                return self._queue.pop()
            batch = np.hstack([self._rng.uniform(-self._half, self._half, size=(FEASIBLE_BATCH, 3)),
                               random_quat_many(self._rng, FEASIBLE_BATCH)])
            ok = np.asarray(self._feasible(batch), dtype=bool).reshape(-1)
            if ok.shape != (FEASIBLE_BATCH,):
                raise ValueError(f"feasible returned {ok.shape} answers for {FEASIBLE_BATCH} poses")
            self.drawn += FEASIBLE_BATCH
            self.rejected += int((~ok).sum())
            self._queue = list(batch[ok][::-1])  # pop() hands them out in the order drawn
        return None


def _candidates(feasible: Feasible | None, half: np.ndarray, rng: np.random.Generator) -> Callable[[], np.ndarray | None]:
    """Random candidates: uniform in the box and on SO(3), only feasible ones when ``feasible`` is
    given (None when none was found in ``FEASIBLE_MAX_BATCHES`` batches)."""
    if feasible is None:
        return lambda: np.concatenate([rng.uniform(-half, half), random_quat(rng)])
    return _FeasibleCandidates(feasible, half, rng).next


def _expand(near: np.ndarray, cand: np.ndarray, score: _CountingScorer, cfg: PlannerConfig,
            feasible: Feasible | None) -> tuple[np.ndarray, np.ndarray]:
    """EXPAND (Algorithm 1 lines 10-13): the star children of ``near`` toward ``cand`` and their
    edge scores, ``(m, 7)`` poses in Algorithm 1's order (direction, then step).

    With ``cut_at_first_failure`` each direction stops at its first step scored at most the
    threshold (Algorithm 1) and, with ``feasible_steps``, at its first step the hand cannot hold.
    Without it (the default) every step is its own edge ``near -> step``: each one scored above
    the threshold is kept, and with ``feasible_steps`` each one the hand can hold."""
    steps = [direction_steps(near, cand, d, cfg) for d in cfg.directions]
    steps = [s for s in steps if s.shape[0]]
    if not steps:
        return np.empty((0, POSE_DIM)), np.empty(0)
    check_held = feasible is not None and cfg.feasible_steps
    if not cfg.cut_at_first_failure:
        flat = np.vstack(steps)
        flat_scores = score(np.broadcast_to(near, flat.shape).copy(), flat)
        keep = flat_scores > cfg.threshold
        if check_held and keep.any():
            keep[keep] = np.asarray(feasible(flat[keep]), dtype=bool).reshape(-1)
        return flat[keep], flat_scores[keep]
    step_scores = _score_steps(near, steps, score, cfg)
    cuts = [_cut(sc, cfg.threshold) for sc in step_scores]
    if check_held:  # and at the first step the hand cannot hold
        held = np.asarray(feasible(np.vstack(steps)), dtype=bool).reshape(-1)
        ends = np.cumsum([s.shape[0] for s in steps])
        cuts = [min(c, _leading(h)) for c, h in zip(cuts, np.split(held, ends[:-1]))]
    kept = [(s[:c], sc[:c]) for s, sc, c in zip(steps, step_scores, cuts)]
    return np.vstack([p for p, _ in kept]), np.concatenate([sc for _, sc in kept])


def _search(start: np.ndarray, goal: np.ndarray, score: _CountingScorer, cfg: PlannerConfig,
            rng: np.random.Generator, clock: Clock, deadline: float, feasible: Feasible | None = None) -> _Run:
    run = _Run()
    tree = _Tree(start)
    thr = cfg.threshold
    half = np.asarray(cfg.workspace_half_extent_m, dtype=float)

    def rho_to_goal(poses: np.ndarray) -> np.ndarray:
        return weighted_distance(poses[..., POS], poses[..., QUAT], goal[POS], goal[QUAT],
                                 cfg.metric_pos_scale_m, cfg.metric_rot_scale)

    def finish(parent: int, last: np.ndarray | None, last_score: float, goal_score: float, k: int) -> _Run:
        """Path root .. parent [, last], goal; ``last`` is None when the parent connects to the goal."""
        chain = tree.chain(parent)
        rows = [tree.poses[i] for i in chain]
        scores = [tree.scores[i] for i in chain[1:]]
        goal_parent = parent
        if last is not None:
            tree.add(last[None, :], parent, np.array([last_score]), k)
            goal_parent = tree.n - 1
            rows.append(last)
            scores.append(last_score)
        rows.append(goal)
        scores.append(goal_score)
        run.found = True
        run.path = np.vstack(rows)
        run.scores = np.asarray(scores, dtype=float)
        run.trace = tree.trace(goal, goal_parent, goal_score, k)
        return run

    def edges_ok(depth_of_parent: int, extra: int) -> bool:
        return cfg.max_path_edges is None or depth_of_parent + extra <= cfg.max_path_edges

    expanded_toward_goal: set[int] = set()
    draw = _candidates(feasible, half, rng)
    for k in range(1, cfg.max_iterations + 1):
        if clock() >= deadline:
            run.timed_out = True
            break
        run.iterations = k
        to_goal = rng.random() < cfg.p_goal
        cand = goal if to_goal else draw()
        if cand is None:  # no feasible pose in FEASIBLE_MAX_BATCHES batches: the iteration is spent
            continue
        near_i = tree.nearest(cand, cfg)
        near = tree.poses[near_i].copy()
        farther = not to_goal and cfg.p_reject > 0.0 and rho_to_goal(cand) > rho_to_goal(near)
        if farther and rng.random() < cfg.p_reject:  # REJECTCANDIDATE
            run.rejections += 1
            continue
        if to_goal and cfg.skip_repeated_goal_expansion:
            if near_i in expanded_toward_goal:
                continue
            expanded_toward_goal.add(near_i)

        new, new_scores = _expand(near, cand, score, cfg, feasible)
        if new.shape[0] == 0:
            continue

        # --- goal check from every new node, one call, first success in Algorithm 1's order
        depth = int(tree.depths[near_i])
        is_goal = rho_to_goal(new) <= cfg.goal_tolerance
        ok = is_goal & edges_ok(depth, 1)
        goal_scores = np.full(new.shape[0], math.nan)
        check = ~is_goal
        if edges_ok(depth, 2) and check.any():
            goal_scores[check] = score(new[check], np.broadcast_to(goal, (int(check.sum()), POSE_DIM)).copy())
            ok |= check & (goal_scores > thr)
        if ok.any():
            j = int(np.argmax(ok))
            if j:
                tree.add(new[:j], near_i, new_scores[:j], k)
            if is_goal[j]:
                return finish(near_i, None, math.nan, float(new_scores[j]), k)
            return finish(near_i, new[j], float(new_scores[j]), float(goal_scores[j]), k)
        tree.add(new, near_i, new_scores, k)

    run.trace = tree.trace(None, ROOT_PARENT, math.nan, run.iterations)
    return run


def _perturbed_starts(path: np.ndarray, cfg: PlannerConfig, rng: np.random.Generator) -> np.ndarray:
    """``(edges * copies, 7)``: each edge's start pose ``robust_copies`` times, perturbed (copies of
    edge ``e`` are rows ``e * copies .. (e + 1) * copies - 1``)."""
    n, copies = path.shape[0] - 1, cfg.robust_copies
    starts = np.repeat(path[:-1], copies, axis=0)
    starts[:, POS] += rng.uniform(-cfg.robust_pos_m, cfg.robust_pos_m, size=(n * copies, 3))
    for r in range(n * copies):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        dq = quat_from_rotvec(axis * rng.uniform(0.0, cfg.robust_rot_rad))
        starts[r, QUAT] = quat_mul(dq, starts[r, QUAT])
    return starts


def _robust_scores(path: np.ndarray, nominal: np.ndarray, score: _CountingScorer, cfg: PlannerConfig,
                   rng: np.random.Generator, below: float = -math.inf) -> tuple[np.ndarray, bool]:
    """Per edge: min(nominal, scores of ``robust_copies`` copies with the edge's start perturbed),
    and whether it stopped early. With ``below`` > -inf the edges are scored one call each, the
    lowest nominal score first, and the scoring stops (``True``) as soon as the path's minimum
    falls below ``below``: such a path can no longer win the ranking (the remaining edges keep
    their nominal scores, so the minimum returned is an upper bound of the full one, and still
    below ``below``). Otherwise all copies go in one call. The perturbations are drawn the same
    either way."""
    n, copies = path.shape[0] - 1, cfg.robust_copies
    starts = _perturbed_starts(path, cfg, rng)
    goals = np.repeat(path[1:], copies, axis=0)
    if below == -math.inf:
        perturbed = score(starts, goals).reshape(n, copies)
        return np.minimum(nominal, perturbed.min(axis=1)), False
    out = np.asarray(nominal, dtype=float).copy()
    for e in np.argsort(nominal, kind="stable"):
        rows = slice(e * copies, (e + 1) * copies)
        out[e] = min(out[e], float(score(starts[rows], goals[rows]).min()))
        if out.min() < below:
            return out, True
    return out, False


def _rank_restarts(runs: list[_Run], seqs: list[np.random.SeedSequence], score: _CountingScorer,
                   cfg: PlannerConfig) -> tuple[list[np.ndarray | None], list[bool]]:
    """The ranking scores of every restart's path (None: not found) and whether its robust
    scoring was cut short. Without ``robust_pruning`` each found path gets all its copies scored
    (restart order). With it (same winner, same scores for the winner): paths are taken best
    nominal minimum first, a path whose nominal minimum is already below the best robust minimum
    so far is not scored at all, and the others stop at the first edge that puts them below it
    (:func:`_robust_scores`); ties are scored in full, so the tie-break is unchanged."""
    ranking: list[np.ndarray | None] = [None] * len(runs)
    pruned = [False] * len(runs)
    found = [i for i, r in enumerate(runs) if r.found]
    if cfg.robust_copies == 0:
        for i in found:
            ranking[i] = runs[i].scores
        return ranking, pruned
    if not cfg.robust_pruning:
        for i in found:
            assert runs[i].path is not None and runs[i].scores is not None
            ranking[i], _ = _robust_scores(runs[i].path, runs[i].scores, score, cfg, np.random.default_rng(seqs[i]))
        return ranking, pruned
    best = -math.inf  # the best (highest) robust minimum so far
    for i in sorted(found, key=lambda j: _rank_key(runs[j].scores, j)):  # type: ignore[arg-type]
        path, nominal = runs[i].path, runs[i].scores
        assert path is not None and nominal is not None
        if float(nominal.min()) < best:  # robust <= nominal < best: cannot win
            ranking[i], pruned[i] = nominal, True
            continue
        ranking[i], pruned[i] = _robust_scores(path, nominal, score, cfg, np.random.default_rng(seqs[i]), below=best)
        if not pruned[i]:
            best = max(best, float(ranking[i].min()))  # type: ignore[union-attr]
    return ranking, pruned


def _shortcut(path: np.ndarray, nominal: np.ndarray, ranking: np.ndarray, score: _CountingScorer,
              cfg: PlannerConfig, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Skip waypoints the classifier says need not be visited: from each kept waypoint ``i``
    (the start first), jump to the farthest later waypoint ``j`` whose direct edge scores above
    the threshold and at least the lowest nominal score of the edges it replaces, and whose
    ranking score (robust copies as for found paths) is at least the lowest ranking score of the
    replaced edges; so the path's minimum score never drops. All direct edges are scored in one
    call (at most 28 pairs for an 8-edge path); robust copies only for edges tried as shortcuts.
    Returns the new path with its nominal and ranking scores per edge (shortcut edges carry their
    own scores)."""
    n = path.shape[0]
    if n <= 2:
        return path, nominal, ranking
    ii, jj = np.triu_indices(n, k=2)
    direct = dict(zip(zip(ii.tolist(), jj.tolist()), score(path[ii], path[jj]).tolist()))
    keep, new_nominal, new_ranking = [0], [], []
    i = 0
    while i < n - 1:
        for j in range(n - 1, i + 1, -1):
            s = direct[(i, j)]
            if not (s > cfg.threshold and s >= float(nominal[i:j].min())):
                continue
            edge = path[[i, j]]
            robust = (_robust_scores(edge, np.array([s]), score, cfg, rng)[0] if cfg.robust_copies
                      else np.array([s]))
            if float(robust[0]) >= float(ranking[i:j].min()):
                new_nominal.append(s)
                new_ranking.append(float(robust[0]))
                break
        else:
            j = i + 1
            new_nominal.append(float(nominal[i]))
            new_ranking.append(float(ranking[i]))
        keep.append(j)
        i = j
    return path[keep], np.array(new_nominal), np.array(new_ranking)


def _rank_key(scores: np.ndarray, index: int) -> tuple[float, int, int]:
    return (-float(scores.min()), int(scores.shape[0]), index)


def _without_search(start: Pose, goal: Pose, rows: np.ndarray, edge_scores: list[float], calls: int, pairs: int,
                    elapsed_s: float) -> PlanResult:
    """A path found before any tree search (the direct edge, or two edges via a midpoint), as a
    result: ``rows`` start .. goal, a chain in the trace."""
    n = rows.shape[0]
    trace = TreeTrace(rows.copy(), np.arange(-1, n - 1), np.array([math.nan, *edge_scores]),
                      np.zeros(n, dtype=np.int64), np.arange(n), tuple(range(n)))
    stats = RestartStats(index=0, found=True, iterations=0, nodes=n - 1, rejections=0, scorer_calls=calls,
                         pairs_scored=pairs, edges=n - 1, min_edge_score=min(edge_scores), timed_out=False)
    middle = tuple(Pose.of(r[POS], r[QUAT]) for r in rows[1:-1])
    return PlanResult(found=True, waypoints=(start,) + middle + (goal,), edge_scores=tuple(edge_scores),
                      nominal_edge_scores=tuple(edge_scores), iterations=0, nodes=n - 1, planning_time_s=elapsed_s,
                      scorer_calls=calls, pairs_scored=pairs, timed_out=False, best_restart=0,
                      restarts=(stats,), traces=(trace,))


def _midpoints(start: np.ndarray, goal: np.ndarray, cfg: PlannerConfig, rng: np.random.Generator,
               feasible: Feasible | None) -> np.ndarray:
    """Up to ``midpoint_candidates`` poses around the middle of start -> goal (the position
    average and the slerp half-way orientation first, then that pose turned about a random axis
    by up to ``midpoint_spread_rot_rad`` and moved by up to ``midpoint_spread_pos_m`` per axis,
    inside the box), only ones ``feasible`` accepts (4 drawn per candidate asked), ``(m, 7)``."""
    n = cfg.midpoint_candidates
    half = np.asarray(cfg.workspace_half_extent_m, dtype=float)
    k = 4 * n
    mid_quat = slerp_many(start[QUAT], goal[QUAT], np.array([0.5]))[0]
    angles = rng.uniform(0.0, cfg.midpoint_spread_rot_rad, k)
    shifts = rng.uniform(-cfg.midpoint_spread_pos_m, cfg.midpoint_spread_pos_m, (k, 3))
    angles[0], shifts[0] = 0.0, 0.0
    rows = np.empty((k, POSE_DIM))
    rows[:, POS] = np.clip(0.5 * (start[POS] + goal[POS]) + shifts, -half, half)
    rows[:, QUAT] = quat_mul_many(quat_from_axis_angle_many(random_unit_vectors(rng, k), angles),
                                  np.broadcast_to(mid_quat, (k, 4)))
    if feasible is not None:
        rows = rows[np.asarray(feasible(rows), dtype=bool).reshape(-1)]
    return rows[:n]


# ------------------------------------------------------------------------------ entry point
def plan(start: Pose, goal: Pose, scorer: Scorer, cloud: Any = None, config: PlannerConfig | None = None,
         seed: int = 0, clock: Clock = time.monotonic, feasible: Feasible | None = None) -> PlanResult:
    """Plan a waypoint path from ``start`` to ``goal`` (grasp frame) with Algorithm 1 (after the
    direct edge and the midpoint candidates when the config asks for them; see the module
    docstring for where the defaults depart from Algorithm 1).

    ``cloud`` is passed to ``scorer.score`` untouched. ``seed`` (>= 0) fixes every random draw:
    restart ``i`` uses ``SeedSequence(seed).spawn(restarts)[i]``, so the same seed, config and
    scorer give the same result, and restart 0 equals a ``restarts=1`` plan with the same seed
    (as long as the timeout does not cut either short). ``clock`` gives seconds and is the only
    time source (planning_time_s, timeout). ``feasible`` (``(n, 7)`` poses -> ``(n,)`` bool, e.g.
    :class:`rg_planner.core.feasible.GraspFeasibility`): random candidates are drawn only among
    the poses it accepts (32 drawn per call, rejection sampling; the goal candidate is not
    checked), and with ``feasible_steps`` every expansion stops at its first step it rejects, so
    that no waypoint is a pose the hand cannot hold; None: every pose of the box, as Algorithm 1."""
    cfg = config if config is not None else PlannerConfig()
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative int, got {seed!r}")
    start_row, goal_row = _pose_row(start), _pose_row(goal)
    if not (np.all(np.isfinite(start_row)) and np.all(np.isfinite(goal_row))):
        raise ValueError("start and goal must be finite poses")
    t0 = clock()
    deadline = t0 + cfg.timeout_s
    counter = _CountingScorer(scorer, cloud, reuse=cfg.reuse_scores)
    if float(weighted_distance(start_row[POS], start_row[QUAT], goal_row[POS], goal_row[QUAT],
                               cfg.metric_pos_scale_m, cfg.metric_rot_scale)) <= cfg.goal_tolerance:
        # no motion: score 1 by definition (the classifier never saw such pairs; data generation
        # skips pairs already within tolerance)
        return _without_search(start, goal, np.vstack([start_row, goal_row]), [1.0], 0, 0, float(clock() - t0))
    if cfg.direct_connect_first:  # not in Algorithm 1
        direct = float(counter(start_row[None, :], goal_row[None, :])[0])
        if direct > cfg.threshold:
            return _without_search(start, goal, np.vstack([start_row, goal_row]), [direct], 1, 1, float(clock() - t0))
    two_edges_allowed = cfg.max_path_edges is None or cfg.max_path_edges >= 2
    if cfg.midpoint_candidates and two_edges_allowed:  # not in Algorithm 1 either: the best two-edge path via a midpoint
        mids = _midpoints(start_row, goal_row, cfg, np.random.default_rng([int(seed), _MIDPOINT_STREAM]), feasible)
        m = mids.shape[0]
        if m:
            both = counter(np.vstack([np.broadcast_to(start_row, mids.shape), mids]),
                           np.vstack([mids, np.broadcast_to(goal_row, mids.shape)]))
            worst = np.minimum(both[:m], both[m:])
            b = int(np.argmax(worst))  # the first of the best
            if worst[b] > cfg.threshold:
                return _without_search(start, goal, np.vstack([start_row, mids[b], goal_row]),
                                       [float(both[b]), float(both[m + b])], counter.calls, counter.pairs,
                                       float(clock() - t0))
    runs: list[_Run] = []
    robust_seqs: list[np.random.SeedSequence] = []
    counts: list[tuple[int, int]] = []
    for i in range(cfg.restarts):
        if i > 0 and clock() >= deadline:
            break
        # = SeedSequence(seed).spawn(restarts)[i], made when needed (spawning 1000 children up
        # front cost ~8 ms per query, a third of an anytime query's median on the rectangular)
        child = np.random.SeedSequence(int(seed), spawn_key=(i,))
        calls0, pairs0 = counter.calls, counter.pairs
        search_seq, robust_seq = child.spawn(2)
        run = _search(start_row, goal_row, counter, cfg, np.random.default_rng(search_seq), clock, deadline, feasible)
        runs.append(run)
        robust_seqs.append(robust_seq)
        counts.append((counter.calls - calls0, counter.pairs - pairs0))
        if run.timed_out:
            break
        if cfg.stop_after_found is not None and sum(r.found for r in runs) >= cfg.stop_after_found:
            break
    # robustness ranking after the search (found paths only; the budget does not cut it short)
    ranking, pruned = _rank_restarts(runs, robust_seqs, counter, cfg)
    stats: list[RestartStats] = []
    for i, (run, rank, (run_calls, run_pairs)) in enumerate(zip(runs, ranking, counts)):
        stats.append(RestartStats(
            index=i, found=run.found, iterations=run.iterations, nodes=len(run.trace) - int(run.found),
            rejections=run.rejections, scorer_calls=run_calls, pairs_scored=run_pairs,
            edges=0 if run.path is None else run.path.shape[0] - 1,
            min_edge_score=math.nan if rank is None else float(rank.min()), timed_out=run.timed_out,
            robust_pruned=pruned[i]))

    found_idx = [i for i, r in enumerate(ranking) if r is not None]
    best = min(found_idx, key=lambda i: _rank_key(ranking[i], i)) if found_idx else None
    waypoints: tuple[Pose, ...] = ()
    scores: tuple[float, ...] = ()
    nominal: tuple[float, ...] = ()
    if best is not None:
        path, path_nominal, path_ranking = runs[best].path, runs[best].scores, ranking[best]
        assert path is not None and path_nominal is not None and path_ranking is not None
        if cfg.shortcut:
            path, path_nominal, path_ranking = _shortcut(path, path_nominal, path_ranking, counter, cfg,
                                                         np.random.default_rng([int(seed), _SHORTCUT_STREAM]))
        middle = tuple(Pose.of(row[POS], row[QUAT]) for row in path[1:-1])
        waypoints = (start,) + middle + (goal,)
        scores = tuple(float(s) for s in path_ranking)
        nominal = tuple(float(s) for s in path_nominal)
    return PlanResult(
        found=best is not None, waypoints=waypoints, edge_scores=scores, nominal_edge_scores=nominal,
        iterations=sum(s.iterations for s in stats), nodes=sum(s.nodes for s in stats),
        planning_time_s=float(clock() - t0), scorer_calls=counter.calls, pairs_scored=counter.pairs,
        timed_out=any(r.timed_out for r in runs), best_restart=best, restarts=tuple(stats),
        traces=tuple(r.trace for r in runs if r.trace is not None),
    )
