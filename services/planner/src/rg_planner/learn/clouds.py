"""Point-cloud helpers of the classifier that need no torch (shared by ``model.LearnedScorer``
and ``onnx_scorer.OnnxScorer``): farthest-point sampling to the model's point count, the
default cloud of a known object by name, the cache of resampled clouds, and the check of the
pose pairs a scorer is asked about."""

from __future__ import annotations

import hashlib
from collections import OrderedDict
from collections.abc import Callable
from typing import Any, Generic, TypeVar

import numpy as np
from rg_common.object_geometry import sample_surface

CLOUD_CACHE_SIZE = 32
"""Resampled clouds a scorer keeps (by content)."""


def farthest_point_sample(points: np.ndarray, n: int, start: int | None = None) -> np.ndarray:
    """``n`` points by farthest-point sampling; ``start`` the first index (default: the point
    farthest from the centroid, so the result does not depend on the point order). With fewer
    than ``n`` points, all are kept and the rest repeat the FPS order from the beginning."""
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3 or pts.shape[0] < 1:
        raise ValueError(f"a point cloud must be (M, 3) with M >= 1, got {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise ValueError("point cloud holds non-finite values")
    m = pts.shape[0]
    k = min(n, m)
    if start is None:
        start = int(np.argmax(np.sum((pts - pts.mean(axis=0)) ** 2, axis=1)))
    idx = np.empty(k, dtype=np.int64)
    idx[0] = start
    d = np.sum((pts - pts[start]) ** 2, axis=1)
    for i in range(1, k):
        j = int(np.argmax(d))
        idx[i] = j
        d = np.minimum(d, np.sum((pts - pts[j]) ** 2, axis=1))
    if k < n:
        idx = np.resize(idx, n)
    return pts[idx]


def default_cloud_provider(name: str) -> np.ndarray:
    """Point cloud of a known object by name: the shared geometry's seeded surface sampler (the
    same surfaces the sim collides with)."""
    return sample_surface(name, 1024, 0)


T = TypeVar("T")


class ResampledClouds(Generic[T]):
    """A cloud (a known object's name or an ``(M, 3)`` array) resampled to ``n_points`` by
    farthest-point sampling, converted by ``convert`` (e.g. to a tensor on the scorer's device),
    and kept by content: the last :data:`CLOUD_CACHE_SIZE` clouds, least recently used dropped."""

    def __init__(self, n_points: int, convert: Callable[[np.ndarray], T],
                 cloud_provider: Callable[[str], np.ndarray] = default_cloud_provider) -> None:
        self.n_points = n_points
        self.convert = convert
        self.cloud_provider = cloud_provider
        self._cache: OrderedDict[tuple, T] = OrderedDict()

    @staticmethod
    def key(cloud: Any) -> tuple:
        if isinstance(cloud, str):
            return ("name", cloud)
        arr = np.ascontiguousarray(np.asarray(cloud, dtype=float))
        return ("array", arr.shape, hashlib.sha1(arr.tobytes()).hexdigest())

    def get(self, cloud: Any) -> T:
        key = self.key(cloud)
        hit = self._cache.get(key)
        if hit is not None:
            self._cache.move_to_end(key)
            return hit
        pts = self.cloud_provider(cloud) if isinstance(cloud, str) else np.asarray(cloud, dtype=float)
        value = self.convert(farthest_point_sample(pts, self.n_points))
        self._cache[key] = value
        while len(self._cache) > CLOUD_CACHE_SIZE:
            self._cache.popitem(last=False)
        return value

    def __len__(self) -> int:
        return len(self._cache)


def checked_pairs(starts: Any, goals: Any) -> tuple[np.ndarray, np.ndarray]:
    """``starts`` and ``goals`` as contiguous float64 ``(N, 7)`` arrays; ValueError when their
    shapes differ or a value is not finite."""
    starts = np.ascontiguousarray(starts, dtype=float)
    goals = np.ascontiguousarray(goals, dtype=float)
    if starts.ndim != 2 or starts.shape[1] != 7 or starts.shape != goals.shape:
        raise ValueError(f"starts and goals must both be (N, 7), got {starts.shape} and {goals.shape}")
    if not (np.all(np.isfinite(starts)) and np.all(np.isfinite(goals))):
        raise ValueError("poses must be finite")
    return starts, goals
