"""The palm's Sarrus linkage: closed forms, inverse, Jacobian, optimisation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rg_common import hand
from rg_common import linkage as lk
from rg_lab.studies import linkage_opt as opt


def test_symmetric_limb_matches_the_textbook_closed_form():
    # a = b, e = 0: the knee is the apex of an isosceles triangle, z = 2 a sin t
    L = lk.Linkage(0.03, 0.03, 0.0, 0.1)
    t = np.linspace(0.1, 1.4, 50)
    np.testing.assert_allclose(L.height(t), 2 * 0.03 * np.sin(t), atol=1e-12)
    np.testing.assert_allclose(L.height_rate(t), 2 * 0.03 * np.cos(t), atol=1e-12)


@pytest.mark.parametrize("params", [(0.02267, 0.02318, 0.0, 0.0), (0.035, 0.035, 0.004, 0.2), (0.03, 0.035, -0.006, 0.3)])
def test_link_lengths_are_preserved_and_inverse_round_trips(params):
    L = lk.Linkage(*params)
    t = np.linspace(L.t_low_rad, L.t_high_rad, 40)
    z = L.height(t)
    knee = L.knee(t)
    np.testing.assert_allclose(np.linalg.norm(knee, axis=1), L.a_m, atol=1e-12)
    np.testing.assert_allclose(np.hypot(L.e_m - knee[:, 0], z - knee[:, 1]), L.b_m, atol=1e-12)
    np.testing.assert_allclose(L.angle_at_height(z), t, atol=1e-9)
    h = L.slide(t)
    np.testing.assert_allclose(L.input_angle(h), t, atol=1e-9)
    assert L.slide(L.t_low_rad) == pytest.approx(hand.PALM_LIMIT_M[0])
    assert L.slide(L.t_high_rad) == pytest.approx(hand.PALM_LIMIT_M[1])


def test_jacobian_matches_finite_differences():
    L = lk.PALM_LINKAGE
    t = np.linspace(L.t_low_rad + 0.01, L.t_high_rad - 0.01, 30)
    eps = 1e-6
    fd = (L.slide(t + eps) - L.slide(t - eps)) / (2 * eps)
    np.testing.assert_allclose(L.jacobian(t), fd, rtol=1e-6, atol=1e-9)
    # inverse Jacobian = 1 / Jacobian
    h = L.slide(t)
    fdi = (L.input_angle(h + 1e-7) - L.input_angle(h - 1e-7)) / 2e-7
    np.testing.assert_allclose(fdi, 1 / L.jacobian(t), rtol=1e-5)


def test_palm_linkage_is_feasible_and_folds_flat():
    L = lk.PALM_LINKAGE
    assert opt.feasible(L)
    assert L.z_low_m <= lk.FOLD_HEIGHT_MAX_M
    assert L.t_high_rad < math.pi / 2
    assert np.all(L.jacobian(np.linspace(L.t_low_rad, L.t_high_rad, 50)) > 0), "monotonic over the stroke"


@pytest.mark.slow
def test_optimiser_finds_no_better_than_the_used_linkage_by_more_than_rounding():
    best = opt.optimise(starts=4, seed=0)
    assert opt.feasible(best)
    assert best.footprint_m() <= lk.PALM_LINKAGE.footprint_m() + 1e-9
    assert lk.PALM_LINKAGE.footprint_m() - best.footprint_m() < 1e-4
    # the optimum is much smaller than a naive design (a = b = 30 mm, no offset, from 10 deg)
    naive = lk.Linkage(0.03, 0.03, 0.0, math.radians(10))
    assert best.footprint_m() < 0.8 * naive.footprint_m()


def test_quantised_slide_is_within_one_tick():
    L = lk.PALM_LINKAGE
    for h in np.linspace(-0.02, 0.02, 41):
        q = lk.quantise_slide(L, float(h))
        t = float(L.input_angle(h))
        assert abs(q - h) <= abs(float(L.jacobian(t))) * lk.TICK_RAD * 0.5 + 1e-9
