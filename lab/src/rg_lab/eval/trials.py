"""The ablation's trial design: objects, conditions, seeded start/goal pairs and per-trial
perturbations (see :mod:`rg_lab.eval.evaluate` and :mod:`rg_lab.eval.protocol`)."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from rg_common.geometry import Pose

from .protocol import Perturbation, Randomisation, draw_feasible_pairs


OBJECTS = ("cube", "cube_w_opening", "mug", "rectangular", "prism_w_handle")
LABELS = {"cube": "A", "cube_w_opening": "B", "mug": "C", "rectangular": "D", "prism_w_handle": "E"}
CONDITIONS = ("c1", "c2", "c3")
CONDITION_NAMES = {"c1": "planner + per-object model", "c2": "planner + unified model", "c3": "controller alone"}
UNIFIED = "unified"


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


def trial_perturbation(randomisation: Randomisation, obj: str, pair: int, repeat: int, seed: int) -> Perturbation:
    """The trial's draw of the randomisation (the same for every condition: conditions are
    compared on the same physics)."""
    ss = np.random.SeedSequence([seed, OBJECTS.index(obj) if obj in OBJECTS else 99, pair, repeat])
    return randomisation.draw(int(ss.generate_state(1)[0] & 0x7FFFFFFF))


def draw_pairs(obj: str, pairs: int, seed: int) -> tuple[list[tuple[Pose, Pose]], dict]:
    """Seeded start/goal pairs, both poses feasible (:func:`rg_lab.eval.protocol.draw_feasible_pairs`)."""
    rng = np.random.default_rng([seed, OBJECTS.index(obj) if obj in OBJECTS else 99])
    return draw_feasible_pairs(obj, pairs, rng)
