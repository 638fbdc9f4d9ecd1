"""Termination classification of a manipulation episode from the sequence of object poses.

* REACHED: e_p < (1 - reach_margin) reach_pos_tol_m and eq. 5 error < (1 - reach_margin)
  reach_ori_tol (5 mm, 0.05; margin 0 by default, 0.1 for a tracked pose).
* DROPPED: the pose jumped by more than drop_pos_jump_m or drop_rot_jump_rad relative to any
  of the previous drop_window_steps poses (6 mm or 11 deg within 5 control steps: the
  authors' slip criterion). The controller's own motion stays far below that (at most about
  k_v * e_p + lever * k_w per step).
* STUCK: the progress metric e_p / reach_pos_tol + e_q / reach_ori_tol (the planner's distance)
  has not improved by stuck_min_improvement on its best value for stuck_window_steps steps,
  *and* it is not recovering: it is not stuck_min_improvement below its value
  stuck_trend_steps steps ago. The second clause keeps an episode alive while the object
  comes back from a disturbance (e.g. the drag of a pivot swing at the start of a translation,
  which first carries the object away from the goal), however far from its best it still is;
  a stall, a slow drift away or a noisy plateau is still stuck after the window.
* TIMEOUT: the step budget max_steps is spent.
Precedence when several hold at once: REACHED, DROPPED, STUCK, TIMEOUT.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from enum import Enum
from typing import Iterable

import numpy as np

from rg_common.geometry import Pose, orientation_error, pose_errors

from .config import ControllerConfig


class Termination(str, Enum):
    RUNNING = "running"
    REACHED = "reached"
    DROPPED = "dropped"
    STUCK = "stuck"
    TIMEOUT = "timeout"

    @property
    def done(self) -> bool:
        return self is not Termination.RUNNING

    @property
    def success(self) -> bool:
        return self is Termination.REACHED


def is_reached(config: ControllerConfig, e_p: float, e_q: float) -> bool:
    k = 1.0 - config.reach_margin
    return e_p < k * config.reach_pos_tol_m and e_q < k * config.reach_ori_tol


def progress_metric(config: ControllerConfig, e_p: float, e_q: float) -> float:
    return e_p / config.reach_pos_tol_m + e_q / config.reach_ori_tol


def rotation_angle(q_a: np.ndarray, q_b: np.ndarray) -> float:
    """Angle between unit quaternions (rad), from eq. 5: e = sqrt(2) sin(theta / 4)."""
    e = orientation_error(q_a, q_b)
    return 4.0 * math.asin(min(1.0, e / math.sqrt(2.0)))


def is_jump(config: ControllerConfig, previous: Iterable[Pose], current: Pose) -> bool:
    """True when ``current`` is farther than the drop thresholds from any pose in ``previous``."""
    for p in previous:
        if np.linalg.norm(current.position - p.position) > config.drop_pos_jump_m:
            return True
        if rotation_angle(current.quat, p.quat) > config.drop_rot_jump_rad:
            return True
    return False


@dataclass(frozen=True)
class TerminationTracker:
    """Immutable record of what termination needs: recent poses, best progress, step count.

    ``steps`` counts the poses seen so far (= control steps taken before the latest pose).
    """

    steps: int = 0
    recent: tuple[Pose, ...] = field(default=())
    best_metric: float = math.inf
    best_step: int = 0
    status: Termination = Termination.RUNNING
    history: tuple[float, ...] = field(default=())
    """The progress metric of the last stuck_trend_steps + 1 poses (oldest first)."""

    def update(self, config: ControllerConfig, pose: Pose, goal: Pose) -> "TerminationTracker":
        """Account for the pose observed at step ``self.steps``; returns the new tracker whose
        ``status`` is the classification (sticky once done). Poses must be valid."""
        if self.status.done:
            return replace(self, steps=self.steps + 1)
        step = self.steps
        e_p, e_q = pose_errors(goal, pose)
        metric = progress_metric(config, e_p, e_q)
        best_metric, best_step = self.best_metric, self.best_step
        if metric < best_metric - config.stuck_min_improvement or not math.isfinite(best_metric):
            best_metric, best_step = metric, step
        horizon = max(0, config.stuck_trend_steps)
        history = (self.history + (metric,))[-(horizon + 1):]
        recovering = horizon > 0 and len(history) > horizon and metric < history[0] - config.stuck_min_improvement
        if is_reached(config, e_p, e_q):
            status = Termination.REACHED
        elif is_jump(config, self.recent, pose):
            status = Termination.DROPPED
        elif step - best_step >= config.stuck_window_steps and not recovering:
            status = Termination.STUCK
        elif step >= config.max_steps:
            status = Termination.TIMEOUT
        else:
            status = Termination.RUNNING
        recent = (self.recent + (pose,))[-config.drop_window_steps:] if config.drop_window_steps > 0 else ()
        return TerminationTracker(step + 1, recent, best_metric, best_step, status, history)

    def tick(self, config: ControllerConfig) -> "TerminationTracker":
        """A step without a usable pose: time passes (the budget still applies), nothing else."""
        status = self.status
        if not status.done and self.steps >= config.max_steps:
            status = Termination.TIMEOUT
        return replace(self, steps=self.steps + 1, status=status)


def classify_sequence(config: ControllerConfig, poses: Iterable[Pose], goal: Pose) -> tuple[Termination, int]:
    """Classify a pose sequence (one pose per control step, the start first): the first
    terminal status and the step index at which it occurred, or (RUNNING, len)."""
    tracker = TerminationTracker()
    for pose in poses:
        tracker = tracker.update(config, pose, goal)
        if tracker.status.done:
            return tracker.status, tracker.steps - 1
    return tracker.status, tracker.steps
