"""The ablation's trial design: objects, conditions, seeded start/goal pairs and per-repeat
perturbations (see :mod:`rg_lab.eval.evaluate`)."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from rg_common import hand
from rg_common.geometry import Pose, random_quat


OBJECTS = ("cube", "cube_w_opening", "mug", "rectangular", "prism_w_handle")
LABELS = {"cube": "A", "cube_w_opening": "B", "mug": "C", "rectangular": "D", "prism_w_handle": "E"}
CONDITIONS = ("c1", "c2", "c3")
CONDITION_NAMES = {"c1": "planner + per-object model", "c2": "planner + unified model", "c3": "controller alone"}
UNIFIED = "unified"
FRICTION_RANGE = (0.8, 1.2)
"""Repeats scale the object's friction coefficients by a factor drawn uniformly in this range."""
REPEAT_SEED_STRIDE = 1000


@dataclass(frozen=True)
class Trial:
    object: str
    pair: int
    repeat: int
    condition: str

    @property
    def key(self) -> str:
        return f"{self.object}/{self.pair}/{self.repeat}/{self.condition}"


def conditions_for(obj: str, conditions: Iterable[str]) -> list[str]:
    """E has no per-object model: condition 1 does not apply to it."""
    return [c for c in conditions if not (c == "c1" and obj == "prism_w_handle")]


def random_pose(rng: np.random.Generator) -> Pose:
    half = np.asarray(hand.WORKSPACE_HALF_EXTENT_M)
    return Pose.of(rng.uniform(-half, half), random_quat(rng))


def friction_scale(obj: str, pair: int, repeat: int, seed: int) -> float:
    rng = np.random.default_rng([seed, pair, repeat, OBJECTS.index(obj) if obj in OBJECTS else 99])
    return float(rng.uniform(*FRICTION_RANGE)) if repeat > 0 else 1.0


def draw_pairs(obj: str, pairs: int, seed: int, max_draws: int = 200) -> list[tuple[Pose, Pose]]:
    """Random (start, goal) pairs whose start the hand can grasp (screened in the sim)."""
    from rg_sim.sim import HandSim

    sim = HandSim(obj)
    rng = np.random.default_rng([seed, OBJECTS.index(obj) if obj in OBJECTS else 99])
    out: list[tuple[Pose, Pose]] = []
    for _ in range(max_draws):
        if len(out) == pairs:
            break
        start, goal = random_pose(rng), random_pose(rng)
        if sim.reset(obj, start, seed=0).ok:
            out.append((start, goal))
    if len(out) < pairs:
        raise RuntimeError(f"{obj}: only {len(out)} graspable starts in {max_draws} draws")
    return out
