"""The second planner-edge data round: edges the planner selects (rg_lab.data.selected_edges)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rg_common.contact_geometry import object_shape
from rg_lab.data.planner_edges import KIND_SELECTED, PlannerEdgeConfig, sample_planner_edges
from rg_lab.data.selected_edges import planner_query, selected_edges, selector_models
from rg_planner.core import PlannerConfig
from rg_planner.core.feasible import GraspFeasibility

ONLY_SELECTED = dict(rotation=0.0, translation=0.0, weighted=0.0, goal=0.0, uniform=0.0, selected=1.0)


def _row(x_mm: float, angle_deg: float = 0.0) -> np.ndarray:
    half = math.radians(angle_deg) / 2
    return np.array([x_mm / 1000, 0, 0, math.cos(half), 0, 0, math.sin(half)])


class FakePlanner:
    """Query i finds the path x = 0, 10, 20, ... mm (i + 2 poses), every third query none."""

    def __init__(self):
        self.queries = []

    def __call__(self, start, goal, i):
        self.queries.append(i)
        if i % 3 == 2:
            return [], []
        path = [_row(10.0 * k) for k in range(i + 2)]
        return path, [0.8 + 0.01 * k for k in range(i + 1)]


def _far(a, b):
    return np.linalg.norm(a[:3] - b[:3]) >= 0.005


def test_edges_are_the_found_paths_consecutive_edges_in_order_cut_at_n():
    fake = FakePlanner()
    s, g, sc = selected_edges(4, lambda: _row(0.0), fake, lambda a, b: not _far(a, b))
    # query 0: 1 edge (0->10), query 1: 2 edges (0->10, 10->20), query 2: no path, query 3: 4 edges, cut after 1
    assert fake.queries == [0, 1, 2, 3]
    np.testing.assert_allclose(s[:, 0] * 1000, [0, 0, 10, 0], atol=1e-9)
    np.testing.assert_allclose(g[:, 0] * 1000, [10, 10, 20, 10], atol=1e-9)
    np.testing.assert_allclose(sc, [0.80, 0.80, 0.81, 0.80])


def test_trivial_edges_are_skipped_and_a_planner_that_finds_nothing_fails_loudly():
    def tiny(start, goal, i):  # 1 mm edges: all within the tolerance
        return [_row(0.0), _row(1.0), _row(2.0)], [0.9, 0.9]

    with pytest.raises(RuntimeError, match="selected edges"):
        selected_edges(2, lambda: _row(0.0), tiny, lambda a, b: not _far(a, b))
    with pytest.raises(RuntimeError):
        selected_edges(1, lambda: _row(0.0), lambda s, g, i: ([], []), lambda a, b: False)


def test_selected_kind_in_the_sampler_and_its_config():
    fake = FakePlanner()
    f = GraspFeasibility(object_shape("cube"))
    cfg = PlannerEdgeConfig(rotation=0.5, translation=0.0, weighted=0.0, goal=0.0, uniform=0.0, selected=0.5)
    s, g, kinds = sample_planner_edges(np.random.default_rng(1), 6, lambda r: bool(f(np.asarray(r)[None])[0]), cfg,
                                       plan_query=fake)
    sel = kinds == KIND_SELECTED
    assert sel.sum() == 3
    np.testing.assert_allclose(g[sel, 0] - s[sel, 0], 0.010, atol=1e-9)  # the fake planner's 10 mm edges
    with pytest.raises(ValueError, match="plan_query"):
        sample_planner_edges(np.random.default_rng(1), 6, lambda r: True, cfg)
    with pytest.raises(ValueError):
        PlannerEdgeConfig(**ONLY_SELECTED, selector="best")
    with pytest.raises(ValueError):
        PlannerEdgeConfig(**ONLY_SELECTED, selector_timeout_s=0.0)
    assert selector_models("mug", "both") == ["unified", "mug"]
    assert selector_models("rectangular2", "both") == ["unified"]  # no own model: not twice the unified one


@pytest.mark.slow
def test_real_planner_selects_feasible_edges_rated_above_its_threshold():
    """The shipped unified model's plans on the mug: every edge joins grasp-feasible poses (the
    planner's feasibility test) and was rated at least the planner's threshold."""
    f = GraspFeasibility(object_shape("mug"))
    feasible = lambda r: bool(f(np.asarray(r)[None])[0])  # noqa: E731
    cfg = PlannerEdgeConfig(**ONLY_SELECTED, selector="unified")
    rng = np.random.default_rng(5)
    query = planner_query("mug", "unified", 2.0, seed=0)
    scores = []

    def scored(s, g, i):
        path, sc = query(s, g, i)
        scores.extend(sc)
        return path, sc

    s, g, kinds = sample_planner_edges(rng, 5, feasible, cfg, plan_query=scored)
    assert (kinds == KIND_SELECTED).all() and s.shape == (5, 7)
    assert all(feasible(r) for r in s) and all(feasible(r) for r in g)
    assert scores and min(scores) >= PlannerConfig().threshold - 1e-9
