"""Symmetry groups: group axioms, invariance of the objects' shapes, label-preserving augmentation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rg_common.geometry import quat_from_axis_angle
from rg_common.objects import OBJECTS
from rg_common.quat import (
    canonical,
    orientation_error_many,
    quat_mul_many,
    quat_to_matrix_many,
)
from rg_lab.data.sampling import sample_pairs
from rg_lab.data.symmetry import (
    OPENING_AXIS,
    apply_to_points,
    augment_all,
    augment_pair,
    known_objects,
    symmetry_group,
)

from ._clouds import box_surface, chamfer_m, far_fraction, open_cube_surface

ORDERS = {"cube": 24, "cube_w_opening": 4, "rectangular": 4, "rectangular2": 4, "mug": 1, "prism_w_handle": 1}
EXACT_M = 1e-9
"""Chamfer distance of a grid cloud mapped onto itself (floating-point round-off only)."""


def _index_of(q: np.ndarray, group: np.ndarray) -> int:
    """Index of rotation q in the group (q and -q equal), or -1."""
    d = np.abs(group @ q)
    j = int(np.argmax(d))
    return j if d[j] > 1.0 - 1e-9 else -1


def test_every_known_object_has_a_group():
    assert set(known_objects()) == set(OBJECTS)
    with pytest.raises(KeyError):
        symmetry_group("teapot")


@pytest.mark.parametrize("name", sorted(ORDERS))
def test_group_axioms(name):
    g = symmetry_group(name)
    assert g.shape == (ORDERS[name], 4)
    assert np.allclose(np.linalg.norm(g, axis=1), 1.0)
    assert np.allclose(g[0], [1, 0, 0, 0]), "identity first"
    # distinct rotations (q and -q are the same rotation)
    assert np.all(np.abs(g @ g.T - np.eye(len(g))) < 1 - 1e-6)
    # closure: every product is in the group
    for a in g:
        for b in g:
            assert _index_of(canonical(quat_mul_many(a, b)), g) >= 0
    # inverses
    for a in g:
        assert _index_of(a * np.array([1, -1, -1, -1]), g) >= 0
    # canonical signs: equal rotations are equal arrays
    assert np.allclose(canonical(g), g)


def test_cube_group_is_the_signed_permutations_with_det_one():
    mats = quat_to_matrix_many(symmetry_group("cube"))
    assert np.allclose(np.abs(mats).sum(axis=1), 1.0) and np.allclose(np.abs(mats).sum(axis=2), 1.0)
    assert np.allclose(np.linalg.det(mats), 1.0)
    assert np.allclose(np.round(mats), mats)
    assert len({tuple(np.round(m).astype(int).ravel()) for m in mats}) == 24


def _shapes():
    return {
        "cube": box_surface(OBJECTS["cube"].size_m),
        "rectangular": box_surface(OBJECTS["rectangular"].size_m),
        "rectangular2": box_surface(OBJECTS["rectangular2"].size_m),
        "cube_w_opening": open_cube_surface(OBJECTS["cube_w_opening"].size_m[0]),
    }


@pytest.mark.parametrize("name", ["cube", "rectangular", "rectangular2", "cube_w_opening"])
def test_each_element_leaves_the_shape_invariant(name):
    cloud = _shapes()[name]
    for g in symmetry_group(name):
        assert chamfer_m(apply_to_points(g, cloud), cloud) < EXACT_M


@pytest.mark.parametrize("name", ["rectangular", "rectangular2", "cube_w_opening"])
def test_group_is_exactly_the_cube_rotations_that_keep_the_shape(name):
    """Among the 24 axis-aligned rotations, the ones that map the shape onto itself are exactly
    the object's group: nothing missing, nothing extra."""
    cloud = _shapes()[name]
    keep = [g for g in symmetry_group("cube") if chamfer_m(apply_to_points(g, cloud), cloud) < EXACT_M]
    broken = [g for g in symmetry_group("cube") if chamfer_m(apply_to_points(g, cloud), cloud) > 1e-3]
    assert len(keep) + len(broken) == 24, "every rotation is clearly a symmetry or clearly not"
    mine = symmetry_group(name)
    assert len(keep) == len(mine)
    assert all(_index_of(g, mine) >= 0 for g in keep)


def test_opening_axis_is_fixed_by_the_open_cube_group():
    axis = np.asarray(OPENING_AXIS["cube_w_opening"])
    for g in symmetry_group("cube_w_opening"):
        assert np.allclose(apply_to_points(g, axis[None])[0], axis)
    # the cup's centroid lies below the centre: the opening (less material) is on +z
    assert open_cube_surface().mean(axis=0)[2] < 0


def test_groups_match_the_simulators_geometry():
    """Each element maps the sim's sampled surface onto a denser sample of it (almost no point
    farther than 3 mm from it), and a rotation outside the group does not."""
    objects = pytest.importorskip("rg_common.object_geometry")
    non_symmetry = {
        "cube_w_opening": quat_from_axis_angle((1, 0, 0), math.pi / 2),
        "rectangular": quat_from_axis_angle((0, 0, 1), math.pi / 2),
        "rectangular2": quat_from_axis_angle((1, 0, 0), math.pi / 2),
        "mug": quat_from_axis_angle((0, 0, 1), math.pi),
    }
    tol_m = 0.003
    for name in ["cube", "cube_w_opening", "rectangular", "rectangular2", "mug"]:
        a = objects.sample_surface(name, 1000, 0)
        dense = objects.sample_surface(name, 20000, 1)
        for g in symmetry_group(name):
            assert far_fraction(apply_to_points(g, a), dense, tol_m) < 0.005, name
        if name in non_symmetry:
            assert far_fraction(apply_to_points(non_symmetry[name], a), dense, tol_m) > 0.02, name  # mug: the handle, ~4 %


def test_augmentation_keeps_everything_the_label_depends_on():
    rng = np.random.default_rng(3)
    s, g = sample_pairs(rng, 50)
    grp = symmetry_group("cube")
    rel = quat_to_matrix_many(g[:, 3:]) @ np.swapaxes(quat_to_matrix_many(s[:, 3:]), 1, 2)
    for e in grp:
        s2, g2 = augment_pair(s, g, e)
        assert np.array_equal(s2[:, :3], s[:, :3]) and np.array_equal(g2[:, :3], g[:, :3])
        rel2 = quat_to_matrix_many(g2[:, 3:]) @ np.swapaxes(quat_to_matrix_many(s2[:, 3:]), 1, 2)
        assert np.allclose(rel2, rel, atol=1e-12), "world-frame relative rotation unchanged"
        assert np.allclose(orientation_error_many(s2[:, 3:], g2[:, 3:]), orientation_error_many(s[:, 3:], g[:, 3:]))
        # the object occupies the same place at both poses
        cube = box_surface(OBJECTS["cube"].size_m, 0.01)
        for k in range(3):
            for p, p2 in ((s, s2), (g, g2)):
                at = cube @ quat_to_matrix_many(p[k, 3:]).T + p[k, :3]
                at2 = cube @ quat_to_matrix_many(p2[k, 3:]).T + p2[k, :3]
                assert chamfer_m(at, at2) < EXACT_M
    # right- (object-frame) not left- (world-frame) multiplication
    e = grp[5]
    s2, _ = augment_pair(s[:1], g[:1], e)
    assert np.allclose(quat_to_matrix_many(s2[0, 3:]), quat_to_matrix_many(s[0, 3:]) @ quat_to_matrix_many(e))


def test_augment_all_enumerates_every_copy():
    rng = np.random.default_rng(4)
    s, g = sample_pairs(rng, 7)
    s2, g2, row, elem = augment_all(s, g, "rectangular")
    assert s2.shape == g2.shape == (28, 7)
    assert np.array_equal(row, np.repeat(np.arange(7), 4)) and np.array_equal(elem, np.tile(np.arange(4), 7))
    ident = elem == 0
    assert np.allclose(s2[ident], np.concatenate([s[:, :3], canonical(s[:, 3:])], axis=1))
    s1, _, _, _ = augment_all(s, g, "mug")
    assert s1.shape == (7, 7)
