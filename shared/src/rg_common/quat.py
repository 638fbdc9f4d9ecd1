"""Batched quaternion and pose functions (numpy, ``[w, x, y, z]``): the many-at-once forms of
:mod:`rg_common.geometry`.

``rg_common.geometry`` holds the scalar forms and :class:`~rg_common.geometry.Pose`; this module
holds the same operations over arrays (``quat_mul``, ``quat_to_matrix``, ``random_quat``,
``quat_from_axis_angle``, ``quat_to_rotvec``, the paper's eq. 5 orientation error, angles, slerp)
plus the paper's eq. 1 pose distance, for the planner (thousands of tree nodes per iteration),
data generation and training. Tests check every batched function against its scalar original.

Pose arrays are ``(..., 7)``: ``[x, y, z, w, qx, qy, qz]`` (metres, unit quaternion wxyz), the
layout of the planner's ``Scorer`` protocol.
"""

from __future__ import annotations

import math

import numpy as np

SQRT2 = math.sqrt(2.0)
POSE_DIM = 7
POS = slice(0, 3)
QUAT = slice(3, 7)
_PARALLEL_DOT = 1.0 - 1e-12
"""Above this |dot| two quaternions are treated as equal orientations in slerp (lerp instead)."""


def orientation_error_many(q_a: np.ndarray, q_b: np.ndarray) -> np.ndarray:
    """Paper eq. 5, ``min(|q_a - q_b|, |q_a + q_b|) / sqrt(2)``, broadcast over leading axes."""
    q_a = np.asarray(q_a, dtype=float)
    q_b = np.asarray(q_b, dtype=float)
    minus = np.linalg.norm(q_a - q_b, axis=-1)
    plus = np.linalg.norm(q_a + q_b, axis=-1)
    return np.minimum(minus, plus) / SQRT2


def quat_angle_many(q_a: np.ndarray, q_b: np.ndarray) -> np.ndarray:
    """Rotation angle in [0, pi] between orientations, broadcast over leading axes.

    Uses ``4 atan2(|q_a - s q_b|, |q_a + s q_b|)`` (s the sign of the dot product), which stays
    accurate for tiny angles where ``acos`` of the dot product does not.
    """
    q_a = np.asarray(q_a, dtype=float)
    q_b = np.asarray(q_b, dtype=float)
    s = np.where(np.sum(q_a * q_b, axis=-1) < 0.0, -1.0, 1.0)[..., None]
    return 4.0 * np.arctan2(np.linalg.norm(q_a - s * q_b, axis=-1), np.linalg.norm(q_a + s * q_b, axis=-1))


def weighted_distance(
    pos_a: np.ndarray, quat_a: np.ndarray, pos_b: np.ndarray, quat_b: np.ndarray,
    pos_scale_m: float, rot_scale: float,
) -> np.ndarray:
    """Paper eq. 1: ``rho = e_p / pos_scale_m + e_q / rot_scale`` (e_q of eq. 5), broadcast."""
    e_p = np.linalg.norm(np.asarray(pos_a, dtype=float) - np.asarray(pos_b, dtype=float), axis=-1)
    return e_p / pos_scale_m + orientation_error_many(quat_a, quat_b) / rot_scale


def slerp_many(q_a: np.ndarray, q_b: np.ndarray, fractions: np.ndarray) -> np.ndarray:
    """Shortest-arc slerp from one quaternion ``q_a`` to ``q_b`` at each fraction: ``(n, 4)``."""
    q_a = np.asarray(q_a, dtype=float)
    q_b = np.asarray(q_b, dtype=float)
    t = np.asarray(fractions, dtype=float)[:, None]
    d = float(np.dot(q_a, q_b))
    if d < 0.0:
        q_b, d = -q_b, -d
    if d > _PARALLEL_DOT:
        out = q_a + t * (q_b - q_a)
    else:
        theta = math.acos(d)
        out = (np.sin((1.0 - t) * theta) * q_a + np.sin(t * theta) * q_b) / math.sin(theta)
    return out / np.linalg.norm(out, axis=-1, keepdims=True)


_EPS = 1e-12


def quat_mul_many(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a * b`` broadcast over leading axes (apply b first, then a)."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    w1, x1, y1, z1 = np.moveaxis(a, -1, 0)
    w2, x2, y2, z2 = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ],
        axis=-1,
    )


def quat_conj_many(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def canonical(q: np.ndarray) -> np.ndarray:
    """Normalised, with the sign fixed (w > 0; where w == 0 the first non-zero component > 0).

    q and -q are the same rotation; a fixed sign makes equal rotations equal arrays."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    r = np.round(q, 12)
    first = np.argmax(r != 0.0, axis=-1)
    lead = np.take_along_axis(r, first[..., None], axis=-1)
    return np.where(lead < 0.0, -q, q)


def quat_to_matrix_many(q: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` of (not necessarily unit) quaternions ``(..., 4)``."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], axis=-1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], axis=-1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=-1),
        ],
        axis=-2,
    )


def quat_from_axis_angle_many(axes: np.ndarray, angles_rad: np.ndarray) -> np.ndarray:
    """Quaternions of rotations by ``angles_rad`` (…,) about unit ``axes`` (…, 3)."""
    axes = np.asarray(axes, dtype=float)
    h = 0.5 * np.asarray(angles_rad, dtype=float)[..., None]
    n = np.linalg.norm(axes, axis=-1, keepdims=True)
    u = axes / np.maximum(n, _EPS)
    return np.concatenate([np.cos(h), np.sin(h) * u], axis=-1)


def quat_to_rotvec_many(q: np.ndarray) -> np.ndarray:
    """Rotation vectors (axis * angle, angle in [0, pi]) of unit quaternions ``(..., 4)``."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    q = np.where(q[..., :1] < 0.0, -q, q)
    s = np.linalg.norm(q[..., 1:], axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, q[..., :1])
    scale = np.where(s < _EPS, 2.0, angle / np.maximum(s, _EPS))  # small-angle limit 2 * v
    return q[..., 1:] * scale


def random_unit_vectors(rng: np.random.Generator, n: int) -> np.ndarray:
    v = rng.normal(size=(n, 3))
    norm = np.linalg.norm(v, axis=1, keepdims=True)
    bad = norm[:, 0] < 1e-9
    v[bad] = (1.0, 0.0, 0.0)
    norm[bad] = 1.0
    return v / norm


def random_quat_many(rng: np.random.Generator, n: int) -> np.ndarray:
    """``n`` quaternions uniform on SO(3) (normalised 4-D Gaussians), w >= 0."""
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return np.where(q[:, :1] < 0.0, -q, q)
