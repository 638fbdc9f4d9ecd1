"""The batched helpers agree with rg_common's scalar originals; eq. 1 as written."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rg_common import geometry as g
from rg_common.quat import orientation_error_many, quat_angle_many, slerp_many, weighted_distance


def _quats(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.array([g.random_quat(rng) for _ in range(n)])


def test_orientation_error_many_matches_eq5():
    a, b = _quats(200, 0), _quats(200, 1)
    b[::2] *= -1.0  # sign must not matter
    got = orientation_error_many(a, b)
    want = [g.orientation_error(x, y) for x, y in zip(a, b)]
    np.testing.assert_allclose(got, want, atol=1e-12)


def test_quat_angle_many_matches_scalar_and_small_angles():
    a, b = _quats(200, 2), _quats(200, 3)
    b[1::2] *= -1.0
    want = [g.quat_angle_between(x, y) for x, y in zip(a, b)]
    np.testing.assert_allclose(quat_angle_many(a, b), want, atol=1e-7)
    tiny = 1e-7
    q = g.quat_mul(g.quat_from_axis_angle([1, 2, 3], tiny), a[0])
    assert float(quat_angle_many(a[0], q)) == pytest.approx(tiny, rel=1e-6)


def test_slerp_many_matches_scalar():
    a, b = _quats(20, 4), _quats(20, 5)
    t = np.linspace(0.0, 1.0, 7)
    for x, y in zip(a, b):
        got = slerp_many(x, y, t)
        for ti, row in zip(t, got):
            want = g.quat_slerp(x, y, float(ti))
            assert g.quat_angle_between(row, want) < 1e-7
    same = slerp_many(a[0], -a[0], t)  # equal orientations: stays put
    assert all(g.quat_angle_between(row, a[0]) < 1e-9 for row in same)


def test_weighted_distance_is_eq1_with_facts_weights():
    p0, q0 = np.zeros(3), g.quat_identity()
    p1 = np.array([0.003, 0.004, 0.0])  # 5 mm
    q1 = g.quat_from_axis_angle([0, 0, 1], math.radians(30))
    rho = float(weighted_distance(p0, q0, p1, q1, 0.005, 0.05))
    assert rho == pytest.approx(0.005 / 0.005 + g.orientation_error(q0, q1) / 0.05)
