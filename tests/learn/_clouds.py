"""Point clouds with exact symmetries by construction (regular grids on each face), and a
brute-force Chamfer distance."""

from __future__ import annotations

import numpy as np


def grid(half: float, n: int) -> np.ndarray:
    """``n`` cell centres spanning [-half, half], symmetric about 0."""
    d = 2.0 * half / n
    return np.linspace(-half + d / 2, half - d / 2, n)


def grid_in(lo: float, hi: float, n: int) -> np.ndarray:
    d = (hi - lo) / n
    return np.linspace(lo + d / 2, hi - d / 2, n)


def _face(axis: int, value: float, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    uu, vv = np.meshgrid(u, v, indexing="ij")
    cols = [None, None, None]
    others = [a for a in range(3) if a != axis]
    cols[axis] = np.full(uu.size, value)
    cols[others[0]] = uu.ravel()
    cols[others[1]] = vv.ravel()
    return np.stack(cols, axis=1)


def box_surface(size_m, spacing_m: float = 0.004) -> np.ndarray:
    """Grid points on the six faces of an axis-aligned box centred at the origin; the same grid
    along each axis on every face, so every rotation that maps the box onto itself maps the
    point set onto itself exactly."""
    h = np.asarray(size_m, dtype=float) / 2
    n = [max(2, round(2 * hh / spacing_m)) for hh in h]
    g = [grid(hh, k) for hh, k in zip(h, n)]
    faces = []
    for axis in range(3):
        u, v = (g[a] for a in range(3) if a != axis)
        for s in (-1.0, 1.0):
            faces.append(_face(axis, s * h[axis], u, v))
    return np.concatenate(faces)


def open_cube_surface(size_m: float = 0.068, wall_m: float = 0.010, floor_z_m: float = -0.014,
                      n: int = 14) -> np.ndarray:
    """A square cup (outer walls, bottom, rim, inner walls, floor) open at +z, built from
    grids that are the same along x and y: invariant under quarter turns about z only."""
    o = size_m / 2
    i = o - wall_m
    gx = grid(o, n)
    gz = grid(o, n)
    gi = grid(i, max(2, round(n * i / o)))
    gzi = grid_in(floor_z_m, o, max(2, n // 2))
    pts = [
        _face(0, o, gx, gz), _face(0, -o, gx, gz), _face(1, o, gx, gz), _face(1, -o, gx, gz),  # outer walls
        _face(2, -o, gx, gx),  # bottom
        _face(0, i, gi, gzi), _face(0, -i, gi, gzi), _face(1, i, gi, gzi), _face(1, -i, gi, gzi),  # inner walls
        _face(2, floor_z_m, gi, gi),  # floor
    ]
    top = _face(2, o, gx, gx)
    rim = top[np.max(np.abs(top[:, :2]), axis=1) > i]
    pts.append(rim)
    return np.concatenate(pts)


def nearest_m(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from each point of ``a`` to its nearest point of ``b``."""
    try:
        from scipy.spatial import cKDTree
    except ImportError:  # brute force
        return np.sqrt(np.min(np.sum((a[:, None, :] - b[None, :, :]) ** 2, axis=2), axis=1))
    return cKDTree(b).query(a)[0]


def chamfer_m(a: np.ndarray, b: np.ndarray) -> float:
    """Symmetric Chamfer distance (mean nearest-neighbour distance both ways, halved)."""
    return 0.5 * (float(nearest_m(a, b).mean()) + float(nearest_m(b, a).mean()))


def far_fraction(a: np.ndarray, b: np.ndarray, tol_m: float) -> float:
    """Fraction of the points of ``a`` farther than ``tol_m`` from cloud ``b`` (a dense sample
    of the surface: a point on the surface is near some point of ``b``)."""
    return float(np.mean(nearest_m(a, b) > tol_m))
