"""PlannerConfig: the paper's / authors' values as defaults, and validation."""

from __future__ import annotations

import dataclasses
import math

import pytest
from rg_common.hand import WORKSPACE_HALF_EXTENT_M
from rg_planner.core import DIRECTIONS, PlannerConfig


def test_defaults_are_the_facts_sheet_values():
    c = PlannerConfig()
    assert (c.p_goal, c.max_iterations, c.threshold) == (0.2, 500, 0.75)
    assert c.step_pos_m == 0.006 and c.step_rot_rad == pytest.approx(math.radians(11))
    assert c.max_extend_pos_m == 0.07 and c.max_extend_rot_rad == pytest.approx(math.radians(120))
    assert (c.metric_pos_scale_m, c.metric_rot_scale) == (0.005, 0.05)
    assert c.workspace_half_extent_m == WORKSPACE_HALF_EXTENT_M
    assert c.restarts == 10 and c.robust_copies == 10
    assert c.robust_pos_m == 0.005 and c.robust_rot_rad == pytest.approx(math.radians(15))
    assert c.directions == DIRECTIONS == ("weighted", "rotation", "translation")
    assert 0.0 < c.p_reject < 1.0
    assert c.direct_connect_first is True and c.shortcut is True  # ours (issue 20), not Algorithm 1
    assert c.max_path_edges == 8


def test_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        PlannerConfig().p_goal = 0.5  # type: ignore[misc]


@pytest.mark.parametrize("change", [
    {"p_goal": 1.5}, {"p_reject": -0.1}, {"threshold": 2.0}, {"max_iterations": 0}, {"restarts": 0},
    {"step_pos_m": 0.0}, {"step_rot_rad": math.nan}, {"timeout_s": -1.0}, {"robust_copies": -1},
    {"max_path_edges": 0}, {"directions": ()}, {"directions": ("weighted", "weighted")},
    {"directions": ("sideways",)}, {"workspace_half_extent_m": (0.02, 0.02)}, {"max_iterations": 2.5},
])
def test_rejects_bad_values(change):
    with pytest.raises(ValueError):
        PlannerConfig(**change)
