"""Point-cloud helpers of the classifier that need no torch (shared by ``model.LearnedScorer``
and ``onnx_scorer.OnnxScorer``): farthest-point sampling to the model's point count and the
default cloud of a known object by name."""

from __future__ import annotations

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
