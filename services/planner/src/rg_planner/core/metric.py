"""Batched SE(3) helpers for the planner: the eq. 1 metric, angles and slerp over many poses.

These are the vectorised forms of ``rg_common.geometry`` functions (``orientation_error``,
``quat_angle_between``, ``quat_slerp``); the planner evaluates them over thousands of tree nodes
per iteration, where a Python loop over the scalar versions would dominate planning time.
Tests check them against the scalar originals element by element.

Poses are arrays ``(..., 7)`` laid out ``[x, y, z, w, qx, qy, qz]`` (metres, unit quaternion wxyz),
the layout the ``Scorer`` protocol receives.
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
