"""Prior correction: from the class-balanced batches' posterior to the data's own class rates."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from rg_planner.learn.model import LearnedScorer, ModelConfig, ReachabilityNet
from rg_planner.learn.prior import PriorCorrection, from_training_rows, logit
from rg_lab.data.sampling import sample_pairs

SMALL = ModelConfig(n_points=32, point_widths=(8, 16, 16), head_widths=(8,), dropout=0.0)


def _rows():
    # cube: 6 positives / 2 negatives, of which sampled 3 / 2; mug: 2 / 8, all sampled
    objects = np.array(["cube"] * 8 + ["mug"] * 10, dtype=object)
    labels = np.array([1] * 6 + [0] * 2 + [1] * 2 + [0] * 8)
    sampled = np.array([1, 1, 1, 0, 0, 0, 1, 1] + [1] * 10, dtype=bool)
    return objects, labels, sampled


def test_offsets_from_counts_by_hand():
    pc = from_training_rows(*_rows())
    # P = 8 positives, N = 10 negatives; cube: b = (6/8) / (6/8 + 2/10); pi = 3/5
    b_cube = 0.75 / 0.95
    assert pc.batch_rate["cube"] == pytest.approx(b_cube) and pc.natural_rate["cube"] == pytest.approx(0.6)
    assert pc.offsets["cube"] == pytest.approx(math.log(0.6 / 0.4) - math.log(b_cube / (1 - b_cube)))
    b_mug = (2 / 8) / (2 / 8 + 8 / 10)
    assert pc.offsets["mug"] == pytest.approx(math.log(0.2 / 0.8) - math.log(b_mug / (1 - b_mug)))
    # a cloud of no known object: the pooled sampled rate (5 of 15) against the batches' 1/2
    assert pc.default == pytest.approx(math.log(5 / 10)) and pc.offset("prism_w_handle") == pc.default


def test_correction_turns_the_batch_posterior_into_the_natural_one():
    """Bayes with a likelihood ratio L: a network that learned the posterior under the batch
    prior b, corrected, gives the posterior under the natural prior pi."""
    pi, b = 0.12, 0.4
    pc = PriorCorrection({"mug": logit(pi) - logit(b)})
    L = np.array([0.05, 0.5, 1.0, 3.0, 40.0])
    p_batch = b * L / (b * L + 1 - b)
    want = pi * L / (pi * L + 1 - pi)
    np.testing.assert_allclose(pc.apply(p_batch, pc.offset("mug")), want, rtol=1e-9)
    # order within an object is kept
    assert np.all(np.diff(pc.apply_rows(p_batch, ["mug"] * 5)) > 0)


def test_round_trip_and_refusals():
    pc = from_training_rows(*_rows())
    assert PriorCorrection.from_dict(pc.to_dict()) == pc
    assert PriorCorrection.from_dict(None) is None
    with pytest.raises(ValueError):
        PriorCorrection.from_dict({"kind": "platt"})
    objects, labels, sampled = _rows()
    with pytest.raises(ValueError):
        from_training_rows(objects, np.ones_like(labels), sampled)


def test_scorer_applies_the_objects_offset():
    torch.manual_seed(0)
    net = ReachabilityNet(SMALL)
    meta = {"prior_correction": PriorCorrection({"cube": math.log(3.0)}, default=-math.log(2.0)).to_dict()}
    cloud = np.random.default_rng(0).uniform(-0.03, 0.03, size=(100, 3))
    s, g = sample_pairs(np.random.default_rng(1), 20)
    raw = LearnedScorer(net, use_prior=False).score(cloud, s, g)
    sc = LearnedScorer(net, meta=meta)
    lg = lambda p: np.log(p / (1 - p))  # noqa: E731
    np.testing.assert_allclose(lg(sc.score(cloud, s, g, prior_object="cube")) - lg(raw), math.log(3.0), atol=1e-6)
    np.testing.assert_allclose(lg(sc.score(cloud, s, g)) - lg(raw), -math.log(2.0), atol=1e-6)  # unknown cloud


def test_provider_scores_a_known_objects_cloud_with_its_correction():
    from rg_planner.scoring import ScorerProvider

    torch.manual_seed(0)
    meta = {"prior_correction": PriorCorrection({"cube": 1.5}, default=0.0).to_dict()}
    sc = LearnedScorer(ReachabilityNet(SMALL), meta=meta, cloud_provider=lambda n: np.random.default_rng(0).uniform(-0.03, 0.03, (300, 3)))
    provider = ScorerProvider("learned", {"unified": sc}, "unified")
    scoring = provider.for_object("cube")
    s, g = sample_pairs(np.random.default_rng(2), 10)
    np.testing.assert_allclose(scoring.scorer.score(scoring.cloud, s, g),
                               sc.score(scoring.cloud, s, g, prior_object="cube"))
    assert not np.allclose(scoring.scorer.score(scoring.cloud, s, g), sc.score(scoring.cloud, s, g))


def test_fit_temperature_recovers_the_sharpness_of_known_probabilities():
    """Labels drawn from p_true; scores that are p_true with the logit doubled (over-confident)
    are best explained by T = 2, and calibrated scores by T = 1."""
    from rg_planner.learn.prior import fit_temperature

    rng = np.random.default_rng(3)
    z = rng.normal(0.0, 1.5, 40_000)
    y = rng.random(z.size) < 1.0 / (1.0 + np.exp(-z))
    sig = lambda x: 1.0 / (1.0 + np.exp(-x))  # noqa: E731
    assert fit_temperature(sig(2.0 * z), y) == pytest.approx(2.0, rel=0.05)
    assert fit_temperature(sig(z), y) == pytest.approx(1.0, rel=0.05)
    assert fit_temperature(sig(z), np.ones(z.size, bool)) == 1.0  # no negatives: nothing to fit
    with pytest.raises(ValueError):
        fit_temperature(np.array([0.5, np.nan]), np.array([1, 0]))


def test_temperature_keeps_order_and_base_offset_and_round_trips():
    pc = PriorCorrection({"mug": -1.0}, temperature=2.0)
    p = np.array([0.1, 0.4, 0.6, 0.95])
    out = pc.apply(p, pc.offset("mug"))
    assert np.all(np.diff(out) > 0)
    # by hand: sigmoid((logit 0.6 - 1) / 2)
    assert out[2] == pytest.approx(1.0 / (1.0 + math.exp(-(math.log(0.6 / 0.4) - 1.0) / 2.0)))
    assert PriorCorrection.from_dict(pc.to_dict()) == pc
    with pytest.raises(ValueError):
        PriorCorrection({}, temperature=0.0)
    # sidecars written before temperatures existed load with T = 1
    d = pc.to_dict()
    d.pop("temperature")
    assert PriorCorrection.from_dict(d).temperature == 1.0
