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
