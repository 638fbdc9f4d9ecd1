"""Aim (pivot choice) and roll (roller and base increments) checked by finite differences."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from rg_common import hand
from rg_controller.core import (
    ControllerConfig,
    aim_pivot,
    base_direction,
    base_increment,
    contact_geometry,
    forward_kinematics,
    nearest_equivalent_angle,
    roller_axes,
    roller_increment,
)

from ._support import idx, material_displacement, nominal_joints, random_joints, random_unit, rodrigues

CFG = ControllerConfig()
R = hand.ROLLER_RADIUS_M
HALF_PI = 0.5 * math.pi
PIVOTS = [idx(f.name, "pivot") for f in hand.FINGERS]
BASES = [idx(f.name, "base") for f in hand.FINGERS]


@settings(max_examples=300, deadline=None)
@given(
    angle=st.floats(-10.0, 10.0, allow_nan=False),
    current=st.floats(-math.pi, math.pi, allow_nan=False),
)
def test_nearest_equivalent_never_more_than_a_quarter_turn_away(angle, current):
    chosen = float(nearest_equivalent_angle(np.array(angle), np.array(current)))
    assert abs(chosen - current) <= HALF_PI + 1e-9
    k = (chosen - angle) / math.pi
    assert abs(k - round(k)) < 1e-9  # same axis line (a or -a)


def _grasp(rng, jitter=True, speed_m=1e-4):
    """Random near-grasp configuration, object centre near the hand centre, tangent v_r."""
    q = nominal_joints()
    if jitter:
        q[BASES] += rng.uniform(-0.03, 0.03, 4) * np.array([1, 1, 1, 0.1])
    q[PIVOTS] = rng.uniform(-math.pi, math.pi, 4)
    kin = forward_kinematics(q)
    centre = rng.normal(scale=0.005, size=3)
    n_c, p_c = contact_geometry(kin, centre, R)
    t = np.cross(n_c, random_unit(rng, 4))
    v_r = speed_m * t / np.linalg.norm(t, axis=1, keepdims=True)
    return q, kin, n_c, p_c, v_r


def test_pivot_choice_stays_within_a_quarter_turn_and_aims_at_v_r():
    rng = np.random.default_rng(30)
    for _ in range(300):
        q, kin, _, _, v_r = _grasp(rng)
        goal, aimed = aim_pivot(kin, v_r, CFG)
        assert np.all(aimed)
        assert np.all(np.abs(goal - q[PIVOTS]) <= HALF_PI + 1e-9)
        axis = roller_axes(kin.base, goal)
        wanted = np.cross(kin.pivot_axis, v_r)
        wanted /= np.linalg.norm(wanted, axis=1, keepdims=True)
        np.testing.assert_allclose(np.abs(np.einsum("ij,ij->i", axis, wanted)), 1.0, atol=1e-9)


def test_pivot_holds_without_a_rolling_velocity():
    rng = np.random.default_rng(31)
    q, kin, _, _, _ = _grasp(rng)
    goal, aimed = aim_pivot(kin, np.zeros((4, 3)), CFG)
    assert not np.any(aimed)
    np.testing.assert_allclose(goal, q[PIVOTS])


def _spin(points, centre, axis, angle):
    return np.array([c + rodrigues(a, float(t)) @ (p - c) for p, c, a, t in zip(points, centre, axis, angle)])


def test_roller_increment_moves_the_contact_along_v_r():
    rng = np.random.default_rng(32)
    for _ in range(200):
        _, kin, _, p_c, v_r = _grasp(rng, speed_m=1e-6)
        goal, _ = aim_pivot(kin, v_r, CFG)
        axis = roller_axes(kin.base, goal)
        d_psi, r_eff = roller_increment(axis, p_c, kin.roller_centre, v_r, CFG.min_roller_radius_m)
        moved = _spin(p_c, kin.roller_centre, axis, d_psi) - p_c
        # aligned axis: the contact moves by v_r to first order (|v_r| = 1 um, r ~ 21 mm)
        np.testing.assert_allclose(moved, v_r, atol=1e-3 * 1e-6)
        np.testing.assert_allclose(np.abs(r_eff), np.linalg.norm(np.cross(axis, p_c - kin.roller_centre), axis=1))
        # the other equivalent pivot (a -> -a) flips the increment's sign, same displacement
        axis_flip = roller_axes(kin.base, goal + math.pi)
        d_flip, _ = roller_increment(axis_flip, p_c, kin.roller_centre, v_r, CFG.min_roller_radius_m)
        np.testing.assert_allclose(d_flip, -d_psi, atol=1e-12)
        np.testing.assert_allclose(_spin(p_c, kin.roller_centre, axis_flip, d_flip) - p_c, moved, atol=1e-12)


def test_misaligned_roller_still_moves_the_contact_forward():
    rng = np.random.default_rng(33)
    for _ in range(200):
        _, kin, _, p_c, v_r = _grasp(rng)
        d_psi, _ = roller_increment(kin.roller_axis, p_c, kin.roller_centre, v_r, CFG.min_roller_radius_m)
        moved = _spin(p_c, kin.roller_centre, kin.roller_axis, d_psi) - p_c
        assert np.all(np.einsum("ij,ij->i", moved, v_r) >= -1e-15)
        assert np.all(np.linalg.norm(moved, axis=1) <= np.linalg.norm(v_r, axis=1) * (1 + 1e-3))


def test_roller_increment_is_bounded_when_the_contact_nears_the_axis():
    kin = forward_kinematics(nominal_joints())
    axis = kin.roller_axis
    p_c = kin.roller_centre + R * axis  # contact on the roller axis: r_eff = 0
    v_r = 1e-4 * np.cross(axis, kin.pivot_axis)
    d_psi, r_eff = roller_increment(axis, p_c, kin.roller_centre, v_r, CFG.min_roller_radius_m)
    assert np.all(np.isfinite(d_psi)) and np.all(np.abs(r_eff) < 1e-12)
    assert np.all(np.abs(d_psi) <= 1e-4 / CFG.min_roller_radius_m)


def test_base_increment_produces_the_projected_contact_displacement():
    rng = np.random.default_rng(34)
    for _ in range(200):
        q = random_joints(rng)
        q[BASES] *= 0.9
        kin = forward_kinematics(q)
        centre = rng.normal(scale=0.01, size=3)
        _, p_c = contact_geometry(kin, centre, R)
        u_b = base_direction(kin, p_c)
        alpha = rng.uniform(-1e-5, 1e-5, 4)
        d_base = base_increment(kin, p_c, alpha, CFG.min_base_lever_m)
        q1 = q.copy()
        q1[BASES] += d_base
        moved = material_displacement(q, q1, p_c)  # finite difference of the kinematics
        np.testing.assert_allclose(moved, alpha[:, None] * u_b, atol=1e-3 * 1e-5)


def test_torsion_row_matches_the_finger_spin_about_the_normal_to_the_object_s():
    """With ``ik_twist_weight_m`` the IK's increments also make each finger's angular velocity
    about its contact normal, (z1.n, z2.n, a.n) . (base, pivot, roller), closer to the object's
    dtheta.n (also when no twist is asked for: a pivot preference then twists the object less),
    and with the weight 0 the solution is the plain damped IK."""
    from dataclasses import replace

    from rg_controller.core import ControllerConfig
    from rg_controller.core.aim_roll import contact_ik
    from rg_controller.core.kinematics import IS_PALM
    from rg_controller.core.vec import dot

    rng = np.random.default_rng(13)
    kin = forward_kinematics(nominal_joints())
    n = -kin.pivot_axis + 0.3 * rng.normal(size=(4, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    p_c = kin.roller_centre - hand.ROLLER_RADIUS_M * n
    v_c = 1e-4 * rng.normal(size=(4, 3))
    pref = np.full(4, 0.02)
    dtheta = np.array([0.0, 0.0, 0.003])
    off = ControllerConfig(ik_twist_weight_m=0.0)
    on = replace(off, ik_twist_weight_m=0.005)

    def spin_error(cfg, twist):
        b, p, r = contact_ik(kin, p_c, v_c, pref, cfg, None, -n, twist)
        spin = np.where(IS_PALM, 0.0, dot(kin.base_axis, -n)) * b + dot(kin.pivot_axis, -n) * p + dot(kin.roller_axis, -n) * r
        return np.abs(spin - dot(np.broadcast_to(twist, n.shape), -n)), p

    e_off, _ = spin_error(off, dtheta)
    e_on, _ = spin_error(on, dtheta)
    assert np.all(e_on <= e_off + 1e-12) and np.sum(e_on) < 0.8 * np.sum(e_off)
    still_off, _ = spin_error(off, np.zeros(3))
    still_on, _ = spin_error(on, np.zeros(3))  # no twist asked: the pivot's twist is held down
    assert np.sum(still_on) < 0.8 * np.sum(still_off)
    plain = contact_ik(kin, p_c, v_c, pref, off)
    assert np.allclose(plain, contact_ik(kin, p_c, v_c, pref, off, None, -n, dtheta))


def test_the_far_pivot_re_aim_waits_for_a_stall_near_the_goal():
    """Near the goal (progress metric below ``ik_reaim_stall_below``), before
    ``ik_reaim_stall_steps`` steps without progress, the step is the one without the re-aim
    (``ik_reaim_rad = 0``); with the gate at 0 it re-aims from the first step; far from the goal
    it re-aims from the first step whatever the gate."""
    from rg_common.contact_geometry import BoxShape
    from rg_common.geometry import Pose, quat_from_axis_angle

    from rg_controller.core import ControllerConfig, init_state, step
    from rg_controller.core.termination import progress_metric
    from rg_common.geometry import pose_errors

    q = nominal_joints()
    shape = BoxShape.of([[0, 0, 0]], [[0.03, 0.03, 0.03]], [0.004])
    pose = Pose.identity()
    gated = ControllerConfig(ik_reaim_stall_steps=50)

    def run(goal):
        outs = {}
        for name, cfg in {"gated": gated, "off": ControllerConfig(ik_reaim_rad=0.0),
                          "always": ControllerConfig(ik_reaim_stall_steps=0)}.items():
            state = init_state(q)
            for _ in range(3):
                targets, state, info = step(cfg, q, pose, goal, state, shape=shape)
            outs[name] = targets
        return outs, info

    near = Pose.of([0.0, 0.005, 0.0], quat_from_axis_angle([1.0, 0.0, 0.0], 0.15))
    far = Pose.of([0.0, 0.01, 0.0], quat_from_axis_angle([1.0, 0.0, 0.0], 0.6))
    assert progress_metric(gated, *pose_errors(near, pose)) < gated.ik_reaim_stall_below
    assert progress_metric(gated, *pose_errors(far, pose)) > gated.ik_reaim_stall_below
    outs, info = run(near)
    assert np.abs(info.pivot_goal - forward_kinematics(q).pivot).max() > gated.ik_reaim_rad  # a far pivot
    assert np.allclose(outs["gated"], outs["off"])
    assert not np.allclose(outs["always"], outs["off"])
    outs, info = run(far)
    assert np.abs(info.pivot_goal - forward_kinematics(q).pivot).max() > gated.ik_reaim_rad
    assert np.allclose(outs["gated"], outs["always"]) and not np.allclose(outs["gated"], outs["off"])
