"""Termination classification on synthetic pose sequences (one pose per control step)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rg_common.geometry import Pose, orientation_error, quat_from_axis_angle
from rg_controller.core import ControllerConfig, Termination, classify_sequence

CFG = ControllerConfig()
GOAL = Pose.of([0.01, 0.0, 0.0], quat_from_axis_angle([0, 0, 1], 0.6))


def _pose(x, angle, axis=(0, 0, 1)):
    return Pose.of([x, 0.0, 0.0], quat_from_axis_angle(axis, angle))


@pytest.mark.parametrize("margin", [0.0, 0.1])
def test_reached_at_the_first_pose_inside_both_tolerances_less_the_margin(margin):
    # exponential approach of position and angle
    xs = [0.01 * (1 - 0.97**k) for k in range(400)]
    angs = [0.6 * (1 - 0.98**k) for k in range(400)]
    poses = [_pose(x, a) for x, a in zip(xs, angs)]

    def first_inside(m: float) -> int:
        return next(k for k in range(400) if abs(0.01 - xs[k]) < 0.005 * (1 - m)
                    and orientation_error(GOAL.quat, poses[k].quat) < 0.05 * (1 - m))

    assert classify_sequence(ControllerConfig(reach_margin=margin), poses, GOAL) == (Termination.REACHED, first_inside(margin))
    if margin:  # the margin stops later than the bare tolerances
        assert first_inside(margin) > first_inside(0.0)


def test_a_position_jump_over_6_mm_within_5_steps_is_a_drop():
    steady = [_pose(0.0, 0.0)] * 10
    assert classify_sequence(CFG, steady + [Pose.of([0.0, 0.0, -0.0065], [1, 0, 0, 0])], GOAL) == (Termination.DROPPED, 10)
    assert classify_sequence(CFG, steady + [Pose.of([0.0, 0.0, -0.0055], [1, 0, 0, 0])], GOAL)[0] is Termination.RUNNING
    # 1.3 mm per step: 6.5 mm over 5 steps, detected when the 5-step span exceeds 6 mm
    fall = [Pose.of([0.0, 0.0, -0.0013 * k], [1, 0, 0, 0]) for k in range(20)]
    assert classify_sequence(CFG, fall, GOAL) == (Termination.DROPPED, 5)
    # 1.1 mm per step: 5.5 mm over 5 steps, a fast but legal motion
    slide = [Pose.of([0.0, 0.0, -0.0011 * k], [1, 0, 0, 0]) for k in range(20)]
    assert classify_sequence(CFG, slide, GOAL)[0] is Termination.RUNNING


def test_a_rotation_jump_over_11_degrees_is_a_drop():
    steady = [_pose(0.0, 0.0)] * 10
    tip = _pose(0.0, math.radians(12.0), axis=(1, 0, 0))
    assert classify_sequence(CFG, steady + [tip], GOAL) == (Termination.DROPPED, 10)
    small = _pose(0.0, math.radians(10.0), axis=(1, 0, 0))
    assert classify_sequence(CFG, steady + [small], GOAL)[0] is Termination.RUNNING


def test_no_progress_for_the_window_is_stuck():
    n = CFG.stuck_window_steps + 150
    poses = [_pose(0.0, 0.0)] * n
    assert classify_sequence(CFG, poses, GOAL) == (Termination.STUCK, CFG.stuck_window_steps)
    # tiny progress below the threshold is still stuck
    creep = [_pose(1e-7 * k, 0.0) for k in range(n)]
    assert classify_sequence(CFG, creep, GOAL)[0] is Termination.STUCK


def test_slow_steady_progress_times_out_at_the_budget():
    far = Pose.of([0.1, 0.0, 0.0], [1, 0, 0, 0])
    poses = [Pose.of([0.1 * k / 1000, 0.0, 0.0], [1, 0, 0, 0]) for k in range(700)]  # 0.1 mm per step
    assert classify_sequence(CFG, poses, far) == (Termination.TIMEOUT, CFG.max_steps)


def test_reached_takes_precedence_over_a_jump():
    steady = [_pose(0.0, 0.0)] * 3
    assert classify_sequence(CFG, steady + [GOAL], GOAL) == (Termination.REACHED, 3)


@pytest.mark.parametrize("budget", [1, 50])
def test_budget_is_configurable(budget):
    from dataclasses import replace

    cfg = replace(CFG, max_steps=budget, stuck_window_steps=10_000)
    poses = [_pose(0.0, 0.0)] * (budget + 5)
    assert classify_sequence(cfg, poses, GOAL) == (Termination.TIMEOUT, budget)
    assert classify_sequence(cfg, poses[:budget], GOAL) == (Termination.RUNNING, budget)


def test_rotation_angle_helper_matches_eq5():
    from rg_controller.core.termination import rotation_angle

    for ang in np.linspace(0, math.pi, 7):
        q = quat_from_axis_angle([0.3, -0.2, 0.9], ang)
        assert rotation_angle(np.array([1.0, 0, 0, 0]), q) == pytest.approx(ang, abs=1e-7)
