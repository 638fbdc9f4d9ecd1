"""Eqs. 2-4: the rolling direction and the non-orthogonal projection of the contact velocity."""

from __future__ import annotations

import numpy as np
import pytest

from rg_controller.core import ControllerConfig, project, rolling_direction

from ._support import random_unit

CFG = ControllerConfig()


def test_rolling_direction_is_tangent_and_spans_the_contact_velocity():
    rng = np.random.default_rng(20)
    n = 2000
    u_b, n_c = random_unit(rng, n), random_unit(rng, n)
    v_c = rng.normal(scale=1e-3, size=(n, 3))
    keep = np.abs(np.einsum("ij,ij->i", u_b, n_c)) > 0.2  # u_b not (nearly) in the contact plane
    u_b, n_c, v_c = u_b[keep], n_c[keep], v_c[keep]
    u_r = rolling_direction(u_b, v_c, n_c, CFG)
    np.testing.assert_allclose(np.linalg.norm(u_r, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.einsum("ij,ij->i", u_r, n_c), 0.0, atol=1e-12)  # in the contact plane
    alpha, beta = project(v_c, u_b, u_r, CFG.projection_min_det)
    recon = alpha[:, None] * u_b + beta[:, None] * u_r
    np.testing.assert_allclose(recon, v_c, atol=1e-12)


def test_projection_recovers_known_coefficients_for_non_orthogonal_pairs():
    rng = np.random.default_rng(21)
    n = 2000
    u_b, u_r = random_unit(rng, n), random_unit(rng, n)
    keep = np.abs(np.einsum("ij,ij->i", u_b, u_r)) < 0.99
    u_b, u_r = u_b[keep], u_r[keep]
    a, b = rng.normal(size=len(u_b)), rng.normal(size=len(u_b))
    v = a[:, None] * u_b + b[:, None] * u_r
    alpha, beta = project(v, u_b, u_r, CFG.projection_min_det)
    np.testing.assert_allclose(alpha, a, atol=1e-9)
    np.testing.assert_allclose(beta, b, atol=1e-9)


def test_orthogonal_case_is_the_plain_dot_product():
    u_b, u_r = np.array([[0.0, 0, 1]]), np.array([[1.0, 0, 0]])
    alpha, beta = project(np.array([[0.3, 0.5, -0.2]]), u_b, u_r, CFG.projection_min_det)
    assert (alpha[0], beta[0]) == pytest.approx((-0.2, 0.3))


def test_degenerate_pairs_stay_finite():
    u_b = np.array([[0, 0, 1.0], [1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]])
    n_c = np.array([[0, 0, 1.0], [0, 0, 1.0], [0, 0, 1.0], [1.0, 0, 0]])
    v_c = np.array([[0, 0, 1e-3], [1e-3, 0, 1e-4], [0, 0, 0], [0, 0, 1e-3]])
    # v_c parallel to u_b; u_b tangent (u_r would be parallel to u_b); zero v_c; v_c parallel to u_b
    u_r = rolling_direction(u_b, v_c, n_c, CFG)
    alpha, beta = project(v_c, u_b, u_r, CFG.projection_min_det)
    assert np.all(np.isfinite(u_r)) and np.all(np.isfinite(alpha)) and np.all(np.isfinite(beta))
    np.testing.assert_allclose(np.einsum("ij,ij->i", u_r, n_c), 0.0, atol=1e-12)
    assert alpha[0] == pytest.approx(1e-3) and beta[0] == pytest.approx(0.0, abs=1e-15)
    assert abs(alpha[1]) <= 1.01e-3 and abs(beta[1]) <= 1.01e-3  # bounded, not blown up
    near = project(np.array([[1e-3, 0, 0]]), np.array([[1.0, 0, 0]]), np.array([[1.0, 1e-6, 0]]), CFG.projection_min_det)
    assert np.all(np.isfinite(near)) and abs(near[0][0]) == pytest.approx(1e-3)
