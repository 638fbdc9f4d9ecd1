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


def test_torch_rotation_matrices_closed_forms():
    """The network's quaternion-to-matrix map (an outer product times a fixed 16 x 9 matrix):
    a quarter turn about z maps x to y, the matrices are rotations, unnormalised and negated
    quaternions give the same matrix, and it matches the numpy version."""
    import math

    import torch
    from rg_planner.learn.model import quat_to_matrix_torch

    c, s = math.cos(math.pi / 4), math.sin(math.pi / 4)
    rz = quat_to_matrix_torch(torch.tensor([[c, 0.0, 0.0, s]], dtype=torch.float64))[0]
    assert torch.allclose(rz @ torch.tensor([1.0, 0.0, 0.0], dtype=torch.float64), torch.tensor([0.0, 1.0, 0.0], dtype=torch.float64))
    rng = np.random.default_rng(1)
    q = np.stack([random_quat(rng) for _ in range(50)])
    r = quat_to_matrix_torch(torch.as_tensor(3.0 * q)).numpy()  # normalised inside
    assert np.allclose(r, [quat_to_matrix(x) for x in q], atol=1e-12)
    assert np.allclose(quat_to_matrix_torch(torch.as_tensor(-q)).numpy(), r, atol=1e-12)
    assert np.allclose(np.einsum("bij,bkj->bik", r, r), np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(r), 1.0)
    batched = quat_to_matrix_torch(torch.as_tensor(q.reshape(5, 10, 4), dtype=torch.float32))
    assert batched.shape == (5, 10, 3, 3) and batched.dtype == torch.float32
