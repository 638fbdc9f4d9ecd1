"""Pure core of the high-level planner (paper section IV-B, Algorithm 1): numpy only, no I/O,
no wall clock (injected), no global RNG (seeded per call)."""

from rg_planner.core.config import DIRECTIONS, PlannerConfig
from rg_planner.core.rrt import PlanResult, RestartStats, TreeTrace, direction_steps, plan
from rg_planner.core.scorer import ConstantScorer, Scorer, SmoothScorer, ThresholdScorer

__all__ = [
    "DIRECTIONS",
    "ConstantScorer",
    "PlanResult",
    "PlannerConfig",
    "RestartStats",
    "Scorer",
    "SmoothScorer",
    "ThresholdScorer",
    "TreeTrace",
    "direction_steps",
    "plan",
]
