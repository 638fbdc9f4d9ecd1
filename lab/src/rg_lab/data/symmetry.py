"""Rotational symmetry groups of the known objects, and label-preserving pair augmentation.

Groups (rotations about the object-frame origin, the object's centre, that map the object
onto itself), as unit quaternions ``[w, x, y, z]`` with a canonical sign:

================  =====  ================================================================
object            order  group
================  =====  ================================================================
cube              24     the rotation group of the cube (all signed axis permutations, det +1)
cube_w_opening     4     C4 about +z: the opening is in the +z face (a square cup: floor at
                         -z, open at +z; our sim model and the authors' cloud agree), so only
                         the quarter turns about z keep it
rectangular        4     Klein four-group {I, Rx(pi), Ry(pi), Rz(pi)}: three different side
                         lengths (0.080 x 0.100 x 0.060), so no quarter turn maps the box onto
                         itself, only the half turns about its three axes
rectangular2       4     Klein four-group (0.065 x 0.068 x 0.136, three different sides)
mug                1     identity (handle on +y, opening on +z)
prism_w_handle     1     identity (handle on +y, body not symmetric in z; never trained on)
================  =====  ================================================================

The facts sheet's numbers (cube 24, prisms and open cube 4, mug 1) agree with these.

Why right-multiplying both orientations by the same g preserves the label
--------------------------------------------------------------------------
A pose p = (X, R) puts the object-frame point y at world point R y + X; the object occupies
R S + X, with S its body (surface and mass). A symmetry g (matrix G) satisfies G S = S and,
for uniform density (our objects: uniform mass or density), leaves the mass distribution and
the centre of mass at the origin unchanged. Then the pose (X, R G) occupies R G S + X = R S + X:
the *same physical object in the same place*. So:

1. Reset to (X_a, R_a G) builds the same physical scene as reset to (X_a, R_a): same contacts,
   same grasp.
2. The controller only uses the pose error, and in world terms: the rotation it asks for is
   log(R_goal R_cur^T) (world frame; see the facts sheet: the desired axis is R_cur log(R_cur^T
   R_goal)), and (R_b G)(R_a G)^T = R_b R_a^T; the translation X_b - X_a is unchanged. So every
   command is the same, the physics evolves the same, and the tracked orientation is R(t) G
   at every instant.
3. Success and slip tests see the same errors: eq. 5 is invariant under right-multiplying both
   quaternions by the same unit g (|q_d g - q_c g| = |q_d - q_c|, quaternion multiplication by
   a unit quaternion is an isometry of R^4), and the rotation between consecutive samples of
   R(t) G equals that between samples of R(t).

Hence label(p_a G, p_b G) = label(p_a, p_b). (The sign of q_g does not matter: q and -q are
the same rotation and every test here is sign-invariant.) Left-multiplication (G R) would be a
*world* rotation of the whole scene, which moves the object relative to the hand: not a
symmetry of the task.

What the model sees: a cloud posed at R G is the cloud G S posed at R. For a perfectly symmetric
point *set* the input would be identical; for a sampled cloud it is a different sample of the same
surface, so the augmentation teaches the network that only the occupied set matters. Features
built from the pose pair itself (world-frame relative rotation R_b R_a^T, positions) are
invariant under it by construction (see ``model.py``).
"""

from __future__ import annotations

import itertools
import math
from functools import cache

import numpy as np

from rg_common.quat import QUAT, canonical, quat_mul_many

TRAINING_EXCLUDED = ("prism_w_handle",)
"""Objects never used for training (the paper's unseen test object E)."""


def _cube_group() -> np.ndarray:
    from rg_common.geometry import quat_from_matrix

    mats = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((-1.0, 1.0), repeat=3):
            m = np.zeros((3, 3))
            for row, (col, s) in enumerate(zip(perm, signs)):
                m[row, col] = s
            if np.linalg.det(m) > 0:
                mats.append(m)
    return np.stack([quat_from_matrix(m) for m in mats])


def _klein_four() -> np.ndarray:
    return np.eye(4)  # identity, then the half turns about x, y and z


def _cyclic_z(order: int) -> np.ndarray:
    a = 2.0 * math.pi * np.arange(order) / order
    return np.stack([np.cos(a / 2), np.zeros(order), np.zeros(order), np.sin(a / 2)], axis=1)


def _identity() -> np.ndarray:
    return np.array([[1.0, 0.0, 0.0, 0.0]])


_GROUPS = {
    "cube": _cube_group,
    "cube_w_opening": lambda: _cyclic_z(4),
    "rectangular": _klein_four,
    "rectangular2": _klein_four,
    "mug": _identity,
    "prism_w_handle": _identity,
}

OPENING_AXIS = {"cube_w_opening": (0.0, 0.0, 1.0), "mug": (0.0, 0.0, 1.0)}
"""Outward direction of the opening in the object frame (documented geometry, used by tests)."""


@cache
def _group(name: str) -> np.ndarray:
    try:
        g = _GROUPS[name]()
    except KeyError:
        raise KeyError(f"no symmetry group for {name!r}; known: {', '.join(_GROUPS)}") from None
    g = np.where(np.abs(g) < 1e-12, 0.0, g)
    g = canonical(g)
    # identity first, then the generation order (fixed), so indices are stable
    ident = np.all(np.isclose(g, [1.0, 0.0, 0.0, 0.0]), axis=1)
    g = np.concatenate([g[ident], g[~ident]])
    g.setflags(write=False)
    return g


def symmetry_group(name: str) -> np.ndarray:
    """The object's rotational symmetry group: ``(|G|, 4)`` unit quaternions, identity first."""
    return _group(name).copy()


def known_objects() -> tuple[str, ...]:
    return tuple(_GROUPS)


def augment_pair(starts: np.ndarray, goals: np.ndarray, g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Right-multiply both orientations by the symmetry ``g`` (a ``(4,)`` quaternion or one per
    row, ``(N, 4)``): ``(X_a, q_a g), (X_b, q_b g)``. Positions are unchanged. Returns new arrays
    (canonical quaternion signs)."""
    starts = np.asarray(starts, dtype=float)
    goals = np.asarray(goals, dtype=float)
    g = np.asarray(g, dtype=float)
    out = []
    for p in (starts, goals):
        q = p.copy()
        q[..., QUAT] = canonical(quat_mul_many(p[..., QUAT], g))
        out.append(q)
    return out[0], out[1]


def augment_all(starts: np.ndarray, goals: np.ndarray, name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Every pair times every group element: ``(starts', goals', row, element)`` with
    ``N * |G|`` rows; ``row[i]`` is the source pair's index, ``element[i]`` the group index
    (element 0, the identity, reproduces the input)."""
    starts = np.asarray(starts, dtype=float)
    goals = np.asarray(goals, dtype=float)
    grp = _group(name)
    n, k = starts.shape[0], grp.shape[0]
    row = np.repeat(np.arange(n), k)
    elem = np.tile(np.arange(k), n)
    s, g = augment_pair(starts[row], goals[row], grp[elem])
    return s, g, row, elem


def apply_to_points(g: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Rotate object-frame points by the symmetry ``g`` (G y for each y)."""
    from rg_common.quat import quat_to_matrix_many

    return np.asarray(points, dtype=float) @ quat_to_matrix_many(np.asarray(g, dtype=float)).T


__all__ = [
    "OPENING_AXIS",
    "TRAINING_EXCLUDED",
    "apply_to_points",
    "augment_all",
    "augment_pair",
    "known_objects",
    "symmetry_group",
]
