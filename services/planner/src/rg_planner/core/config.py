"""Planner parameters, with the paper's and the authors' code's values as defaults.

Sources: paper section IV-B / Algorithm 1 / eq. 1 (``paper``), the authors' research code as
summarised in the facts sheet (``their code``), or our own choice where neither gives a value
(``ours``; each says why).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from rg_common.hand import WORKSPACE_HALF_EXTENT_M

DIRECTION_WEIGHTED = "weighted"
DIRECTION_ROTATION = "rotation"
DIRECTION_TRANSLATION = "translation"
DIRECTIONS = (DIRECTION_WEIGHTED, DIRECTION_ROTATION, DIRECTION_TRANSLATION)
"""Algorithm 1 line 10, in the paper's order."""


@dataclass(frozen=True)
class PlannerConfig:
    # --- Algorithm 1 -----------------------------------------------------------------------
    max_iterations: int = 500
    """K, iterations per tree (paper / their code: 500). A rejected candidate uses up an
    iteration (Algorithm 1 line 8 is ``continue``)."""
    p_goal: float = 0.2
    """Probability that the candidate is the goal pose (their code: 20 %)."""
    p_reject: float = 0.5
    """P_rej: probability of rejecting a candidate that is farther (eq. 1) from the goal than its
    nearest node. ours: the paper gives no value; their code keeps an unused ``discard_rate=0.2``
    and instead always rejects (a different, axis-based test). 0.5 keeps half of the "away"
    samples for exploration; the tests measure the effect against 0."""
    threshold: float = 0.75
    """An edge is reachable when the classifier's score is strictly above this (paper: ``> thresh``;
    their code: 0.75)."""
    directions: tuple[str, ...] = DIRECTIONS
    """Expansion directions, in order (paper: weighted, rotation, translation)."""
    step_pos_m: float = 0.006
    step_rot_rad: float = math.radians(11.0)
    """Fixed step sizes along a direction (their code: 6 mm, 11 deg). In the weighted direction a
    step moves both together so that neither exceeds its step size."""
    max_extend_pos_m: float = 0.070
    max_extend_rot_rad: float = math.radians(120.0)
    """Largest motion from p_near in one direction (their code: 70 mm, 120 deg); the expansion
    also stops at the candidate itself (ours: their code steps past it)."""
    metric_pos_scale_m: float = 0.005
    metric_rot_scale: float = 0.05
    """Eq. 1: rho = e_p / 0.005 + e_q / 0.05 with e_q the eq. 5 orientation error (their code)."""
    workspace_half_extent_m: tuple[float, float, float] = WORKSPACE_HALF_EXTENT_M
    """Candidate positions are uniform in this box around the grasp-frame origin (paper: 4x4x3 cm)."""
    goal_tolerance: float = 1e-6
    """A new node within this eq. 1 distance of the goal *is* the goal (no goal check needed)."""

    # --- outside Algorithm 1 -------------------------------------------------------------------
    direct_connect_first: bool = True
    """Score start -> goal before the loop and return the 1-edge path when reachable (ours, issue
    20: a goal the controller reaches alone needs no waypoints; 1 pair). False: Algorithm 1 as
    written (its shortest path is 2 edges, matching their code's accepted path lengths of 2..8;
    their code does check but then discards 1-edge paths)."""
    cut_at_first_failure: bool = False
    """Algorithm 1 (lines 12-13): an expansion direction stops at its first step the classifier
    rejects (and, with ``feasible_steps``, at its first step the hand cannot hold). False (ours,
    issue 20): every step is its own star edge p_near -> step, scored, kept when above the
    threshold (and graspable), whatever the steps before it scored. The classifier is not
    monotone along a ray: on the edges RRTConnect found for the open cube, the first 6 mm /
    11 deg step scored 0.62 where the whole 71 deg / 30 mm edge scored 0.84, and another edge
    dipped to 0.72 half-way between 0.85 and 0.89, so the cut threw away edges the classifier
    accepts. Tuning pairs (benchmarks/bench_ompl.py pairs, seed 1, 2 s, the first path):
    found open cube 35 -> 43, mug 39 -> 46, rectangular 50 -> 50 of 50 (RRTConnect 45, 46, 50);
    median time 388 -> 114, 113 -> 61, 25 -> 19 ms. With True, ``first_steps`` saves pairs."""
    midpoint_candidates: int = 4
    """After the direct edge (``direct_connect_first``) fails, and before any tree: the two-edge
    paths start -> m -> goal via this many graspable poses m around the middle of the motion
    (``rrt._midpoints``), scored in one call; the first with the best lower edge score is taken
    when both its edges clear the threshold, on their nominal scores as the direct edge is (ours,
    issue 20: an easy query, the rectangular's median one, then needs no search; not with
    ``max_path_edges`` 1). Tuning pairs as above, with ``cut_at_first_failure``
    False: 8 candidates: median time open cube 114 -> 113 ms, mug 61 -> 62, rectangular
    19 -> 7.9 ms, the same found counts; 16: rectangular 15 ms (more pairs in the call); 2 / 4 /
    6: rectangular 5.0 / 4.9-5.2 / 6.2 ms, mug 61 / 59-61 / 53 ms (repeats of one setting vary
    by ~3 ms). 0: off."""
    midpoint_spread_pos_m: float = 0.005
    midpoint_spread_rot_rad: float = math.radians(30.0)
    """Midpoint candidates after the first (the exact middle) are moved by up to this per axis
    and turned about a random axis by up to this angle."""
    feasible_steps: bool = True
    """With a ``feasible`` test given to ``plan``: steps the hand cannot grasp are not added
    (with ``cut_at_first_failure`` the direction is cut there), so every tree node, hence every
    waypoint, is a feasible grasp (ours, issue 13 item 2; only the random candidates were filtered before, and 40 of the
    104 intermediate waypoints of the committed ablation plans, made without any filter, were
    poses the open hand cannot hold). False: candidates only."""
    shortcut: bool = True
    """After ranking, skip the winning path's waypoints whose bypassing edge the classifier rates
    reachable and no worse than the edges it replaces (``rrt._shortcut``; ours, issue 20: every
    waypoint is one more chance to stop short). False: the tree's path as found."""
    max_path_edges: int | None = 8
    """Goal connections that would give a longer path are not taken (the search goes on), and
    nodes too deep to lead to such a connection are not chosen as p_near. their code: paths over
    8 edges count as failures. None: no limit (Algorithm 1 as written)."""
    skip_repeated_goal_expansion: bool = True
    """When the candidate is the goal and its nearest node was already expanded toward the goal,
    skip the (identical) expansion. Same outcome as Algorithm 1 with a deterministic classifier,
    minus duplicate nodes and wasted calls (their code does this too)."""
    batch_directions: bool = True
    """Score the steps of all directions in one classifier call (2 calls per iteration instead of
    len(directions) + 1). Same result, the same pairs, fewer calls (on by default since issue 20:
    a call costs ~0.3 ms of overhead)."""
    first_steps: int | None = 4
    """Score the first this-many steps of every direction first, the rest of a direction only
    when those all passed (an expansion stops at a direction's first failure, so the steps
    after it are never used). Same tree and path; 22 % fewer pairs on the 90 degree cube query
    (305 -> 237 with k = 4; k = 1, 2, 3, 5, 6, 8 gave 305, 300, 242, 241, 252, 274), at most
    one more call per iteration. None: all steps at once (at most ``len(directions) + 1`` calls
    per iteration, 2 with ``batch_directions``)."""
    reuse_scores: bool = True
    """Within one query, a pair asked again (bit-identical poses, e.g. every restart's first
    expansion toward the goal from the common root) is answered from memory. Same result with a
    deterministic scorer; ~16 % fewer pairs on the 90 degree cube query."""
    robust_pruning: bool = True
    """Score robustness copies only as far as the ranking needs: a path whose (robust) minimum
    already lies below the best path's robust minimum cannot win and is not scored further (see
    ``rrt._rank_restarts``). Same winner and the same scores for it; the losers' ``RestartStats.
    min_edge_score`` is then an upper bound. False: every found path's copies in full."""
    restarts: int = 10
    """Independent trees per query (seeds spawned from the query seed); the found path with the
    highest minimum edge score wins, ties broken by fewer edges, then the earlier restart
    (their code: 10)."""
    stop_after_found: int | None = None
    """Stop starting restarts once this many trees found a path (1: the first path found, as
    OMPL's planners return; with many ``restarts`` this makes the planner anytime: trees are
    grown until one connects or the budget runs out). None: all ``restarts`` trees."""
    robust_copies: int = 10
    """Edge robustness for ranking restarts: a found path's edge score becomes the minimum over the
    nominal score and this many copies with the edge's start pose perturbed. 0: off.
    Their code: 10 copies, applied to found paths only. It ranks paths; it never rejects one."""
    robust_pos_m: float = 0.005
    """Perturbation per axis, uniform in +-this (their code: 5 mm)."""
    robust_rot_rad: float = math.radians(15.0)
    """Perturbation rotation: uniform random axis, angle uniform in [0, this] (their code: 15 deg)."""
    timeout_s: float = 5.0
    """Budget for the whole query (all restarts), on the injected clock; checked before every
    iteration, so one iteration's classifier calls may overrun it."""

    def __post_init__(self) -> None:
        def positive(name: str) -> None:
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"PlannerConfig.{name} must be a finite number > 0, got {v!r}")

        def probability(name: str) -> None:
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0.0 <= v <= 1.0):
                raise ValueError(f"PlannerConfig.{name} must lie in [0, 1], got {v!r}")

        def count(name: str, minimum: int) -> None:
            v = getattr(self, name)
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= minimum):
                raise ValueError(f"PlannerConfig.{name} must be an int >= {minimum}, got {v!r}")

        for name in ("step_pos_m", "step_rot_rad", "max_extend_pos_m", "max_extend_rot_rad",
                     "metric_pos_scale_m", "metric_rot_scale", "timeout_s"):
            positive(name)
        for name in ("p_goal", "p_reject", "threshold"):
            probability(name)
        count("max_iterations", 1)
        count("restarts", 1)
        count("robust_copies", 0)
        count("midpoint_candidates", 0)
        if self.stop_after_found is not None:
            count("stop_after_found", 1)
        if self.first_steps is not None:
            count("first_steps", 1)
        if self.max_path_edges is not None:
            count("max_path_edges", 1)
        if not (math.isfinite(self.goal_tolerance) and self.goal_tolerance >= 0):
            raise ValueError(f"PlannerConfig.goal_tolerance must be >= 0, got {self.goal_tolerance!r}")
        for name in ("robust_pos_m", "robust_rot_rad", "midpoint_spread_pos_m", "midpoint_spread_rot_rad"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"PlannerConfig.{name} must be >= 0, got {v!r}")
        if len(self.workspace_half_extent_m) != 3 or not all(
            math.isfinite(h) and h > 0 for h in self.workspace_half_extent_m
        ):
            raise ValueError(f"PlannerConfig.workspace_half_extent_m must be 3 positive numbers, got "
                             f"{self.workspace_half_extent_m!r}")
        if not self.directions or len(set(self.directions)) != len(self.directions) or any(
            d not in DIRECTIONS for d in self.directions
        ):
            raise ValueError(f"PlannerConfig.directions must be distinct names from {DIRECTIONS}, got "
                             f"{self.directions!r}")
