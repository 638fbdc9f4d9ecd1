"""Shared helpers for the planner core tests."""

from __future__ import annotations

import math

import numpy as np
from rg_common.geometry import Pose, quat_from_axis_angle, quat_mul, random_quat
from rg_common.hand import WORKSPACE_HALF_EXTENT_M
from rg_planner.core import PlannerConfig

FAST = PlannerConfig(restarts=1, robust_copies=0, timeout_s=60.0, direct_connect_first=False, shortcut=False,
                     cut_at_first_failure=True, midpoint_candidates=0)
"""Algorithm 1 as written (no direct check, no midpoint paths, expansions cut at their first
failure, no shortcut), one tree, no robustness copies: what most tests need, and fast."""


class FakeClock:
    """Deterministic clock: each call returns the current time, then advances it by ``dt_s``."""

    def __init__(self, dt_s: float = 0.0, t0_s: float = 1000.0) -> None:
        self.t = t0_s
        self.dt_s = dt_s
        self.calls = 0

    def __call__(self) -> float:
        now = self.t
        self.t += self.dt_s
        self.calls += 1
        return now


class RecordingScorer:
    """Wraps a scorer and records the batch size of every call."""

    def __init__(self, inner) -> None:
        self.inner = inner
        self.batches: list[int] = []

    def score(self, cloud, starts, goals):
        self.batches.append(int(np.asarray(starts).shape[0]))
        return self.inner.score(cloud, starts, goals)


def cube_quarter_turn() -> tuple[Pose, Pose]:
    """The cube at the grasp origin, to be turned 90 degrees about z and moved 5 mm along x."""
    return Pose.identity(), Pose.of((0.005, 0.0, 0.0), quat_from_axis_angle([0, 0, 1], math.pi / 2))


def random_queries(n: int, seed: int, min_rot_rad: float, max_rot_rad: float,
                   max_shift_m: float = 0.015) -> list[tuple[Pose, Pose]]:
    """Start/goal pairs inside the workspace with a relative rotation in [min, max]."""
    rng = np.random.default_rng(seed)
    half = np.asarray(WORKSPACE_HALF_EXTENT_M)
    out = []
    while len(out) < n:
        p0 = rng.uniform(-half, half)
        p1 = p0 + rng.uniform(-max_shift_m, max_shift_m, size=3)
        if np.any(np.abs(p1) > half):
            continue
        q0 = random_quat(rng)
        dq = quat_from_axis_angle(rng.normal(size=3), rng.uniform(min_rot_rad, max_rot_rad))
        out.append((Pose.of(p0, q0), Pose.of(p1, quat_mul(dq, q0))))
    return out


def rows(poses) -> np.ndarray:
    return np.array([np.concatenate([p.position, p.quat]) for p in poses])
