"""No NaN leaves the core: degenerate geometry, zero errors, non-finite inputs (seeded sweep)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rg_common import hand
from rg_common.geometry import Pose, random_quat
from rg_controller.core import (
    ControllerConfig,
    Termination,
    base_direction,
    base_increment,
    contact_geometry,
    contact_velocities,
    desired_object_motion,
    forward_kinematics,
    init_state,
    project,
    roller_increment,
    rolling_direction,
    step,
)

from ._support import nominal_joints, random_joints

CFG = ControllerConfig()


def _finite_output(targets, state, info):
    assert targets.shape == (hand.N_JOINTS,) and np.all(np.isfinite(targets))
    assert np.all(targets >= hand.JOINT_LOWER) and np.all(targets <= hand.JOINT_UPPER)
    for a in (info.contact_normals, info.contact_points, info.contact_velocities, info.alpha, info.beta,
              info.pivot_goal, info.r_eff_m, state.targets):
        assert np.all(np.isfinite(a))
    assert math.isfinite(info.pos_error_m) and math.isfinite(info.orientation_error) and math.isfinite(info.scale)


@pytest.mark.filterwarnings("error")
def test_seeded_sweep_of_random_and_degenerate_inputs():
    rng = np.random.default_rng(50)
    bad = [np.nan, np.inf, -np.inf]
    for k in range(300):
        q = random_joints(rng)
        if k % 7 == 0:  # joints at their limits
            q = np.where(rng.random(hand.N_JOINTS) < 0.5, hand.JOINT_LOWER, hand.JOINT_UPPER)
            q[~np.isfinite(q)] = 0.0
        pose = Pose.of(rng.uniform(-0.05, 0.05, 3), random_quat(rng))
        goal = pose if k % 5 == 0 else Pose.of(rng.uniform(-0.05, 0.05, 3), random_quat(rng))  # zero error
        if k % 11 == 0:
            goal = Pose.of(pose.position, -pose.quat)  # same orientation, other hemisphere
        if k % 13 == 0:
            goal = Pose.of(pose.position, [-pose.quat[1], pose.quat[0], -pose.quat[3], pose.quat[2]])  # 180 deg
        expect_hold = False
        if k % 3 == 0:
            q[rng.integers(hand.N_JOINTS)] = bad[(k // 3) % 3]
            expect_hold = True
        if k % 17 == 0:
            pose = Pose((np.nan, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0))
            expect_hold = True
        if k % 19 == 0:
            goal = Pose((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0))  # built unchecked: zero quaternion
            expect_hold = True
        state = init_state(initial_targets=nominal_joints() if k % 2 else None)
        targets, state, info = step(CFG, q, pose, goal, state)
        _finite_output(targets, state, info)
        if expect_hold:
            assert info.hold
        # a second step from the returned state stays finite too
        targets, state, info = step(CFG, np.nan_to_num(q), pose, goal, state)
        _finite_output(targets, state, info)


def test_zero_quaternion_is_refused_by_the_pose_constructor():
    with pytest.raises(ValueError):
        Pose.of([0, 0, 0], [0, 0, 0, 0])


@pytest.mark.filterwarnings("error")
def test_non_finite_inputs_hold_the_previous_command():
    q = nominal_joints()
    pose = Pose.of([0, 0, 0], [1, 0, 0, 0])
    goal = Pose.of([0.01, 0, 0], [1, 0, 0, 0])
    _, state, _ = step(CFG, q, pose, goal, init_state())
    previous = state.targets.copy()
    for joints, p in ((np.full(12, np.nan), pose), (q, Pose((0, 0, np.inf), (1, 0, 0, 0))),
                      (q, Pose((0, 0, 0), (np.nan, 0, 0, 0)))):
        targets, new_state, info = step(CFG, joints, p, goal, state)
        assert info.hold and info.reason == "non-finite input"
        np.testing.assert_array_equal(targets, previous)
        assert new_state.steps == state.steps + 1  # time still passes
    # absurd but finite readings: huge joints are taken at their limits, a far pose holds
    targets, _, info = step(CFG, np.full(12, 1e308), pose, goal, state)
    assert np.all(np.isfinite(targets)) and not info.hold
    targets, _, info = step(CFG, q, Pose((0, 0, 1e308), (1, 0, 0, 0)), goal, state)
    assert info.hold
    np.testing.assert_array_equal(targets, previous)
    # with no previous command and NaN joints: finite, inside the limits
    targets, _, info = step(CFG, np.full(12, np.nan), pose, goal, init_state())
    assert info.hold and np.all(np.isfinite(targets))


def test_non_finite_inputs_still_time_out():
    from dataclasses import replace

    cfg = replace(CFG, max_steps=3)
    goal = Pose.of([0.01, 0, 0], [1, 0, 0, 0])
    state = init_state()
    for _ in range(4):
        _, state, info = step(cfg, np.full(12, np.nan), Pose.identity(), goal, state)
    assert info.termination is Termination.TIMEOUT


def test_building_blocks_with_coincident_and_zero_inputs():
    kin = forward_kinematics(nominal_joints())
    # object centre on a roller centre: the normal falls back to the pivot axis
    n_c, p_c = contact_geometry(kin, kin.roller_centre[0], hand.ROLLER_RADIUS_M)
    assert np.all(np.isfinite(n_c)) and np.allclose(np.linalg.norm(n_c, axis=1), 1.0)
    np.testing.assert_allclose(n_c[0], kin.pivot_axis[0])
    zero = np.zeros((4, 3))
    u_b = base_direction(kin, p_c)
    u_r = rolling_direction(u_b, zero, n_c, CFG)
    alpha, beta = project(zero, u_b, u_r, CFG.projection_min_det)
    d_psi, r_eff = roller_increment(kin.roller_axis, p_c, kin.roller_centre, zero, CFG.min_roller_radius_m)
    d_base = base_increment(kin, p_c, alpha, CFG.min_base_lever_m)
    for a in (u_b, u_r, alpha, beta, d_psi, r_eff, d_base):
        assert np.all(np.isfinite(a))
    assert np.all(d_psi == 0) and np.all(d_base == 0)
    # contact point on the base axis (zero lever): bounded base increment
    on_axis = np.array([f.base_pos_m for f in hand.FINGERS], dtype=float)
    d_base = base_increment(kin, on_axis, np.full(4, 1e-4), CFG.min_base_lever_m)
    assert np.all(np.isfinite(d_base))
    # goal == current: no motion
    pose = Pose.of([0.001, 0.002, 0.003], [0.9, 0.1, 0.2, 0.3])
    dp, dtheta, e_p, e_q = desired_object_motion(CFG, pose, pose)
    assert e_p == 0 and e_q == pytest.approx(0, abs=1e-7)
    assert np.all(dp == 0) and np.allclose(dtheta, 0, atol=1e-9)
    assert np.all(contact_velocities(dp, dtheta, np.zeros(3), p_c) == pytest.approx(0, abs=1e-12))


def test_coincident_roller_centres_do_not_break_a_step(monkeypatch):
    # an impossible measurement (all four rollers at one point) via patched kinematics
    from dataclasses import replace

    import rg_controller.core.controller as ctl

    real = ctl.forward_kinematics
    monkeypatch.setattr(ctl, "forward_kinematics", lambda q: replace(real(q), roller_centre=np.zeros((4, 3))))
    for prior in ([0.0, 0.0, 0.0], [0.01, 0.0, 0.0]):
        targets, state, info = step(CFG, nominal_joints(), Pose.of(prior, [1, 0, 0, 0]),
                                    Pose.of([0.02, 0, 0], [0.9, 0.3, 0, 0]), init_state())
        _finite_output(targets, state, info)
        assert info.sphere.status.value == "degenerate"


@pytest.mark.filterwarnings("error")
def test_shape_contacts_never_give_nan():
    """The shape model with degenerate contacts: roller centres inside the object, at a part's
    centre, on its surface, far away; sharp and rounded parts; zero errors."""
    from rg_common.contact_geometry import BoxShape

    from rg_controller.core import forward_kinematics as fk

    shapes = [BoxShape.of([[0, 0, 0]], [[0.034, 0.034, 0.034]], [0.008]),
              BoxShape.of([[0, 0, -0.03], [0.03, 0, 0]], [[0.034, 0.034, 0.004], [0.004, 0.034, 0.03]]),
              BoxShape.of([[0, 0, 0]], [[0.0, 0.0, 0.0]])]  # a point
    rng = np.random.default_rng(51)
    cfg = ControllerConfig()
    assert cfg.contact_model == "shape" and cfg.contact_ik
    for k in range(150):
        q = nominal_joints() if k % 2 else random_joints(rng)
        centres = fk(q).roller_centre
        if k % 5 == 0:
            pos = centres[k % 4]  # the object's origin at a roller centre
        else:
            pos = rng.uniform(-0.03, 0.03, 3)
        pose = Pose.of(pos, random_quat(rng))
        goal = pose if k % 4 == 0 else Pose.of(pos + rng.uniform(-0.01, 0.01, 3), random_quat(rng))
        state = init_state()
        for _ in range(3):
            targets, state, info = step(cfg, q, pose, goal, state, shape=shapes[k % 3])
            _finite_output(targets, state, info)
            assert not info.hold or info.termination.done


@pytest.mark.filterwarnings("error")
@pytest.mark.parametrize("overrides", [{}, {"ik_reaim_stall_steps": 0}, {"ik_twist_weight_m": 0.0}])
def test_rollers_exactly_at_box_corners_edges_and_inside(overrides):
    """Roller centres exactly at a sharp box's corner, on an edge, at its centre and exactly
    one roller radius off a corner along the diagonal (the closest point is the corner itself,
    its normal the diagonal); the goal equal to the pose (zero-size motion) or a pure turn or
    shift; several steps each (re-aim and squeeze state carried)."""
    from rg_common.contact_geometry import BoxShape

    from rg_controller.core import forward_kinematics as fk

    cfg = ControllerConfig(**overrides)
    q = nominal_joints()
    centres = fk(q).roller_centre
    h = 0.02
    shape = BoxShape.of([[0, 0, 0]], [[h, h, h]])
    corner = np.array([h, h, h])
    diag = corner / np.linalg.norm(corner)
    placements = [corner, np.array([h, h, 0.0]), np.zeros(3), corner + hand.ROLLER_RADIUS_M * diag,
                  np.array([h, 0.0, 0.0]), np.array([h + hand.ROLLER_RADIUS_M, 0.0, 0.0])]
    for i, p_obj in enumerate(placements):
        for finger in (i % 3, 3):  # a revolute finger and the palm
            pose = Pose.of(centres[finger] - p_obj, (1.0, 0.0, 0.0, 0.0))  # that roller's centre at p_obj
            for goal in (pose, Pose.of(pose.position, (math.cos(0.1), math.sin(0.1), 0.0, 0.0)),
                         Pose.of(pose.position + [0.0, 0.0, 0.006], pose.quat)):
                state = init_state(q)
                for _ in range(2):
                    targets, state, info = step(cfg, q, pose, goal, state, shape=shape)
                    _finite_output(targets, state, info)
