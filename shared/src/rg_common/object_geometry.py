"""Geometry of the known objects: convex parts, MJCF bodies and seeded surface samplers.

Every object is a union of convex parts in its object frame (metres). A part is a box,
optionally with rounded edges and corners (a box swept by a sphere of radius ``round_m``).
The sim turns sharp boxes into MuJoCo ``box`` geoms (analytic collisions) and rounded boxes into
convex ``mesh`` geoms with the vertices generated here (``rg_sim.mjcf``), so collisions, inertia,
the planner's point clouds and the controller's contact geometry all use the same polytopes.

Sizes come from :mod:`rg_common.objects` (the facts sheet); the inner details (wall
thickness, floor height, handle shape, edge radius) were read off the authors' point clouds
and are listed in ``model/README.md``. Single-part objects weigh ``SINGLE_PART_MASS_KG``;
multi-part objects have density ``MULTI_PART_DENSITY_KG_M3`` over the union's volume (where
rounded parts overlap, the overlap is counted once: ``ObjectModel.part_density_kg_m3``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache

import numpy as np
from scipy.spatial import ConvexHull

from rg_common.objects import OBJECTS

SINGLE_PART_MASS_KG = 0.08
MULTI_PART_DENSITY_KG_M3 = 500.0
ROUND_SEGMENTS = 4
"""Angular segments per quarter circle of a rounded edge (facet error R(1-cos(pi/16)) ~ 2% of R)."""
INSIDE_TOL_M = 1e-7
"""A sampled point this close to (or inside) another part lies on an internal face and is dropped."""
SIZE_TOL_M = 1.5e-3
"""The model's bounding box must match the facts sheet's size to within this."""


@dataclass(frozen=True)
class Part:
    """A convex part: box of half extents ``half_m`` centred at ``centre_m`` (axis aligned)."""

    centre_m: tuple[float, float, float]
    half_m: tuple[float, float, float]
    round_m: float = 0.0

    @property
    def rounded(self) -> bool:
        return self.round_m > 0.0

    def vertices(self) -> np.ndarray:
        """Vertices of the convex polytope (in the object frame)."""
        c = np.asarray(self.centre_m)
        h = np.asarray(self.half_m)
        if not self.rounded:
            signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
            return c + signs * h
        return c + _rounded_box_vertices(tuple(h), self.round_m)

    def volume_m3(self) -> float:
        return float(_hull(self).volume)

    def hull(self) -> ConvexHull:
        """The part's convex hull (cached; shared by the sampler, the renderers and the tests)."""
        return _hull(self)

    def mesh(self) -> tuple[np.ndarray, np.ndarray]:
        """(vertices, triangles) of the hull, every triangle wound outward (qhull's order is not)."""
        h = _hull(self)
        v, tri = h.points, h.simplices.copy()
        normal = np.cross(v[tri[:, 1]] - v[tri[:, 0]], v[tri[:, 2]] - v[tri[:, 0]])
        inward = np.einsum("ij,ij->i", normal, h.equations[:, :3]) < 0
        tri[inward] = tri[inward][:, [0, 2, 1]]
        return v, tri


VOLUME_GRID_M = 0.0005
"""Cell size of the union-volume count (cell centres never lie on a whole-millimetre face)."""


def _inside_swept_box(part: Part, pts: np.ndarray) -> np.ndarray:
    inner = np.asarray(part.half_m) - part.round_m
    excess = np.maximum(np.abs(pts - np.asarray(part.centre_m)) - inner, 0.0)
    return np.einsum("ij,ij->i", excess, excess) <= part.round_m ** 2


def _boxes_overlap(a: Part, b: Part) -> bool:
    """True when the two parts' bounding boxes share volume (touching faces do not)."""
    ca, cb = np.asarray(a.centre_m), np.asarray(b.centre_m)
    return bool(np.all(np.abs(ca - cb) < np.asarray(a.half_m) + np.asarray(b.half_m) - 1e-12))


@cache
def _union_fraction(parts: tuple[Part, ...]) -> float:
    pairs = [(j, k) for j in range(len(parts)) for k in range(j + 1, len(parts)) if _boxes_overlap(parts[j], parts[k])]
    if not pairs:
        return 1.0  # no two parts share volume: the sum is the union
    # one grid of cells over the object; a cell outside every pairwise bounding-box overlap lies
    # in at most one part, so the union is the sum of the parts' counts (each over its own box)
    # less the surplus multiplicity of the cells inside the overlaps
    h = VOLUME_GRID_M
    lo = np.min([np.asarray(p.centre_m) - p.half_m for p in parts], axis=0)
    hi = np.max([np.asarray(p.centre_m) + p.half_m for p in parts], axis=0)
    n = np.ceil((hi - lo) / h - 0.5).astype(int)  # cell centres below hi, as np.arange(lo + h / 2, hi, h)

    def cells(box_lo, box_hi) -> tuple[slice, ...]:
        k0 = np.clip(np.ceil((box_lo - lo) / h - 0.5), 0, n).astype(int)
        k1 = np.clip(np.floor((box_hi - lo) / h - 0.5) + 1, 0, n).astype(int)
        return tuple(slice(a, b) for a, b in zip(k0, k1))

    def centres(sl: tuple[slice, ...]) -> np.ndarray:
        g = [lo[d] + h / 2 + h * np.arange(sl[d].start, sl[d].stop) for d in range(3)]
        return np.stack(np.meshgrid(*g, indexing="ij"), axis=-1).reshape(-1, 3)

    bounds = [(np.asarray(p.centre_m) - p.half_m, np.asarray(p.centre_m) + p.half_m) for p in parts]
    total = sum(int(_inside_swept_box(p, centres(cells(*b))).sum()) for p, b in zip(parts, bounds))
    shared = np.zeros(n, dtype=bool)
    for j, k in pairs:
        (alo, ahi), (blo, bhi) = bounds[j], bounds[k]
        shared[cells(np.maximum(alo, blo), np.minimum(ahi, bhi))] = True
    pts = lo + h / 2 + h * np.argwhere(shared)
    multiplicity = np.sum([_inside_swept_box(p, pts) for p in parts], axis=0)
    surplus = int(np.maximum(multiplicity - 1, 0).sum())
    return (total - surplus) / total


def _rounded_box_vertices(half: tuple[float, float, float], r: float) -> np.ndarray:
    inner = np.asarray(half) - r
    if np.any(inner < 0):
        raise ValueError(f"rounding radius {r} exceeds half extents {half}")
    n = ROUND_SEGMENTS
    ang = np.linspace(0.0, 0.5 * math.pi, n + 1)
    octant = np.array([[math.sin(p) * math.cos(t), math.sin(p) * math.sin(t), math.cos(p)] for p in ang for t in ang])
    octant = np.unique(np.round(octant, 12), axis=0)
    pts = []
    for sx in (-1, 1):
        for sy in (-1, 1):
            for sz in (-1, 1):
                s = np.array([sx, sy, sz], dtype=float)
                pts.append(s * inner + s * octant * r)
    return np.unique(np.round(np.concatenate(pts), 12), axis=0)


@cache
def _hull(part: Part) -> ConvexHull:
    return ConvexHull(part.vertices())


@dataclass(frozen=True)
class ObjectModel:
    name: str
    parts: tuple[Part, ...]

    @property
    def multi_part(self) -> bool:
        return len(self.parts) > 1

    def volume_m3(self) -> float:
        """Volume of the union: the parts' hull volumes, less what overlapping parts share
        (``union_fraction``)."""
        return self.union_fraction() * sum(p.volume_m3() for p in self.parts)

    def union_fraction(self) -> float:
        """Volume of the union over the sum of the parts' volumes (1 when no two parts overlap),
        counted on a grid of ``VOLUME_GRID_M`` cells with each part as its exact swept box."""
        return _union_fraction(self.parts)

    def mass_kg(self) -> float:
        return MULTI_PART_DENSITY_KG_M3 * self.volume_m3() if self.multi_part else SINGLE_PART_MASS_KG

    def part_density_kg_m3(self) -> float:
        """Density to give each part's geom so that the parts together weigh ``mass_kg`` (overlaps
        count once): the nominal density scaled by ``union_fraction``."""
        return MULTI_PART_DENSITY_KG_M3 * self.union_fraction()

    def bounds_m(self) -> tuple[np.ndarray, np.ndarray]:
        v = np.concatenate([p.vertices() for p in self.parts])
        return v.min(axis=0), v.max(axis=0)

    def size_m(self) -> np.ndarray:
        lo, hi = self.bounds_m()
        return hi - lo

    def inside(self, points: np.ndarray, exclude: int | None = None, tol_m: float = INSIDE_TOL_M) -> np.ndarray:
        """True for points inside or on any part (optionally ignoring part ``exclude``)."""
        pts = np.asarray(points, dtype=float)
        out = np.zeros(len(pts), dtype=bool)
        for i, p in enumerate(self.parts):
            if i == exclude:
                continue
            eq = _hull(p).equations  # n . x + d <= 0 inside
            out |= np.max(pts @ eq[:, :3].T + eq[:, 3], axis=1) <= tol_m
        return out

    def sample_surface(self, n: int, seed: int) -> np.ndarray:
        """``n`` points uniformly (by area) on the outer surface, object frame, metres.

        Seeded and deterministic; internal faces between touching parts are excluded.
        """
        if n <= 0:
            raise ValueError("n must be positive")
        rng = np.random.default_rng(seed)
        tris = []
        owner = []
        for i, p in enumerate(self.parts):
            h = _hull(p)
            tris.append(h.points[h.simplices])
            owner.append(np.full(len(h.simplices), i))
        tri = np.concatenate(tris)
        own = np.concatenate(owner)
        area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
        prob = area / area.sum()
        got: list[np.ndarray] = []
        count = 0
        while count < n:
            m = max(2 * (n - count), 256)
            k = rng.choice(len(tri), size=m, p=prob)
            u, v = rng.random(m), rng.random(m)
            flip = u + v > 1.0
            u[flip], v[flip] = 1.0 - u[flip], 1.0 - v[flip]
            t = tri[k]
            pts = t[:, 0] + u[:, None] * (t[:, 1] - t[:, 0]) + v[:, None] * (t[:, 2] - t[:, 0])
            keep = np.ones(m, dtype=bool)
            if self.multi_part:
                for i in range(len(self.parts)):
                    sel = own[k] == i
                    if sel.any():
                        keep[sel] = ~self.inside(pts[sel], exclude=i)
            got.append(pts[keep])
            count += int(keep.sum())
        return np.concatenate(got)[:n]


def _box(lo, hi, round_m: float = 0.0) -> Part:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    c = tuple(float(x) for x in np.round(0.5 * (lo + hi), 9))
    h = tuple(float(x) for x in np.round(0.5 * (hi - lo), 9))
    return Part(c, h, round_m)  # type: ignore[arg-type]


def _open_box(outer_half: float, wall_m: float, z_bottom: float, z_top: float, z_floor: float, round_m: float) -> list[Part]:
    """A square cup with rounded outer edges and a flat rim: a floor slab under the whole
    footprint, four full-height walls, each a box swept by a sphere of ``round_m``, and four
    sharp caps that fill the walls' inner rounding at the top, so the rim is flat from its sharp
    inner edge to the rounding of the outer one (as the authors' clouds show). The parts
    overlap (rounded parts that only touched would leave grooves along their seams); the mass
    counts the union once (``ObjectModel.volume_m3``)."""
    o, i, r = outer_half, outer_half - wall_m, round_m
    e, cap = o - r, z_top - r
    return [
        _box((-o, -o, z_bottom), (o, o, z_floor), r),
        _box((-o, -o, z_bottom), (-i, o, z_top), r),
        _box((i, -o, z_bottom), (o, o, z_top), r),
        _box((-o, -o, z_bottom), (o, -i, z_top), r),
        _box((-o, i, z_bottom), (o, o, z_top), r),
        _box((-e, -e, cap), (-i, e, z_top)),
        _box((i, -e, cap), (e, e, z_top)),
        _box((-e, -e, cap), (e, -i, z_top)),
        _box((-e, i, cap), (e, e, z_top)),
    ]


def _handle(y0: float, y1: float, z0: float, z1: float, half_width_m: float, bar_m: float, arm_m: float) -> list[Part]:
    """A C-shaped handle on +y: lower arm, upper arm and the bar joining them."""
    w = half_width_m
    return [
        _box((-w, y0, z0), (w, y1 - bar_m, z0 + arm_m)),
        _box((-w, y0, z1 - arm_m), (w, y1 - bar_m, z1)),
        _box((-w, y1 - bar_m, z0), (w, y1, z1)),
    ]


# Measured on the authors' clouds (see model/README.md).
EDGE_ROUND_M = 0.008
RECTANGULAR_EDGE_ROUND_M = 0.006
CUBE_OPENING_WALL_M = 0.010
CUBE_OPENING_FLOOR_Z_M = -0.014
CUBE_OPENING_EDGE_ROUND_M = CUBE_OPENING_WALL_M / 2
"""The authors' open-cube cloud has the cube's rounded edges (its vertical edge points lie on a
10 mm arc, as their cube's); a 10 mm wall swept by a sphere allows 5 mm at most, so the cup's
outer edges are rounded by half its wall; the rim stays flat with a sharp inner edge, as theirs."""
MUG_WALL_M = 0.008
MUG_Z_M = (-0.040, 0.0364)
MUG_FLOOR_Z_M = -0.025
MUG_EDGE_ROUND_M = MUG_WALL_M / 2
"""The mug's cloud has rounded vertical edges too (they fit a radius of 12 mm or more); half the
8 mm wall is what a swept wall allows. The handle stays sharp."""
MUG_HANDLE = dict(y0=0.034, y1=0.056, z0=-0.019, z1=0.025, half_width_m=0.005, bar_m=0.006, arm_m=0.007)
PRISM_BODY_Y_M = (-0.036, 0.036)
PRISM_BODY_Z_M = (-0.0420, 0.0405)
PRISM_HANDLE = dict(y0=0.036, y1=0.056, z0=-0.021, z1=0.026, half_width_m=0.005, bar_m=0.006, arm_m=0.007)


def _centred_box(name: str, round_m: float) -> list[Part]:
    h = np.asarray(OBJECTS[name].size_m) / 2
    return [_box(-h, h, round_m)]


def _build(name: str) -> ObjectModel:
    if name in ("cube", "rectangular2"):
        parts = _centred_box(name, EDGE_ROUND_M)
    elif name == "rectangular":
        parts = _centred_box(name, RECTANGULAR_EDGE_ROUND_M)
    elif name == "cube_w_opening":
        o = OBJECTS[name].size_m[0] / 2
        parts = _open_box(o, CUBE_OPENING_WALL_M, -o, o, CUBE_OPENING_FLOOR_Z_M, CUBE_OPENING_EDGE_ROUND_M)
    elif name == "mug":
        o = OBJECTS[name].size_m[0] / 2
        parts = _open_box(o, MUG_WALL_M, MUG_Z_M[0], MUG_Z_M[1], MUG_FLOOR_Z_M, MUG_EDGE_ROUND_M) + _handle(**MUG_HANDLE)
    elif name == "prism_w_handle":
        hx = OBJECTS[name].size_m[0] / 2
        body = _box((-hx, PRISM_BODY_Y_M[0], PRISM_BODY_Z_M[0]), (hx, PRISM_BODY_Y_M[1], PRISM_BODY_Z_M[1]), EDGE_ROUND_M)
        parts = [body] + _handle(**PRISM_HANDLE)
    else:
        raise KeyError(f"unknown object {name!r}; known: {', '.join(OBJECTS)}")
    return ObjectModel(name, tuple(parts))


GEOMETRY_UNRECORDED = "unrecorded"
"""The geometry entry of labels made before datagen recorded ``geometry_digest``."""
GEOMETRY_REVISED_UNRECORDED = frozenset({"cube_w_opening", "mug"})
"""Objects whose model changed before data recorded ``geometry_digest`` (2026-12-17: the cups
got rounded edges and a flat rim; they were sharp boxes). Labels without a recorded digest were
simulated with the old shapes of these objects; the others' shapes have not changed."""


def geometry_digest(name: str) -> str:
    """Short SHA-256 of an object's parts (centres, half extents, rounding): labels simulated
    with another digest describe another object shape."""
    import hashlib

    parts = [(p.centre_m, p.half_m, p.round_m) for p in object_model(name).parts]
    return hashlib.sha256(repr(parts).encode()).hexdigest()[:12]


@cache
def object_model(name: str) -> ObjectModel:
    """The geometry of a known object (raises KeyError for unknown names)."""
    return _build(name)


def sample_surface(name: str, n: int = 1024, seed: int = 0) -> np.ndarray:
    """Seeded surface point cloud of a known object in its object frame (n x 3, metres)."""
    return object_model(name).sample_surface(n, seed)
