"""Quaternion and SE(3) helpers against closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rg_common import geometry as g


def test_orientation_error_matches_closed_form():
    """Paper eq. 5 equals sqrt(2) sin(theta / 4) for a rotation by theta."""
    rng = np.random.default_rng(0)
    for _ in range(500):
        q0 = g.random_quat(rng)
        theta = rng.uniform(0.0, math.pi)
        dq = g.quat_from_axis_angle(rng.normal(size=3), theta)
        q1 = g.quat_mul(q0, dq)
        assert g.orientation_error(q1, q0) == pytest.approx(math.sqrt(2) * math.sin(theta / 4), abs=1e-9)
        # sign of a quaternion does not matter
        assert g.orientation_error(-q1, q0) == pytest.approx(g.orientation_error(q1, q0), abs=1e-12)


def test_orientation_error_threshold_is_about_8_degrees():
    # facts sheet: e = 0.05 is about 8.1 degrees
    theta = 4 * math.asin(0.05 / math.sqrt(2))
    assert math.degrees(theta) == pytest.approx(8.1, abs=0.05)


def test_matrix_round_trip_and_rotation():
    rng = np.random.default_rng(1)
    for _ in range(200):
        q = g.random_quat(rng)
        r = g.quat_to_matrix(q)
        np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(r) == pytest.approx(1.0)
        np.testing.assert_allclose(g.quat_from_matrix(r), q if q[0] >= 0 else -q, atol=1e-9)
    # 90 degrees about z takes x to y
    q = g.quat_from_axis_angle([0, 0, 1], math.pi / 2)
    np.testing.assert_allclose(g.quat_rotate(q, [1, 0, 0]), [0, 1, 0], atol=1e-12)


def test_rotvec_round_trip():
    rng = np.random.default_rng(2)
    for _ in range(200):
        rv = rng.normal(size=3)
        rv *= rng.uniform(0, math.pi - 1e-3) / np.linalg.norm(rv)
        np.testing.assert_allclose(g.quat_to_rotvec(g.quat_from_rotvec(rv)), rv, atol=1e-9)
    np.testing.assert_allclose(g.quat_to_rotvec([1, 0, 0, 0]), 0.0)


def test_hamilton_product_composes_rotations():
    a = g.quat_from_axis_angle([1, 0, 0], 0.3)
    b = g.quat_from_axis_angle([0, 1, 0], -0.7)
    np.testing.assert_allclose(g.quat_to_matrix(g.quat_mul(a, b)), g.quat_to_matrix(a) @ g.quat_to_matrix(b), atol=1e-12)


def test_pose_compose_inverse_and_points():
    rng = np.random.default_rng(3)
    p = g.Pose.of(rng.normal(size=3) * 0.01, g.random_quat(rng))
    ident = p.compose(p.inverse())
    np.testing.assert_allclose(ident.position, 0.0, atol=1e-12)
    assert g.orientation_error(ident.quat, [1, 0, 0, 0]) < 1e-9
    pts = rng.normal(size=(10, 3))
    np.testing.assert_allclose(p.transform_points(pts), (p.matrix() @ np.c_[pts, np.ones(10)].T).T[:, :3], atol=1e-12)


def test_slerp_ends_and_midpoint():
    a = g.quat_identity()
    b = g.quat_from_axis_angle([0, 0, 1], 1.0)
    np.testing.assert_allclose(g.quat_slerp(a, b, 0.0), a, atol=1e-12)
    np.testing.assert_allclose(g.quat_slerp(a, b, 1.0), b, atol=1e-12)
    assert g.quat_angle_between(a, g.quat_slerp(a, b, 0.5)) == pytest.approx(0.5)


def test_zero_quaternion_refused():
    with pytest.raises(ValueError):
        g.quat_normalize([0, 0, 0, 0])
    with pytest.raises(ValueError):
        g.Pose.of([0, 0, 0], [0, 0, 0, 0])


def test_rerun_conversion_is_xyzw():
    np.testing.assert_array_equal(g.wxyz_to_xyzw([1, 2, 3, 4]), [2, 3, 4, 1])


def test_hand_time_extrapolates_the_newest_state_stamp_by_its_age():
    from types import SimpleNamespace

    from rg_common.clock import hand_time
    from rg_common.latest import Latest

    now = [100.0]
    latest = Latest(clock=lambda: now[0])
    assert hand_time(latest, fallback=lambda: 5.0) == 5.0  # no state yet: the fallback (wall) clock
    latest.put(SimpleNamespace(stamp_s=1_700_000_000.0))  # the hand's clock, far from the monotonic one
    now[0] += 0.004
    assert hand_time(latest) == pytest.approx(1_700_000_000.004, abs=1e-6)
