"""Object-centre estimate: the sphere through four roller centres and its fallbacks."""

from __future__ import annotations

import numpy as np
import pytest

from rg_controller.core import SphereFitStatus, fit_sphere

from ._support import random_unit


def _flatness(points: np.ndarray) -> float:
    s = np.linalg.svd(points - points.mean(axis=0), compute_uv=False)
    return s[-1] / s[0]


def test_recovers_a_known_sphere():
    rng = np.random.default_rng(10)
    checked = 0
    for _ in range(300):
        centre = rng.uniform(-0.05, 0.05, 3)
        radius = rng.uniform(0.02, 0.1)
        points = centre + radius * random_unit(rng, 4)
        if _flatness(points) < 0.05:
            continue  # near-coplanar draws belong to the fallback tests
        fit = fit_sphere(points)
        assert fit.status is SphereFitStatus.EXACT
        np.testing.assert_allclose(fit.centre, centre, atol=1e-9)
        assert fit.radius_m == pytest.approx(radius, abs=1e-9)
        checked += 1
    assert checked > 200


def _circle(rng, n=4):
    centre = rng.uniform(-0.05, 0.05, 3)
    normal = random_unit(rng)
    e1 = np.cross(normal, random_unit(rng))
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(normal, e1)
    rho = rng.uniform(0.03, 0.07)
    ang = rng.uniform(0, 2 * np.pi, n)
    pts = centre + rho * (np.outer(np.cos(ang), e1) + np.outer(np.sin(ang), e2))
    return centre, normal, rho, pts


def test_coplanar_points_without_prior_give_the_circumcircle():
    rng = np.random.default_rng(11)
    for _ in range(50):
        centre, _, rho, pts = _circle(rng)
        fit = fit_sphere(pts)
        assert fit.status is SphereFitStatus.COPLANAR
        np.testing.assert_allclose(fit.centre, centre, atol=1e-9)
        assert fit.radius_m == pytest.approx(rho, abs=1e-9)


def test_coplanar_points_with_prior_take_the_sphere_nearest_the_prior():
    rng = np.random.default_rng(12)
    for _ in range(50):
        centre, normal, _, pts = _circle(rng)
        prior = centre + rng.normal(scale=0.03, size=3)
        fit = fit_sphere(pts, prior=prior)
        assert fit.status is SphereFitStatus.COPLANAR
        expected = centre + ((prior - centre) @ normal) * normal  # foot of the prior on the axis
        np.testing.assert_allclose(fit.centre, expected, atol=1e-9)
        np.testing.assert_allclose(np.linalg.norm(pts - fit.centre, axis=1), fit.radius_m, atol=1e-9)


def test_near_coplanar_points_use_the_fallback_and_stay_close():
    rng = np.random.default_rng(13)
    for _ in range(50):
        centre, _, _, pts = _circle(rng)
        pts = pts + 1e-9 * rng.normal(size=pts.shape)
        fit = fit_sphere(pts, max_condition=1e4)
        assert fit.status is SphereFitStatus.COPLANAR
        np.testing.assert_allclose(fit.centre, centre, atol=1e-6)


def test_huge_sphere_is_rejected():
    # four points on a 5 m sphere (a slightly bulged, nearly flat patch): not a grasp
    rng = np.random.default_rng(14)
    dirs = np.array([0, 0, 1.0]) + 0.01 * rng.normal(size=(4, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    pts = 5.0 * dirs - [0, 0, 5.0]
    fit = fit_sphere(pts, max_condition=1e12, max_radius_m=0.25)
    assert fit.status is SphereFitStatus.COPLANAR
    assert fit.radius_m < 0.25


def test_collinear_and_coincident_points_are_degenerate():
    line = np.array([[0, 0, 0], [0.01, 0, 0], [0.02, 0, 0], [0.05, 0, 0]], dtype=float)
    prior = np.array([0.0, 0.01, 0.02])
    fit = fit_sphere(line, prior=prior)
    assert fit.status is SphereFitStatus.DEGENERATE
    np.testing.assert_allclose(fit.centre, prior)
    fit = fit_sphere(line)
    np.testing.assert_allclose(fit.centre, line.mean(axis=0))
    same = np.tile([0.01, 0.02, 0.03], (4, 1))
    for prior in (None, np.array([np.nan, 0, 0]), np.zeros(3)):
        fit = fit_sphere(same, prior=prior)
        assert fit.status is SphereFitStatus.DEGENERATE
        assert np.all(np.isfinite(fit.centre)) and np.isfinite(fit.radius_m)
