"""Vectorised quaternion helpers agree with the scalar ones in rg_common.geometry."""

from __future__ import annotations

import numpy as np
from rg_common.geometry import (
    quat_from_axis_angle,
    quat_mul,
    quat_to_matrix,
    quat_to_rotvec,
    random_quat,
)
from rg_common.quat import (
    canonical,
    quat_from_axis_angle_many,
    quat_mul_many,
    quat_to_matrix_many,
    quat_to_rotvec_many,
    random_quat_many,
)


def test_against_scalar_versions():
    rng = np.random.default_rng(0)
    a = np.stack([random_quat(rng) for _ in range(20)])
    b = np.stack([random_quat(rng) for _ in range(20)])
    assert np.allclose(quat_mul_many(a, b), [quat_mul(x, y) for x, y in zip(a, b)])
    assert np.allclose(quat_to_matrix_many(a), [quat_to_matrix(x) for x in a])
    assert np.allclose(quat_to_rotvec_many(a), [quat_to_rotvec(x) for x in a])
    axes = rng.normal(size=(20, 3))
    ang = rng.uniform(0, np.pi, 20)
    assert np.allclose(quat_from_axis_angle_many(axes, ang), [quat_from_axis_angle(x, t) for x, t in zip(axes, ang)])
    tiny = np.array([[1.0, 1e-14, 0.0, 0.0]])
    assert np.allclose(quat_to_rotvec_many(tiny), [[2e-14, 0, 0]])


def test_canonical_and_uniform():
    rng = np.random.default_rng(1)
    q = random_quat_many(rng, 4000)
    assert np.allclose(np.linalg.norm(q, axis=1), 1.0) and np.all(q[:, 0] >= 0)
    assert np.allclose(canonical(-q), q)
    # uniform on SO(3): |w| = cos(theta / 2) has E[w^2] = 1/2 ... each component squared averages 1/4
    assert np.allclose(np.mean(q**2, axis=0), 0.25, atol=0.02)
    assert np.allclose(canonical(np.array([[0.0, 0.0, -1.0, 0.0]])), [[0.0, 0.0, 1.0, 0.0]])
