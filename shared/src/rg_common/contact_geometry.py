"""Closest points on an object made of rounded boxes: contact points and normals (pure numpy).

An object is a union of convex parts, each an axis-aligned box in the object frame (centre c,
half extents h) whose edges and corners are rounded with radius rho <= min(h): the box of half
extents h - rho swept by a ball of radius rho (rho = 0: a sharp box). :class:`BoxShape` holds
the parts as arrays.

For a query point x (e.g. a roller centre, in the object frame) and one part:

* k = clamp(x - c, -(h - rho), h - rho) is the nearest point of the inner box, d = x - c - k;
* outside the inner box (d != 0): the signed distance is |d| - rho, the surface point
  c + k + rho d / |d|, the outward normal d / |d| (face, edge or corner region alike);
* inside it (d = 0; deep penetration, or a degenerate sharp box): the face of least depth
  decides: normal = the signed axis of least depth, distance = -(depth + rho).

The union's signed distance is the minimum over parts (exact outside the object, where
contacts are evaluated; inside, the shallowest part). Every function is vectorised over the
query points and never returns NaN for finite input.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class BoxShape:
    """An object as a union of rounded boxes, object frame, metres."""

    centres_m: np.ndarray
    """(k, 3) part centres."""
    half_m: np.ndarray
    """(k, 3) half extents (including the rounding)."""
    round_m: np.ndarray
    """(k,) rounding radii."""

    @staticmethod
    def of(centres_m, half_m, round_m=None) -> "BoxShape":
        c = np.atleast_2d(np.asarray(centres_m, dtype=float))
        h = np.atleast_2d(np.asarray(half_m, dtype=float))
        r = np.zeros(len(c)) if round_m is None else np.broadcast_to(np.asarray(round_m, dtype=float), (len(c),)).copy()
        if c.shape != h.shape or c.ndim != 2 or c.shape[1] != 3 or len(c) == 0:
            raise ValueError("centres and half extents must be (k, 3) arrays with k >= 1")
        if not (np.all(np.isfinite(c)) and np.all(np.isfinite(h)) and np.all(np.isfinite(r))):
            raise ValueError("shape parameters must be finite")
        if np.any(h < 0) or np.any(r < 0) or np.any(r[:, None] > h + 1e-12):
            raise ValueError("half extents must be >= the rounding radius >= 0")
        return BoxShape(c, h, r)

    @property
    def parts(self) -> int:
        return len(self.centres_m)


@dataclass(frozen=True, eq=False)
class Closest:
    """Closest surface point of a shape to each query point (arrays over the query points)."""

    point: np.ndarray
    """(n, 3) closest surface point."""
    normal: np.ndarray
    """(n, 3) outward unit surface normal there."""
    distance_m: np.ndarray
    """(n,) signed distance of the query point from the surface (negative inside)."""
    part: np.ndarray
    """(n,) index of the part that holds the closest point."""


def closest_on_parts(shape: BoxShape, points) -> Closest:
    """Closest point of each part's surface to each query point: arrays (n, k, ...)."""
    x = np.asarray(points, dtype=float)
    single = x.ndim == 1
    x = np.atleast_2d(x)
    rho = shape.round_m[None, :, None]
    inner = shape.half_m[None, :, :] - rho  # (1, k, 3)
    rel = x[:, None, :] - shape.centres_m[None, :, :]  # (n, k, 3)
    k = np.clip(rel, -inner, inner)
    d = rel - k
    dn = np.linalg.norm(d, axis=-1)  # (n, k)
    outside = dn > 1e-12
    n_out = d / np.where(outside, dn, 1.0)[..., None]
    # inside the inner box: the face of least depth
    depth = inner - np.abs(rel)  # >= 0 inside
    axis = np.argmin(depth, axis=-1)  # (n, k)
    sign = np.where(np.take_along_axis(rel, axis[..., None], -1)[..., 0] >= 0, 1.0, -1.0)
    n_in = np.zeros_like(rel)
    np.put_along_axis(n_in, axis[..., None], sign[..., None], -1)
    depth_min = np.take_along_axis(depth, axis[..., None], -1)[..., 0]
    normal = np.where(outside[..., None], n_out, n_in)
    dist = np.where(outside, dn - rho[..., 0], -(depth_min + rho[..., 0]))
    point = x[:, None, :] - dist[..., None] * normal
    out = Closest(point, normal, dist, np.broadcast_to(np.arange(shape.parts), dist.shape))
    if single:
        return Closest(point[0], normal[0], dist[0], out.part[0])
    return out


def closest_point(shape: BoxShape, points) -> Closest:
    """Closest point of the union's surface to each query point (n, 3) (or one point (3,))."""
    x = np.asarray(points, dtype=float)
    single = x.ndim == 1
    per = closest_on_parts(shape, np.atleast_2d(x))
    best = np.argmin(per.distance_m, axis=1)  # (n,)
    idx = best[:, None, None]
    out = Closest(np.take_along_axis(per.point, idx, 1)[:, 0], np.take_along_axis(per.normal, idx, 1)[:, 0],
                  np.take_along_axis(per.distance_m, best[:, None], 1)[:, 0], best)
    if single:
        return Closest(out.point[0], out.normal[0], float(out.distance_m[0]), int(out.part[0]))
    return out


def sphere_contacts(shape: BoxShape, rotation: np.ndarray, position: np.ndarray, centres, radius_m: float) -> Closest:
    """Contacts of spheres (centres (n, 3), common radius, grasp frame) with the shape posed at
    (rotation (3, 3), position (3,)): the closest surface point and the outward normal, in the
    grasp frame, and the gap (signed distance of the sphere's surface from the object's)."""
    r = np.asarray(rotation, dtype=float)
    p = np.asarray(position, dtype=float)
    local = (np.asarray(centres, dtype=float) - p) @ r
    c = closest_point(shape, local)
    return Closest(c.point @ r.T + p, c.normal @ r.T, c.distance_m - radius_m, c.part)


@functools.cache
def object_shape(name: str) -> BoxShape:
    """A known object's convex parts (``rg_common.object_geometry``, the parts the sim collides
    with) as contact-geometry data. ``KeyError`` for an unknown name."""
    from .object_geometry import object_model
    from .objects import OBJECTS

    if name not in OBJECTS:
        raise KeyError(f"unknown object {name!r}")
    parts = object_model(name).parts
    return BoxShape.of([p.centre_m for p in parts], [p.half_m for p in parts], [p.round_m for p in parts])
