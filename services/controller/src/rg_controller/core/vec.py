"""Guarded vector helpers (vectorised over leading axes): nothing here returns NaN."""

from __future__ import annotations

import numpy as np

EPS = 1e-12


def norm(v: np.ndarray) -> np.ndarray:
    return np.linalg.norm(v, axis=-1)


def safe_normalize(v: np.ndarray, fallback: np.ndarray | None = None, eps: float = EPS) -> tuple[np.ndarray, np.ndarray]:
    """(unit vectors, norms). Rows shorter than ``eps`` become ``fallback`` (or zero)."""
    v = np.asarray(v, dtype=float)
    n = norm(v)
    ok = n > eps
    out = np.where(ok[..., None], v / np.where(ok, n, 1.0)[..., None], 0.0)
    if fallback is not None:
        out = np.where(ok[..., None], out, np.broadcast_to(fallback, v.shape))
    return out, n


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product over the last axis (broadcasting); np.cross's axis handling costs ~10x
    more on the (4, 3) arrays of this core."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("...i,...i->...", a, b)


def regularised_ratio(num: np.ndarray, den_sq: np.ndarray, min_den: float) -> np.ndarray:
    """num / den_sq with den_sq floored at min_den^2: the least-squares ratio ``w.v / |w|^2``
    that stays bounded (by |v| / min_den) as |w| -> 0."""
    return num / np.maximum(den_sq, min_den * min_den)
