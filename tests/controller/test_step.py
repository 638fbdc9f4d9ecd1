"""The entry point: closed loop on an ideal rolling sphere, limits, contact loss, holds."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from rg_common import hand
from rg_common.geometry import Pose, pose_errors, quat_from_axis_angle
from rg_controller.core import ControllerConfig, Termination, fit_sphere, forward_kinematics, init_state, step

from ._support import idx, material_displacement, nominal_joints, rolling_sphere_update

CFG = ControllerConfig()
BASES = np.array([idx(f.name, "base") for f in hand.FINGERS])
PIVOTS = np.array([idx(f.name, "pivot") for f in hand.FINGERS])
ROLLERS = np.array([idx(f.name, "roller") for f in hand.FINGERS])
IS_PALM = np.array([f.is_palm for f in hand.FINGERS])


def _start():
    q = nominal_joints()
    centre = fit_sphere(forward_kinematics(q).roller_centre).centre
    return q, Pose.of(centre, [1, 0, 0, 0])


def _run(goal: Pose, max_steps: int = 600):
    """Controller against an ideal rolling-without-slip sphere with perfect joint tracking."""
    q, pose = _start()
    state = init_state()
    for _ in range(max_steps + 1):
        targets, state, info = step(CFG, q, pose, goal, state)
        if info.termination.done:
            return info, pose, state
        moved = material_displacement(q, targets, info.contact_points)
        pose = rolling_sphere_update(pose, info.sphere.centre, info.contact_points, moved)
        q = targets
    raise AssertionError("no termination")


@pytest.mark.parametrize(
    "offset, axis, angle",
    [
        ((0.01, 0.0, 0.0), (0, 0, 1), 0.0),
        ((0.0, -0.008, 0.006), (0, 0, 1), 0.0),
        ((0.0, 0.0, 0.0), (0, 0, 1), 0.8),
        ((0.0, 0.0, 0.0), (1, 0, 0), 0.8),
        ((0.008, -0.005, 0.004), (1, 1, 0), 1.0),
    ],
)
def test_closed_loop_reaches_the_goal_on_a_rolling_sphere(offset, axis, angle):
    _, start = _start()
    goal = Pose.of(start.position + offset, quat_from_axis_angle(axis, angle))
    info, pose, state = _run(goal)
    assert info.termination is Termination.REACHED, info
    e_p, e_q = pose_errors(goal, pose)
    assert e_p < CFG.reach_pos_tol_m and e_q < CFG.reach_ori_tol
    assert state.steps < CFG.max_steps


def test_first_step_moves_the_object_toward_the_goal():
    # one step's joint motion, mapped through the rolling plant, reduces both errors
    q, pose = _start()
    goal = Pose.of(pose.position + [0.005, 0.004, -0.003], quat_from_axis_angle([0.2, 1, 0.3], 0.7))
    targets, _, info = step(CFG, q, pose, goal, init_state())
    moved = material_displacement(q, targets, info.contact_points)
    after = rolling_sphere_update(pose, info.sphere.centre, info.contact_points, moved)
    (p0, q0), (p1, q1) = pose_errors(goal, pose), pose_errors(goal, after)
    assert p1 < p0 and q1 < q0


def test_increments_respect_the_per_step_and_joint_limits():
    rng = np.random.default_rng(40)
    cfg = replace(CFG, pos_gain_per_step=1.0, rot_gain_per_step=1.0, pivot_aim_step_rad=math.radians(50))
    for _ in range(100):
        q, pose = _start()
        q[PIVOTS] = rng.uniform(-math.pi, math.pi, 4)
        q[BASES] = np.clip(q[BASES] + rng.uniform(-0.1, 0.1, 4) * np.where(IS_PALM, 0.1, 1.0),
                           hand.JOINT_LOWER[BASES], hand.JOINT_UPPER[BASES])
        goal = Pose.of(rng.uniform(-0.03, 0.03, 3), rng.normal(size=4))
        targets, _, info = step(cfg, q, pose, goal, init_state())
        d = targets - q
        assert np.all(targets >= hand.JOINT_LOWER) and np.all(targets <= hand.JOINT_UPPER)
        in_contact = info.in_contact
        base_lim = np.where(IS_PALM, cfg.max_palm_step_m, cfg.max_base_step_rad)
        assert np.all(np.abs(d[BASES])[in_contact] <= base_lim[in_contact] + 1e-12)
        assert np.all(np.abs(d[ROLLERS]) <= cfg.max_roller_step_rad + 1e-12)
        assert np.all(np.abs(d[PIVOTS]) <= cfg.pivot_step_limit_rad + 1e-12)


def test_config_units():
    assert CFG.max_base_step_rad == pytest.approx(math.radians(4.0))
    assert CFG.max_pivot_step_rad == pytest.approx(math.radians(50.0))
    assert CFG.max_roller_step_rad == pytest.approx(math.radians(10.0))
    assert CFG.max_palm_step_m == pytest.approx(0.010)
    assert CFG.pivot_step_limit_rad == pytest.approx(math.radians(3.0))
    assert CFG.pos_gain_per_s == pytest.approx(1.2) and CFG.rot_gain_per_s == pytest.approx(2.0)
    fast = CFG.rescaled(0.005)
    assert fast.pos_gain_per_s == pytest.approx(1.2) and fast.max_steps == 1200
    assert fast.max_roller_step_rad == pytest.approx(math.radians(5.0))


def test_flagged_finger_closes_and_holds_its_roller():
    q, pose = _start()
    goal = Pose.of(pose.position + [0.01, 0, 0], [1, 0, 0, 0])
    state = init_state(initial_targets=q)
    lost = np.array([False, True, False, True])
    targets, _, info = step(CFG, q, pose, goal, state, contact_lost=lost)
    np.testing.assert_array_equal(info.in_contact, ~lost)
    b, d = hand.FINGER_NAMES.index("B"), hand.FINGER_NAMES.index("D")
    assert targets[BASES[b]] - q[BASES[b]] == pytest.approx(math.radians(-0.3))
    assert targets[BASES[d]] - q[BASES[d]] == pytest.approx(CFG.palm_close_step_m)
    for i in (b, d):
        assert targets[ROLLERS[i]] == q[ROLLERS[i]] and targets[PIVOTS[i]] == q[PIVOTS[i]]
    assert np.any(targets[ROLLERS[[0, 2]]] != q[ROLLERS[[0, 2]]])  # the others roll


def test_finger_that_opened_away_from_the_object_is_detected():
    q, pose = _start()
    goal = Pose.of(pose.position + [0.0, 0.0, 0.005], [1, 0, 0, 0])
    _, state, info = step(CFG, q, pose, goal, init_state())
    assert np.all(info.in_contact)
    opened = state.targets.copy()
    opened[BASES[0]] += math.radians(8.0)  # A opens by ~17 mm at the fingertip (and is there)
    targets, _, info = step(CFG, opened, pose, goal, replace(state, targets=opened))
    np.testing.assert_array_equal(info.in_contact, [False, True, True, True])
    assert targets[BASES[0]] == pytest.approx(opened[BASES[0]] + CFG.close_step_rad)
    # pushed open while the command stayed closed: the command is held, not dragged open
    targets, _, _ = step(CFG, opened, pose, goal, state)
    assert targets[BASES[0]] == pytest.approx(state.targets[BASES[0]])


def test_base_targets_accumulate_and_keep_the_squeeze():
    q, pose = _start()
    squeeze = q.copy()
    squeeze[BASES] += np.where(IS_PALM, 0.002, math.radians(-2.0))
    state = init_state(initial_targets=squeeze)
    targets, state, _ = step(CFG, q, pose, pose, state)  # goal == current: reached, hold
    np.testing.assert_allclose(targets, squeeze)
    goal = Pose.of(pose.position + [0.0, 0.0, 0.01], [1, 0, 0, 0])
    state = init_state(initial_targets=squeeze)
    targets, state, _ = step(CFG, q, pose, goal, state)
    lead = targets[BASES] - q[BASES]
    np.testing.assert_allclose(lead, squeeze[BASES] - q[BASES], atol=math.radians(0.5))


def test_step_is_pure():
    q, pose = _start()
    goal = Pose.of(pose.position + [0.004, 0, 0], quat_from_axis_angle([0, 1, 0], 0.3))
    state = init_state()
    q_copy = q.copy()
    a = step(CFG, q, pose, goal, state)
    b = step(CFG, q, pose, goal, state)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(q, q_copy)
    assert state.targets is None and state.steps == 0
    assert a[1].steps == 1


def test_terminated_episode_holds():
    q, pose = _start()
    targets, state, info = step(CFG, q, pose, pose, init_state())
    assert info.termination is Termination.REACHED and info.hold
    np.testing.assert_array_equal(targets, q)
    q2 = q + 0.01
    targets2, _, info2 = step(CFG, q2, pose, Pose.of(pose.position + 0.01, [1, 0, 0, 0]), state)
    assert info2.hold and info2.termination is Termination.REACHED  # sticky
    np.testing.assert_array_equal(targets2, targets)
