"""Object-centre estimate: the sphere through the four roller centres, with fallbacks.

1. EXACT: solve |p_i - c|^2 = R^2 for (c, R), linear in (c, R^2 - |c|^2), in centred and
   scaled coordinates; accepted when the 4x4 system's condition number is below
   ``max_condition`` and the radius is below ``max_radius_m``.
2. COPLANAR: the points (nearly) span only a plane, where the sphere family is the line
   through the least-squares circumcentre along the plane normal. We take the point of that
   line nearest the prior (the tracker's object position) or, without a prior, the
   circumcentre itself (the smallest sphere).
3. DEGENERATE: collinear or coincident points; the centre is the prior if finite, else the
   mean of the points, and the radius the mean distance of the points from it.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np

from .vec import EPS


class SphereFitStatus(str, Enum):
    EXACT = "exact"
    COPLANAR = "coplanar"
    DEGENERATE = "degenerate"


@dataclass(frozen=True, eq=False)
class SphereFit:
    centre: np.ndarray
    radius_m: float
    status: SphereFitStatus


def _lstsq_circle(coords: np.ndarray, max_condition: float) -> tuple[np.ndarray, float] | None:
    """Least-squares circle (hypersphere) through rows of ``coords`` (k, d): (centre, radius)."""
    a = np.hstack([2.0 * coords, np.ones((coords.shape[0], 1))])
    b = np.sum(coords * coords, axis=1)
    sv = np.linalg.svd(a, compute_uv=False)
    if sv[-1] <= sv[0] / max_condition:
        return None
    sol, *_ = np.linalg.lstsq(a, b, rcond=None)
    c = sol[:-1]
    r2 = sol[-1] + c @ c
    return c, float(np.sqrt(max(r2, 0.0)))


def fit_sphere(
    points: np.ndarray,
    prior: np.ndarray | None = None,
    max_condition: float = 1e4,
    max_radius_m: float = np.inf,
) -> SphereFit:
    """Sphere through (at least) four points (k, 3); see the module docstring for fallbacks.

    Never returns non-finite values for finite points. ``prior`` may be None or non-finite.
    """
    p = np.asarray(points, dtype=float)
    prior_ok = prior is not None and bool(np.all(np.isfinite(prior)))
    mean = p.mean(axis=0)
    q = p - mean
    scale = float(np.sqrt(np.mean(np.sum(q * q, axis=1))))

    def degenerate() -> SphereFit:
        c = np.asarray(prior, dtype=float) if prior_ok else mean
        r = float(np.mean(np.linalg.norm(p - c, axis=1)))
        return SphereFit(c.copy(), r, SphereFitStatus.DEGENERATE)

    if p.shape[0] < 3 or not np.isfinite(scale) or scale < EPS:
        return degenerate()
    q = q / scale

    exact = _lstsq_circle(q, max_condition) if p.shape[0] >= 4 else None
    if exact is not None:
        c, r = exact
        centre, radius = mean + scale * c, scale * r
        if radius <= max_radius_m and np.all(np.isfinite(centre)):
            return SphereFit(centre, radius, SphereFitStatus.EXACT)

    # best-fit plane of the points; circle in it
    _, _, vt = np.linalg.svd(q, full_matrices=False)
    basis, normal = vt[:2], vt[2]
    circle = _lstsq_circle(q @ basis.T, max_condition)
    if circle is None:
        return degenerate()
    c2, rho = circle
    c0 = mean + scale * (c2 @ basis)
    rho *= scale
    t = float((np.asarray(prior, dtype=float) - c0) @ normal) if prior_ok else 0.0
    centre = c0 + t * normal
    radius = float(np.hypot(rho, t))
    if not np.all(np.isfinite(centre)):
        return degenerate()
    return SphereFit(centre, radius, SphereFitStatus.COPLANAR)
