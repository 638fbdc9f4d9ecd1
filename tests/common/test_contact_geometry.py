"""Closest points on rounded boxes and unions of boxes against closed forms (faces, edges,
corners, inside points), and the sphere-contact wrapper against a direct computation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rg_common.contact_geometry import BoxShape, closest_point, sphere_contacts
from rg_common.geometry import quat_from_axis_angle, quat_to_matrix

H = np.array([0.034, 0.034, 0.034])
RHO = 0.008
CUBE = BoxShape.of([[0, 0, 0]], [H], [RHO])
SHARP = BoxShape.of([[0.01, -0.02, 0.005]], [[0.02, 0.03, 0.01]])


@pytest.mark.parametrize("axis", range(3))
@pytest.mark.parametrize("sign", [-1.0, 1.0])
def test_face_region(axis, sign):
    x = np.array([0.005, -0.007, 0.011])
    x[axis] = sign * (H[axis] + 0.0215)  # a roller centre in front of a face
    c = closest_point(CUBE, x)
    n = np.zeros(3)
    n[axis] = sign
    expect = x.copy()
    expect[axis] = sign * H[axis]
    assert np.allclose(c.normal, n) and np.allclose(c.point, expect, atol=1e-12)
    assert c.distance_m == pytest.approx(0.0215)


def test_edge_region_closed_form():
    # beyond the +x and +y faces: the rounded edge along z, a cylinder of radius rho about the
    # line (h - rho, h - rho, z)
    inner = H - RHO
    x = np.array([H[0] + 0.01, H[1] + 0.02, 0.003])
    d = np.array([x[0] - inner[0], x[1] - inner[1], 0.0])
    c = closest_point(CUBE, x)
    assert c.distance_m == pytest.approx(np.linalg.norm(d) - RHO)
    assert np.allclose(c.normal, d / np.linalg.norm(d))
    assert np.allclose(c.point, [inner[0], inner[1], 0.003] + RHO * d / np.linalg.norm(d))


def test_corner_region_closed_form():
    inner = H - RHO
    x = np.array([-0.05, 0.06, -0.045])
    corner = np.array([-inner[0], inner[1], -inner[2]])
    d = x - corner
    c = closest_point(CUBE, x)
    assert c.distance_m == pytest.approx(np.linalg.norm(d) - RHO)
    assert np.allclose(c.normal, d / np.linalg.norm(d))
    assert np.allclose(c.point, corner + RHO * d / np.linalg.norm(d))


def test_sharp_box_edge_and_corner():
    c0, h = SHARP.centres_m[0], SHARP.half_m[0]
    x = c0 + np.array([h[0] + 0.003, h[1] + 0.004, 0.0])  # edge: distance 5 mm (3-4-5)
    c = closest_point(SHARP, x)
    assert c.distance_m == pytest.approx(0.005)
    assert np.allclose(c.normal, [0.6, 0.8, 0.0])
    assert np.allclose(c.point, c0 + [h[0], h[1], 0.0])
    x = c0 - h - np.array([0.002, 0.003, 0.006])  # corner
    c = closest_point(SHARP, x)
    assert c.distance_m == pytest.approx(math.sqrt(0.002**2 + 0.003**2 + 0.006**2))
    assert np.allclose(c.point, c0 - h)


def test_inside_points_take_the_shallowest_face():
    x = np.array([0.0, 0.0, 0.03])  # 4 mm below the +z face, inside the inner box too
    c = closest_point(CUBE, x)
    assert np.allclose(c.normal, [0, 0, 1]) and c.distance_m == pytest.approx(-0.004)
    assert np.allclose(c.point, [0, 0, H[2]])
    c = closest_point(SHARP, SHARP.centres_m[0])  # the centre of a sharp box: finite
    assert np.all(np.isfinite(c.point)) and np.isfinite(c.distance_m) and np.linalg.norm(c.normal) == pytest.approx(1.0)


def test_union_takes_the_nearest_part_and_matches_brute_force():
    # an open cup: floor and two walls
    shape = BoxShape.of([[0, 0, -0.03], [-0.03, 0, 0], [0.03, 0, 0]],
                        [[0.034, 0.034, 0.004], [0.004, 0.034, 0.03], [0.004, 0.034, 0.03]])
    rng = np.random.default_rng(3)
    pts = rng.uniform(-0.08, 0.08, (200, 3))
    c = closest_point(shape, pts)
    # brute force: a dense sample of each part's surface
    grid = np.linspace(-1, 1, 41)
    surf = []
    for cen, h in zip(shape.centres_m, shape.half_m):
        for ax in range(3):
            for s in (-1, 1):
                u, v = np.meshgrid(grid, grid)
                p = np.zeros((u.size, 3))
                others = [a for a in range(3) if a != ax]
                p[:, ax] = s
                p[:, others[0]], p[:, others[1]] = u.ravel(), v.ravel()
                surf.append(cen + p * h)
    surf = np.concatenate(surf)
    outside = c.distance_m > 0
    brute = np.min(np.linalg.norm(pts[outside, None, :] - surf[None], axis=-1), axis=1)
    assert np.allclose(c.distance_m[outside], brute, atol=1.5e-3)  # grid spacing
    assert np.all(np.linalg.norm(c.point - pts, axis=1) >= 0)
    assert np.allclose(np.linalg.norm(c.normal, axis=1), 1.0)


def test_sphere_contacts_in_the_grasp_frame():
    rot = quat_to_matrix(quat_from_axis_angle([1, 2, 3], 0.7))
    pos = np.array([0.004, -0.003, 0.002])
    centres = pos + rot @ np.array([H[0] + 0.0215, 0.003, -0.002])  # in front of the object's +x face
    c = sphere_contacts(CUBE, rot, pos, centres[None, :], 0.0215)
    assert c.distance_m[0] == pytest.approx(0.0, abs=1e-12)
    assert np.allclose(c.normal[0], rot[:, 0])
    assert np.allclose(c.point[0], pos + rot @ np.array([H[0], 0.003, -0.002]))


def test_invalid_shapes_are_refused():
    with pytest.raises(ValueError):
        BoxShape.of([[0, 0, 0]], [[0.01, 0.01, 0.01]], [0.02])
    with pytest.raises(ValueError):
        BoxShape.of([[0, 0, np.nan]], [[0.01, 0.01, 0.01]])
