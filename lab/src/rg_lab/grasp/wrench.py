"""Grasp wrench space and the L1 quality metrics of the paper (section III-B; Ferrari and Canny).

A grasp is ``m`` point contacts with Coulomb friction: contact points ``c_i`` on the object,
inward unit normals ``n_i``, friction coefficient ``mu``, about the object's centre of mass
``z``. Each friction cone is linearised by ``edges`` forces of unit normal component,

    f_ij = n_i + mu (cos(2 pi j / k) t1_i + sin(2 pi j / k) t2_i),     j = 0..k-1

(a pyramid *inscribed* in the cone), with wrenches ``w_ij = (f_ij, (c_i - z) x f_ij / rho)``; the
torque scale ``rho`` (metres) makes forces and torques commensurable: the object's largest
distance from its centre of mass to its surface (Miller and Allen), so that a unit force at the
farthest surface point gives at most a unit torque. The L1 wrench space ``W(g)`` is the convex
hull of all ``w_ij``: the wrenches the grasp can resist with a total normal force of at most 1
(paper: sum_i |f_i^n| <= 1).

Metrics: ``volume`` of ``W(g)`` (6-D, the paper's quality), and ``epsilon``, the radius of the
largest ball about the origin inside ``W(g)`` (0 when the origin is not strictly inside: the
grasp is not force closure). Pure numpy/scipy; no simulator.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull, QhullError

DEFAULT_EDGES = 8
"""Friction-cone edges per contact (8: the inscribed pyramid keeps cos(pi/8) = 92 % of the cone)."""
INSIDE_TOL = 1e-12


@dataclass(frozen=True)
class Quality:
    volume: float
    """6-D volume of the L1 wrench space (0 when degenerate)."""
    epsilon: float
    """Radius of the largest origin-centred ball inside it (0: not force closure)."""

    @property
    def force_closure(self) -> bool:
        return self.epsilon > 0.0


def tangent_basis(normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit tangents per unit normal ((m, 3) each), right-handed with the normal."""
    n = np.asarray(normals, dtype=float)
    helper = np.where(np.abs(n[:, :1]) < 0.9, np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]]))
    t1 = np.cross(n, helper)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    return t1, np.cross(n, t1)


def contact_wrenches(points_m: np.ndarray, normals: np.ndarray, centre_m: np.ndarray, mu: float,
                     torque_scale_m: float, edges: int = DEFAULT_EDGES) -> np.ndarray:
    """``(m * edges, 6)`` primitive wrenches of ``m`` frictional point contacts (unit normal force each)."""
    c = np.atleast_2d(np.asarray(points_m, dtype=float))
    n = np.atleast_2d(np.asarray(normals, dtype=float))
    if c.shape != n.shape or c.shape[1] != 3:
        raise ValueError(f"points and normals must both be (m, 3), got {c.shape} and {n.shape}")
    if mu < 0 or edges < 1 or torque_scale_m <= 0:
        raise ValueError("need mu >= 0, edges >= 1 and a positive torque scale")
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    t1, t2 = tangent_basis(n)
    phi = 2.0 * np.pi * np.arange(edges) / edges
    f = (n[:, None, :] + mu * (np.cos(phi)[None, :, None] * t1[:, None, :] + np.sin(phi)[None, :, None] * t2[:, None, :]))
    r = (c - np.asarray(centre_m, dtype=float))[:, None, :]
    tau = np.cross(np.broadcast_to(r, f.shape), f) / torque_scale_m
    return np.concatenate([f, tau], axis=2).reshape(-1, 6)


def hull_quality(wrenches: np.ndarray) -> Quality:
    """Volume and epsilon of the convex hull of ``wrenches`` ((k, 6)); zeros when the hull is
    degenerate (fewer than 7 affinely independent wrenches)."""
    w = np.asarray(wrenches, dtype=float)
    if w.ndim != 2 or w.shape[1] != 6:
        raise ValueError(f"wrenches must be (k, 6), got {w.shape}")
    if len(w) < 7 or np.linalg.matrix_rank(w[1:] - w[0], tol=1e-10) < 6:
        return Quality(0.0, 0.0)
    try:
        hull = ConvexHull(w)
    except QhullError:
        return Quality(0.0, 0.0)
    # facets: a . x + b <= 0 inside, |a| = 1; the origin's distance to a facet is -b
    dist = -hull.equations[:, -1]
    eps = float(dist.min()) if np.all(dist > INSIDE_TOL) else 0.0
    return Quality(float(hull.volume), eps)


def grasp_quality(points_m: np.ndarray, normals: np.ndarray, centre_m: np.ndarray, mu: float,
                  torque_scale_m: float, edges: int = DEFAULT_EDGES) -> Quality:
    return hull_quality(contact_wrenches(points_m, normals, centre_m, mu, torque_scale_m, edges))
