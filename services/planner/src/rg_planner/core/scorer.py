"""The reachability classifier's interface, and synthetic classifiers with known answers.

The learned PointNet classifier implements :class:`Scorer`; the planner only ever calls
``score`` with batches, and passes the object (``cloud``) through untouched, so a scorer may
take a point cloud, an object name, or a pre-encoded handle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from rg_common.quat import POS, POSE_DIM, QUAT, quat_angle_many


@runtime_checkable
class Scorer(Protocol):
    def score(self, cloud: Any, starts: np.ndarray, goals: np.ndarray) -> np.ndarray:
        """Probability that the low-level controller moves the object from each start to its goal.

        ``starts`` and ``goals``: ``(N, 7)`` float arrays ``[x, y, z, w, qx, qy, qz]`` (metres,
        unit quaternions wxyz, grasp frame). Returns ``(N,)`` values in [0, 1].
        """
        ...


def _check_pairs(starts: np.ndarray, goals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    starts = np.asarray(starts, dtype=float)
    goals = np.asarray(goals, dtype=float)
    if starts.ndim != 2 or starts.shape[1] != POSE_DIM or starts.shape != goals.shape:
        raise ValueError(f"starts and goals must both be (N, {POSE_DIM}), got {starts.shape} and {goals.shape}")
    return starts, goals


@dataclass(frozen=True)
class ThresholdScorer:
    """Reachable (score 1) iff the rotation is below ``max_rot_rad`` and the translation below
    ``max_pos_m``; 0 otherwise. Its reachable set is known exactly, for tests."""

    max_rot_rad: float = math.radians(40.0)
    max_pos_m: float = 0.010

    def reachable(self, starts: np.ndarray, goals: np.ndarray) -> np.ndarray:
        starts, goals = _check_pairs(starts, goals)
        d = np.linalg.norm(goals[:, POS] - starts[:, POS], axis=1)
        a = quat_angle_many(starts[:, QUAT], goals[:, QUAT])
        return (a < self.max_rot_rad) & (d < self.max_pos_m)

    def score(self, cloud: Any, starts: np.ndarray, goals: np.ndarray) -> np.ndarray:
        return self.reachable(starts, goals).astype(float)


@dataclass(frozen=True)
class SmoothScorer:
    """A graded score: ``sigmoid(sharpness * (1 - max(angle / max_rot_rad, dist / max_pos_m)))``.

    0.5 on the boundary of the ThresholdScorer set, near 1 for short motions: different paths get
    different minimum edge scores (restart selection, robustness)."""

    max_rot_rad: float = math.radians(40.0)
    max_pos_m: float = 0.010
    sharpness: float = 6.0

    def score(self, cloud: Any, starts: np.ndarray, goals: np.ndarray) -> np.ndarray:
        starts, goals = _check_pairs(starts, goals)
        d = np.linalg.norm(goals[:, POS] - starts[:, POS], axis=1) / self.max_pos_m
        a = quat_angle_many(starts[:, QUAT], goals[:, QUAT]) / self.max_rot_rad
        return 1.0 / (1.0 + np.exp(-self.sharpness * (1.0 - np.maximum(d, a))))


@dataclass(frozen=True)
class ConstantScorer:
    """The same score for every pair (0: nothing is reachable)."""

    value: float = 0.0

    def score(self, cloud: Any, starts: np.ndarray, goals: np.ndarray) -> np.ndarray:
        starts, _ = _check_pairs(starts, goals)
        return np.full(starts.shape[0], float(self.value))
