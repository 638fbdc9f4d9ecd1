"""Hand specification against the facts sheet and its own conventions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rg_common import hand


def test_joint_names_and_order():
    assert hand.JOINT_NAMES == (
        "A_base", "A_pivot", "A_roller", "B_base", "B_pivot", "B_roller",
        "C_base", "C_pivot", "C_roller", "D_base", "D_pivot", "D_roller",
    )


def test_limits_from_facts_sheet():
    assert hand.joint("A_base").lower == pytest.approx(math.radians(-10))
    assert hand.joint("C_base").upper == pytest.approx(math.radians(15))
    assert (hand.joint("D_base").lower, hand.joint("D_base").upper) == (-0.02, 0.02)
    assert hand.joint("D_base").unit == "m"
    assert hand.joint("B_pivot").upper == pytest.approx(math.pi)
    assert math.isinf(hand.joint("A_roller").upper)


def test_fingers_are_120_degrees_apart_counter_clockwise():
    a, b, c = (np.asarray(f.base_pos_m)[:2] for f in hand.REVOLUTE_FINGERS)
    assert a[0] == 0.0 and a[1] == pytest.approx(hand.FINGER_BASE_RADIUS_M)  # A on +y
    for p, q in ((a, b), (b, c), (c, a)):
        ang = math.atan2(p[0] * q[1] - p[1] * q[0], p @ q)
        assert ang == pytest.approx(math.radians(120))  # counter-clockwise from +z
    for f in hand.REVOLUTE_FINGERS:
        n = np.asarray(f.inward_normal)
        np.testing.assert_allclose(n[:2], -np.asarray(f.base_pos_m)[:2] / hand.FINGER_BASE_RADIUS_M, atol=1e-12)
    np.testing.assert_allclose(hand.FINGERS[0].inward_normal, (0, -1, 0))


def test_world_heights_of_the_facts_sheet():
    # base at 0.085 and palm roller at 0.135 + h in the authors' world frame; object centre at 0.2
    assert hand.FINGER_BASE_Z_M + hand.WORLD_TO_GRASP_Z_M == pytest.approx(0.085)
    centre, _, _ = hand.finger_frames(hand.PALM, 0.01)
    assert centre[2] + hand.WORLD_TO_GRASP_Z_M == pytest.approx(0.145)


def test_finger_kinematics_closed_form():
    f = hand.FINGERS[0]
    centre, z2, d = hand.finger_frames(f, 0.0)
    np.testing.assert_allclose(centre, np.asarray(f.base_pos_m) + [0, 0, hand.FINGER_LENGTH_M])
    np.testing.assert_allclose(z2, f.inward_normal)  # pivot axis points at the hand axis
    for theta in np.linspace(*hand.BASE_LIMIT_RAD, 7):
        centre, z2, d = hand.finger_frames(f, theta)
        assert np.linalg.norm(centre - f.base_pos_m) == pytest.approx(hand.FINGER_LENGTH_M)
        assert z2 @ d == pytest.approx(0.0, abs=1e-12)
        assert z2 @ f.base_axis == pytest.approx(0.0, abs=1e-12)
        # positive base angle opens the finger: the roller centre moves away from the axis
        assert np.hypot(*centre[:2]) == pytest.approx(hand.FINGER_BASE_RADIUS_M + hand.FINGER_LENGTH_M * math.sin(theta))


def test_roller_axis_is_perpendicular_to_pivot_axis():
    rng = np.random.default_rng(0)
    for f in hand.FINGERS:
        for _ in range(20):
            b = rng.uniform(hand.joint(f"{f.name}_base").lower, hand.joint(f"{f.name}_base").upper)
            phi = rng.uniform(-math.pi, math.pi)
            a = hand.roller_axis(f, b, phi)
            _, z2, _ = hand.finger_frames(f, b)
            assert np.linalg.norm(a) == pytest.approx(1.0)
            assert a @ z2 == pytest.approx(0.0, abs=1e-12)


def test_workspace():
    assert hand.in_workspace([0.02, -0.02, 0.015])
    assert not hand.in_workspace([0.0, 0.0, 0.016])
