"""Forward kinematics of the core against the hand specification (rg_common.hand)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rg_common import hand
from rg_controller.core import base_motion, forward_kinematics
from rg_controller.core.kinematics import split_joints

from ._support import idx, material_displacement, random_joints


def test_joint_layout_follows_the_spec_names():
    q = np.arange(hand.N_JOINTS, dtype=float)
    base, pivot, roller = split_joints(q)
    for i, f in enumerate(hand.FINGERS):
        assert base[i] == q[idx(f.name, "base")]
        assert pivot[i] == q[idx(f.name, "pivot")]
        assert roller[i] == q[idx(f.name, "roller")]


def test_fk_agrees_with_hand_spec():
    rng = np.random.default_rng(1)
    for _ in range(50):
        q = random_joints(rng)
        kin = forward_kinematics(q)
        for i, f in enumerate(hand.FINGERS):
            b, p = q[idx(f.name, "base")], q[idx(f.name, "pivot")]
            centre, z2, d = hand.finger_frames(f, b)
            np.testing.assert_allclose(kin.roller_centre[i], centre, atol=1e-15)
            np.testing.assert_allclose(kin.pivot_axis[i], z2, atol=1e-15)
            np.testing.assert_allclose(kin.direction[i], d, atol=1e-15)
            np.testing.assert_allclose(kin.base_axis[i], f.base_axis, atol=1e-15)
            np.testing.assert_allclose(kin.roller_axis[i], hand.roller_axis(f, b, p), atol=1e-15)


def test_fk_closed_forms():
    rng = np.random.default_rng(2)
    for _ in range(50):
        q = random_joints(rng)
        kin = forward_kinematics(q)
        for i, f in enumerate(hand.FINGERS):
            b = q[idx(f.name, "base")]
            if f.is_palm:
                np.testing.assert_allclose(kin.roller_centre[i], [0, 0, hand.PALM_ROLLER_Z_AT_ZERO_M + b], atol=1e-15)
                np.testing.assert_allclose(kin.pivot_axis[i], [0, 0, 1])
                np.testing.assert_allclose(kin.pivot_zero_axis[i], [1, 0, 0], atol=1e-15)
            else:
                n, z = np.asarray(f.inward_normal), np.array([0.0, 0.0, 1.0])
                assert np.linalg.norm(kin.roller_centre[i] - f.base_pos_m) == pytest.approx(hand.FINGER_LENGTH_M)
                np.testing.assert_allclose(kin.base_axis[i], np.cross(n, z), atol=1e-15)
                np.testing.assert_allclose(kin.pivot_axis[i], n * math.cos(b) + z * math.sin(b), atol=1e-15)
                np.testing.assert_allclose(kin.pivot_zero_axis[i], kin.base_axis[i], atol=1e-15)
            # roller axis perpendicular to the pivot axis; quarter axis = z2 x zero axis
            assert kin.roller_axis[i] @ kin.pivot_axis[i] == pytest.approx(0.0, abs=1e-12)
            np.testing.assert_allclose(
                kin.pivot_quarter_axis[i], np.cross(kin.pivot_axis[i], kin.pivot_zero_axis[i]), atol=1e-12
            )


def test_base_motion_is_the_finite_difference_of_the_kinematics():
    rng = np.random.default_rng(3)
    h = 1e-7
    for _ in range(30):
        q = random_joints(rng)
        q[[idx(f.name, "base") for f in hand.FINGERS]] *= 0.9  # stay inside the limits after +h
        kin = forward_kinematics(q)
        points = kin.roller_centre + 0.03 * rng.normal(size=(4, 3))
        q1 = q.copy()
        q1[[idx(f.name, "base") for f in hand.FINGERS]] += h
        fd = material_displacement(q, q1, points) / h
        np.testing.assert_allclose(base_motion(kin, points), fd, atol=1e-6)
