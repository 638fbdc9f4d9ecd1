"""Edges the planner *selects*: the second round of planner-edge data (issue 20, data aggregation).

The first round (:mod:`rg_lab.data.planner_edges`) labels the edges the RRT *asks about*. The
ablation showed the gap that leaves: of the edges the planner keeps (the found paths, after
shortcutting) the controller reaches 65-67 % on the open cube and the mug, where the classifier
rated every one above 0.75 and its held-out precision at that threshold is 0.73-0.88
(``docs/ablation.md``). A search picks, out of thousands of queried edges, those the model
over-rates most: the classic distribution shift of a learned validator. The remedy is to label
the selected edges themselves and train on them (one round of dataset aggregation, as DAgger
does for policies).

:func:`selected_edges` runs the planner with a shipped model on random queries (start and goal
uniform in the planner's workspace box with uniform orientations, both grasp-feasible, as the
ablation draws them) and returns the edges of each found path in order, with the score the model
gave each. Pure apart from the injected ``plan_query`` (:func:`planner_query` builds the real one
from the shipped models).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from rg_common.geometry import Pose
from rg_common.quat import QUAT, canonical

PlanQuery = Callable[[np.ndarray, np.ndarray, int], tuple[list[np.ndarray], list[float]]]
"""``(start row, goal row, query index) -> (waypoint rows from start to goal, edge scores)``;
empty lists when no path is found."""

MAX_QUERIES_PER_EDGE = 20
"""Queries tried per wanted edge before giving up (a model that finds no path at all)."""


def selected_edges(n: int, draw_pose: Callable[[], np.ndarray], plan_query: PlanQuery,
                   trivial: Callable[[np.ndarray, np.ndarray], bool]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``n`` edges ``(starts, goals, scores)`` taken in order from the paths ``plan_query`` finds
    for queries ``(draw_pose(), draw_pose())`` (``draw_pose`` holds the random stream); trivial
    edges (within the success tolerance) are skipped; the last path is cut at ``n``."""
    starts, goals, scores = [], [], []
    queries = 0
    while len(starts) < n:
        if queries >= MAX_QUERIES_PER_EDGE * max(n, 1):
            raise RuntimeError(f"{queries} planning queries gave {len(starts)} of {n} selected edges")
        s, g = draw_pose(), draw_pose()
        path, edge_scores = plan_query(s, g, queries)
        queries += 1
        for a, b, sc in zip(path[:-1], path[1:], edge_scores):
            if len(starts) == n:
                break
            if trivial(a, b):
                continue
            a, b = np.array(a, dtype=float), np.array(b, dtype=float)
            a[QUAT], b[QUAT] = canonical(a[None, QUAT])[0], canonical(b[None, QUAT])[0]
            starts.append(a)
            goals.append(b)
            scores.append(float(sc))
    return (np.array(starts).reshape(-1, 7), np.array(goals).reshape(-1, 7), np.array(scores, dtype=float))


def selector_models(object_name: str, choice: str) -> list[str]:
    """The shipped models whose plans give the edges: ``unified``, ``own`` (the object's own
    model, the unified one where it has none) or ``both`` (queries alternate between them)."""
    from rg_planner.learn.registry import UNIFIED, model_for_object

    own = model_for_object(object_name) or UNIFIED
    if choice == "unified":
        return [UNIFIED]
    if choice == "own":
        return [own]
    if choice == "both":
        return [UNIFIED] if own == UNIFIED else [UNIFIED, own]
    raise ValueError(f"selector must be 'unified', 'own' or 'both', got {choice!r}")


def planner_query(object_name: str, choice: str, timeout_s: float, seed: int) -> PlanQuery:
    """The real :data:`PlanQuery`: ``rg_planner.core.plan`` with the shipped models of
    :func:`selector_models` (query ``i`` uses model ``i mod len``), the planner's grasp-feasibility
    test (as the service and ``rg eval`` plan), the planner's defaults and ``timeout_s``; planner
    seed ``seed + i``. The scores returned are the nominal edges' (those the threshold gates; the
    path's ranking used the robust minimum over noisy copies)."""
    import torch
    from rg_planner.core import PlannerConfig, plan
    from rg_planner.core.feasible import feasibility_for
    from rg_planner.learn.registry import load_scorer

    torch.set_num_threads(1)
    scorers = [load_scorer(m) for m in selector_models(object_name, choice)]
    feasible = feasibility_for(object_name)
    cfg = PlannerConfig(timeout_s=timeout_s)

    def query(start: np.ndarray, goal: np.ndarray, i: int) -> tuple[list[np.ndarray], list[float]]:
        res = plan(Pose.of(start[:3], start[3:]), Pose.of(goal[:3], goal[3:]), scorers[i % len(scorers)], object_name,
                   cfg, seed=seed + i, feasible=feasible)
        if not res.found:
            return [], []
        return ([np.concatenate([w.pos_m, w.quat_wxyz]) for w in res.waypoints],
                [float(x) for x in res.nominal_edge_scores])

    return query
