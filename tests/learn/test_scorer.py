"""LearnedScorer is the planner's Scorer; the registry finds and loads model files."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from rg_common.geometry import Pose, quat_from_axis_angle
from rg_planner.core import PlannerConfig, Scorer, plan
from rg_planner.learn import registry
from rg_planner.learn.model import (
    LearnedScorer,
    ModelConfig,
    ReachabilityNet,
    save_model,
)
from rg_lab.data.sampling import sample_pairs

SMALL = ModelConfig(n_points=32, point_widths=(8, 16, 16), head_widths=(8,))


def _scorer(**kw) -> LearnedScorer:
    torch.manual_seed(0)
    return LearnedScorer(ReachabilityNet(SMALL), **kw)


def _cloud(n=300, seed=0):
    return np.random.default_rng(seed).uniform(-0.03, 0.03, size=(n, 3))


def test_is_a_planner_scorer():
    assert isinstance(_scorer(), Scorer)


def test_scores_are_probabilities_per_pair():
    sc = _scorer(batch_size=7)
    s, g = sample_pairs(np.random.default_rng(1), 50)
    out = sc.score(_cloud(), s, g)
    assert out.shape == (50,) and out.dtype == np.float64
    assert np.all((out >= 0) & (out <= 1))
    # chunking does not change the answer; the order of pairs is kept
    big = _scorer(batch_size=1000).score(_cloud(), s, g)
    assert np.allclose(out, big, atol=1e-6)
    assert np.allclose(sc.score(_cloud(), s[::-1], g[::-1]), out[::-1], atol=1e-6)
    assert sc.score(_cloud(), s[:0], g[:0]).shape == (0,)
    # any point count in, resampled to the model's
    assert sc.score(_cloud(20000, 2), s[:3], g[:3]).shape == (3,)
    assert sc.score(_cloud(10, 3), s[:3], g[:3]).shape == (3,)


def test_bad_input_is_refused():
    sc = _scorer()
    s, g = sample_pairs(np.random.default_rng(2), 4)
    with pytest.raises(ValueError):
        sc.score(_cloud(), s[:, :6], g[:, :6])
    with pytest.raises(ValueError):
        sc.score(_cloud(), s, g[:3])
    bad = s.copy()
    bad[0, 0] = np.inf
    with pytest.raises(ValueError):
        sc.score(_cloud(), bad, g)
    with pytest.raises(ValueError):
        sc.score(np.zeros((5, 2)), s, g)


def test_cloud_cache_and_names():
    calls = []

    def provider(name):
        calls.append(name)
        return _cloud(500, len(calls))

    sc = _scorer(cloud_provider=provider)
    c = _cloud()
    assert sc.prepare(c) is sc.prepare(c.copy()), "cached by content"
    assert sc.prepare(c) is not sc.prepare(_cloud(seed=9))
    s, g = sample_pairs(np.random.default_rng(3), 5)
    a = sc.score("cube", s, g)
    b = sc.score("cube", s, g)
    assert calls == ["cube"] and np.array_equal(a, b)
    assert sc.prepare("cube").shape == (SMALL.n_points, 3)


def test_plans_with_the_planner():
    sc = _scorer()
    start = Pose.of((0, 0, 0), (1, 0, 0, 0))
    goal = Pose.of((0.005, 0, 0), quat_from_axis_angle((0, 0, 1), 0.5))
    res = plan(start, goal, sc, _cloud(), PlannerConfig(restarts=1, robust_copies=0, max_iterations=5), seed=0)
    assert res.scorer_calls > 0


def test_registry(tmp_path, monkeypatch):
    monkeypatch.setenv(registry.ENV_MODELS, str(tmp_path))
    before = set(registry.available_models())
    torch.manual_seed(0)
    save_model(tmp_path / "scratch_model.pt", ReachabilityNet(SMALL), {"target": "unified"})
    (tmp_path / "scratch_model.json").write_text('{"metrics": {"auc": 0.5}}')
    assert set(registry.available_models()) - before == {"scratch_model"}
    sc = registry.load_scorer("scratch_model")
    assert isinstance(sc, Scorer) and sc.name == "scratch_model" and sc.meta == {"target": "unified"}
    assert registry.model_info("scratch_model") == {"metrics": {"auc": 0.5}}
    assert registry.model_for_object("mug") in ("mug", "unified")
    assert isinstance(registry.load_scorer(str(tmp_path / "scratch_model.pt")), LearnedScorer)
    with pytest.raises(KeyError):
        registry.load_scorer("no_such_model")
    with pytest.raises(KeyError):
        registry.model_path("../unified")
