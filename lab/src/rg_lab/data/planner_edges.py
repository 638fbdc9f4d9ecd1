"""Pose pairs from the planner's own edge distribution (issue 20, item 1): pure, seeded numpy.

The classifier is asked about the edges the RRT proposes (Algorithm 1, ``rg_planner.core``), not
about uniform pairs: measured on the ablation queries, 42-44 % pure rotations, 13-16 % pure
translations, the rest weighted steps, each a multiple of the planner's step sizes (6 mm / 11 deg)
up to its maximum extension (70 mm / 120 deg), plus goal connections (a tree node straight to
the query's goal, 35-176 deg). The uniform training pairs had 0.4 % under 3 mm and 6 % under 11 deg.
:func:`sample_planner_edges` draws, in stated proportions (:class:`PlannerEdgeConfig`):

``rotation`` / ``translation`` / ``weighted``
    A *tree pose* p_near: uniform position in the planner's workspace box and uniform orientation,
    kept only if the hand can grasp the object there (``rg_common.feasibility.grasp_feasibility``;
    the RRT's candidates are feasible too, ``rg_planner.core.feasible``). A *candidate* drawn as
    the RRT draws it (uniform box position, uniform orientation, feasible). The edge is one of the
    planner's steps from p_near toward the candidate in that direction
    (``rg_planner.core.direction_steps``: the rotation direction keeps p_near's position, the
    translation direction its orientation, the weighted one moves both so that neither exceeds its
    step), step ``l`` uniform among the direction's steps (multiples of the step size up to the
    maximum extension, never past the candidate).
``goal``
    A goal connection: from a feasible tree pose to a feasible goal whose position is uniform in the
    box and whose orientation is the tree pose's rotated about a random axis by an angle uniform in
    [0, 180] deg.
``uniform``
    :func:`rg_lab.data.sampling.sample_pairs` (the data box, relative angle uniform 0-180 deg), the
    earlier training distribution, so the classifier still sees long pairs.
``selected``
    The edges of the paths the planner finds with a shipped model on random feasible queries
    (:mod:`rg_lab.data.selected_edges`): the edges a search picks, where the model's precision is
    lowest (data aggregation; default share 0, the second data round sets it).

Pairs within the controller's success tolerance are redrawn (as in ``sampling``). Every pair
says which kind it is (``kinds``). Feasibility is tested with ``grasp_feasibility`` one pose at
a time (15-45 ms a pose here; a 256-pair shard spends ~20 s on it against ~20 min of episodes).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np
from rg_common.contact_geometry import object_shape
from rg_common.feasibility import grasp_feasibility
from rg_common.geometry import Pose
from rg_common.hand import WORKSPACE_HALF_EXTENT_M
from rg_common.quat import QUAT, canonical, quat_from_axis_angle_many, quat_mul_many, random_quat_many, random_unit_vectors
from rg_planner.core import PlannerConfig, direction_steps
from rg_planner.core.config import DIRECTION_ROTATION, DIRECTION_TRANSLATION, DIRECTION_WEIGHTED

from rg_lab.data.selected_edges import PlanQuery, selected_edges
from rg_lab.data.sampling import POS_TOLERANCE_M, ORIENT_TOLERANCE, PairSamplingConfig, sample_pairs, within_tolerance

KIND_ROTATION = "rotation"
KIND_TRANSLATION = "translation"
KIND_WEIGHTED = "weighted"
KIND_GOAL = "goal"
KIND_UNIFORM = "uniform"
KIND_SELECTED = "selected"
KINDS = (KIND_ROTATION, KIND_TRANSLATION, KIND_WEIGHTED, KIND_GOAL, KIND_UNIFORM, KIND_SELECTED)
SELECTORS = ("both", "unified", "own")
_DIRECTION_OF = {KIND_ROTATION: DIRECTION_ROTATION, KIND_TRANSLATION: DIRECTION_TRANSLATION,
                 KIND_WEIGHTED: DIRECTION_WEIGHTED}
MAX_FEASIBLE_DRAWS = 400
"""Draws per feasible pose before giving up (the least feasible object, rectangular2, accepts ~17 %)."""
MAX_PAIR_DRAWS = 200

Feasible = Callable[[np.ndarray], bool]
"""``(7,)`` pose row -> whether the hand can grasp the object there."""


@dataclass(frozen=True)
class PlannerEdgeConfig:
    """Proportions of the kinds (they must sum to 1) and the planner settings the steps follow.

    Defaults: the measured query mix (rotations 42-44 %, translations 13-16 %, the rest weighted)
    scaled to 70 % of the pairs, 15 % goal connections, 15 % uniform pairs."""

    rotation: float = 0.30
    translation: float = 0.10
    weighted: float = 0.30
    goal: float = 0.15
    uniform: float = 0.15
    selected: float = 0.0
    selector: str = "both"
    """``selected`` edges come from plans with the ``unified`` model, the object's ``own`` model or
    ``both`` (queries alternate)."""
    selector_timeout_s: float = 2.0
    """Planning budget of each selector query (the planner service's default is 5 s)."""
    step_pos_m: float = PlannerConfig.step_pos_m
    step_rot_rad: float = PlannerConfig.step_rot_rad
    max_extend_pos_m: float = PlannerConfig.max_extend_pos_m
    max_extend_rot_rad: float = PlannerConfig.max_extend_rot_rad
    workspace_half_extent_m: tuple[float, float, float] = WORKSPACE_HALF_EXTENT_M
    pos_tolerance_m: float = POS_TOLERANCE_M
    orient_tolerance: float = ORIENT_TOLERANCE
    feasible_step_ends: bool = True
    """A step edge ends at one of the direction's steps before its first pose the hand cannot
    grasp, as the planner's expansions stop there (``PlannerConfig.feasible_steps``): the edges
    labelled are the edges the planner asks about. False: any step (the data of
    ``data/reach_planner/`` before this field; its shards' metadata lack it)."""

    def __post_init__(self) -> None:
        shares = self.shares()
        if any(not (math.isfinite(v) and v >= 0) for v in shares.values()):
            raise ValueError(f"PlannerEdgeConfig shares must be finite and >= 0, got {shares}")
        if abs(sum(shares.values()) - 1.0) > 1e-9:
            raise ValueError(f"PlannerEdgeConfig shares must sum to 1, got {sum(shares.values())} ({shares})")
        if self.selector not in SELECTORS:
            raise ValueError(f"selector must be one of {SELECTORS}, got {self.selector!r}")
        if not (math.isfinite(self.selector_timeout_s) and self.selector_timeout_s > 0):
            raise ValueError(f"selector_timeout_s must be > 0, got {self.selector_timeout_s}")
        # the planner validates its own step settings
        self.planner_config()

    def shares(self) -> dict[str, float]:
        return {k: float(getattr(self, k)) for k in KINDS}

    def planner_config(self) -> PlannerConfig:
        return PlannerConfig(step_pos_m=self.step_pos_m, step_rot_rad=self.step_rot_rad,
                             max_extend_pos_m=self.max_extend_pos_m, max_extend_rot_rad=self.max_extend_rot_rad,
                             workspace_half_extent_m=tuple(self.workspace_half_extent_m))

    def to_dict(self) -> dict:
        d = asdict(self)
        d["workspace_half_extent_m"] = list(self.workspace_half_extent_m)
        return d


def kind_counts(n: int, cfg: PlannerEdgeConfig) -> dict[str, int]:
    """``n`` split by the shares: floors, then the remainder to the largest fractions (ties in
    ``KINDS`` order), so the counts sum to ``n`` and do not depend on the random stream."""
    if n < 0:
        raise ValueError("n must be non-negative")
    exact = {k: n * v for k, v in cfg.shares().items()}
    counts = {k: int(math.floor(x)) for k, x in exact.items()}
    rest = n - sum(counts.values())
    for k in sorted(KINDS, key=lambda k: (-(exact[k] - counts[k]), KINDS.index(k)))[:rest]:
        counts[k] += 1
    return counts


def grasp_feasible_for(object_name: str) -> Feasible:
    """``rg_common.feasibility.grasp_feasibility(object_shape(name), pose).ok`` as a pose-row test."""
    shape = object_shape(object_name)
    return lambda row: bool(grasp_feasibility(shape, Pose.of(row[:3], row[3:])).ok)


def _uniform_pose(rng: np.random.Generator, half: np.ndarray) -> np.ndarray:
    return np.concatenate([rng.uniform(-half, half), canonical(random_quat_many(rng, 1))[0]])


def _feasible_pose(rng: np.random.Generator, half: np.ndarray, feasible: Feasible) -> np.ndarray:
    for _ in range(MAX_FEASIBLE_DRAWS):
        p = _uniform_pose(rng, half)
        if feasible(p):
            return p
    raise RuntimeError(f"no grasp-feasible pose in {MAX_FEASIBLE_DRAWS} draws; is the object too large for the hand?")


def _trivial(s: np.ndarray, g: np.ndarray, cfg: PlannerEdgeConfig) -> bool:
    return bool(within_tolerance(s[None], g[None], cfg.pos_tolerance_m, cfg.orient_tolerance)[0])


def _step_pair(rng: np.random.Generator, kind: str, cfg: PlannerEdgeConfig, pcfg: PlannerConfig, half: np.ndarray,
               feasible: Feasible) -> tuple[np.ndarray, np.ndarray]:
    for _ in range(MAX_PAIR_DRAWS):
        near = _feasible_pose(rng, half, feasible)
        cand = _feasible_pose(rng, half, feasible)
        steps = direction_steps(near, cand, _DIRECTION_OF[kind], pcfg)
        if cfg.feasible_step_ends:  # the planner's expansion stops at its first ungraspable step
            held = 0
            while held < steps.shape[0] and feasible(steps[held]):
                held += 1
            steps = steps[:held]
        if steps.shape[0] == 0:
            continue
        goal = steps[int(rng.integers(0, steps.shape[0]))].copy()
        goal[QUAT] = canonical(goal[None, QUAT])[0]
        if not _trivial(near, goal, cfg):
            return near, goal
    raise RuntimeError(f"could not draw a non-trivial {kind} edge in {MAX_PAIR_DRAWS} tries")


def _goal_pair(rng: np.random.Generator, cfg: PlannerEdgeConfig, half: np.ndarray,
               feasible: Feasible) -> tuple[np.ndarray, np.ndarray]:
    for _ in range(MAX_PAIR_DRAWS):
        near = _feasible_pose(rng, half, feasible)
        for _ in range(MAX_FEASIBLE_DRAWS):
            axis = random_unit_vectors(rng, 1)
            dq = quat_from_axis_angle_many(axis, np.array([rng.uniform(0.0, math.pi)]))
            q = canonical(quat_mul_many(dq, near[None, QUAT]))[0]
            goal = np.concatenate([rng.uniform(-half, half), q])
            if feasible(goal):
                break
        else:
            raise RuntimeError(f"no grasp-feasible goal in {MAX_FEASIBLE_DRAWS} draws")
        if not _trivial(near, goal, cfg):
            return near, goal
    raise RuntimeError(f"could not draw a non-trivial goal connection in {MAX_PAIR_DRAWS} tries")


def sample_planner_edges(rng: np.random.Generator, n: int, feasible: Feasible,
                         cfg: PlannerEdgeConfig | None = None,
                         uniform_cfg: PairSamplingConfig | None = None,
                         plan_query: PlanQuery | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``n`` pairs ``(starts, goals, kinds)`` as described in the module docstring; ``kinds`` is an
    object array of :data:`KINDS` names. The kinds come in a random order (``rng``); their counts
    are :func:`kind_counts`. ``feasible``: e.g. :func:`grasp_feasible_for` (object name).
    ``plan_query`` (needed when ``cfg.selected > 0``): the planner that selects edges, e.g.
    :func:`rg_lab.data.selected_edges.planner_query`; the selected edges keep their path order."""
    cfg = cfg or PlannerEdgeConfig()
    counts = kind_counts(n, cfg)
    pcfg = cfg.planner_config()
    half = np.asarray(cfg.workspace_half_extent_m, dtype=float)
    order = np.array([k for k in KINDS for _ in range(counts[k])], dtype=object)
    order = order[rng.permutation(n)] if n else order
    starts, goals = np.empty((n, 7)), np.empty((n, 7))
    uniform_rows = np.flatnonzero(order == KIND_UNIFORM)
    if uniform_rows.size:
        s, g = sample_pairs(rng, int(uniform_rows.size), uniform_cfg)
        starts[uniform_rows], goals[uniform_rows] = s, g
    selected_rows = np.flatnonzero(order == KIND_SELECTED)
    if selected_rows.size:
        if plan_query is None:
            raise ValueError("selected edges need a plan_query (rg_lab.data.selected_edges.planner_query)")
        s, g, _ = selected_edges(int(selected_rows.size), lambda: _feasible_pose(rng, half, feasible), plan_query,
                                 lambda a, b: _trivial(a, b, cfg))
        starts[selected_rows], goals[selected_rows] = s, g
    for i, kind in enumerate(order):
        if kind in (KIND_UNIFORM, KIND_SELECTED):
            continue
        if kind == KIND_GOAL:
            starts[i], goals[i] = _goal_pair(rng, cfg, half, feasible)
        else:
            starts[i], goals[i] = _step_pair(rng, kind, cfg, pcfg, half, feasible)
    return starts, goals, order
