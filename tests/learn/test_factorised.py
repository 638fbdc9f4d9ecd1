"""The planner's fast scoring path (issue 20): the first point layer factorised per pose gives the
network's own probabilities; subnormal weights are zeroed at load."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from rg_planner.learn import registry
from rg_planner.learn.model import (
    FactorisedNet,
    LearnedScorer,
    ModelConfig,
    ReachabilityNet,
    configure_inference,
    load_model,
    save_model,
    zero_subnormals,
)
from rg_lab.data.sampling import PairSamplingConfig, sample_pairs


def _t(x):
    return torch.as_tensor(np.asarray(x), dtype=torch.float32)


def _random_batch_norm(model: ReachabilityNet, seed: int) -> None:
    """Non-trivial eval-mode batch norm (the defaults, mean 0 / var 1, would hide a folding error)."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for bn in model.point_norms:
            bn.running_mean.copy_(torch.randn(bn.num_features, generator=g))
            bn.running_var.copy_(torch.rand(bn.num_features, generator=g) + 0.5)
            bn.weight.copy_(torch.randn(bn.num_features, generator=g))
            bn.bias.copy_(torch.randn(bn.num_features, generator=g))


@pytest.mark.parametrize("cfg", [ModelConfig(n_points=64), ModelConfig(n_points=48, pooling="mean", pose_features=False),
                                 ModelConfig(n_points=32, point_widths=(8, 16), head_widths=(8,))])
def test_factorised_probabilities_equal_the_network(cfg):
    torch.manual_seed(3)
    model = ReachabilityNet(cfg)
    _random_batch_norm(model, 4)
    model.eval()
    rng = np.random.default_rng(5)
    cloud = rng.uniform(-0.04, 0.04, size=(cfg.n_points, 3)) + 0.004  # off-centre: c != 0 matters
    s, g = sample_pairs(rng, 300)
    fast = FactorisedNet(model)
    with torch.no_grad():
        # a fresh network's logits hardly vary: scale and shift its last layer so that they
        # spread over a few units around 0 (probabilities over (0, 1))
        raw = model(_t(cloud), _t(s), _t(g)).numpy()
        raw_got = fast.logits(_t(cloud), _t(s), _t(g)).numpy()
        k = 2.0 / float(raw.std())
        model.head[-1].weight.mul_(k)
        model.head[-1].bias.mul_(k).sub_(k * float(np.median(raw)))
        want = model(_t(cloud), _t(s), _t(g)).numpy()
        got = fast.logits(_t(cloud), _t(s), _t(g)).numpy()
        p_want = model.probability(_t(cloud), _t(s), _t(g)).numpy()
        p_got = fast.probability(_t(cloud), _t(s), _t(g)).numpy()
    assert want.std() > 1.0 and p_want.std() > 0.1  # they vary: a constant network would pass anything
    # the fresh network: equal far below the spread of its logits
    assert np.abs(raw_got - raw).max() < 1e-5 and np.abs(raw_got - raw).max() < 1e-3 * raw.std()
    # amplified k times (float32 rounding of the hidden layers with it): still equal to 1e-5 relative
    np.testing.assert_allclose(got, want, atol=1e-5 * k, rtol=0)
    np.testing.assert_allclose(p_got, p_want, atol=1e-5 * k / 4, rtol=0)  # |dp| <= |dlogit| / 4


def test_factorised_net_follows_weight_changes_and_refuses_train_mode():
    torch.manual_seed(0)
    model = ReachabilityNet(ModelConfig(n_points=32)).eval()
    fast = FactorisedNet(model)
    rng = np.random.default_rng(0)
    cloud, (s, g) = rng.uniform(-0.03, 0.03, (32, 3)), sample_pairs(rng, 20)
    with torch.no_grad():
        before = fast.probability(_t(cloud), _t(s), _t(g))
        model.point_layers[0].weight.mul_(-2.0)  # the folded copy must be refreshed
        want = model.probability(_t(cloud), _t(s), _t(g))
        after = fast.probability(_t(cloud), _t(s), _t(g))
    assert not torch.allclose(before, after, atol=1e-3)
    assert torch.allclose(after, want, atol=1e-5)
    model.train()
    with pytest.raises(RuntimeError):
        fast.probability(_t(cloud), _t(s), _t(g))


def test_shipped_unified_model_scores_equal_uncached_within_1e5():
    if "unified" not in registry.available_models():
        pytest.skip("no shipped unified model")
    fast = registry.load_scorer("unified")
    plain = registry.load_scorer("unified", factorised=False)
    assert fast.factorised and not plain.factorised
    rng = np.random.default_rng(7)
    s, g = sample_pairs(rng, 200)
    s2, g2 = sample_pairs(rng, 200, PairSamplingConfig(max_rel_rot_rad=np.radians(25.0)))  # planner-like edges
    for obj in ("cube", "mug"):
        a = fast.score(obj, np.vstack([s, s2]), np.vstack([g, g2]))
        b = plain.score(obj, np.vstack([s, s2]), np.vstack([g, g2]))
        np.testing.assert_allclose(a, b, atol=1e-5, rtol=0)


def test_zero_subnormals_and_load_model(tmp_path):
    # an in-process planner test before this one may have turned on flushing (the service does):
    # then the subnormals below would be stored as 0 already
    torch.set_flush_denormal(False)
    torch.manual_seed(0)
    model = ReachabilityNet(ModelConfig(n_points=16, point_widths=(8,), head_widths=(4,)))
    with torch.no_grad():
        model.head[0].weight[0, :3] = torch.tensor([1e-40, -3e-39, 2e-38])  # two subnormal, one normal
    sd = {k: v.clone() for k, v in model.state_dict().items()}
    assert zero_subnormals(sd) == 2
    w = sd["head.0.weight"][0, :3]
    assert w[0] == 0 and w[1] == 0 and w[2] == pytest.approx(2e-38, rel=1e-6)
    path = save_model(tmp_path / "m.pt", model)
    loaded, _ = load_model(path)
    assert int(((loaded.head[0].weight != 0) & (loaded.head[0].weight.abs() < 1.1754944e-38)).sum()) == 0
    assert zero_subnormals({"steps": torch.tensor([3])}) == 0  # integer buffers are left alone


def test_configure_inference_refuses_bad_thread_counts():
    for bad in (0, -1, 1.5, True, "2"):
        with pytest.raises(ValueError):
            configure_inference(bad)


def test_learned_scorer_factorised_flag():
    torch.manual_seed(2)
    net = ReachabilityNet(ModelConfig(n_points=32)).eval()
    _random_batch_norm(net, 1)
    rng = np.random.default_rng(1)
    cloud = rng.uniform(-0.03, 0.03, (200, 3))
    s, g = sample_pairs(rng, 64)
    a = LearnedScorer(net, batch_size=10).score(cloud, s, g)
    b = LearnedScorer(net, batch_size=64, factorised=False).score(cloud, s, g)
    np.testing.assert_allclose(a, b, atol=1e-5, rtol=0)


@pytest.mark.slow
def test_planner_with_the_shipped_model_unchanged_by_the_speed_ups():
    """The 90 degree cube query with the unified model: the fast scorer and the planner's
    scoring shortcuts give the path, scores and restart choice of the plain scorer and plain
    scoring (Algorithm 1 unchanged), with fewer pairs."""
    import dataclasses
    import math

    from rg_common.geometry import Pose
    from rg_planner.core import PlannerConfig, plan

    if "unified" not in registry.available_models():
        pytest.skip("no shipped unified model")
    fast = registry.load_scorer("unified")
    plain = registry.load_scorer("unified", factorised=False)
    start = Pose.of([0, 0, 0], [1, 0, 0, 0])
    goal = Pose.of([0.004, -0.003, 0.002], [math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4)])
    cfg = dataclasses.replace(PlannerConfig(), restarts=4, direct_connect_first=False, shortcut=False,
                              midpoint_candidates=0, cut_at_first_failure=True)
    ref_cfg = dataclasses.replace(cfg, batch_directions=False, first_steps=None, reuse_scores=False, robust_pruning=False)
    for seed in (0, 1):
        a = plan(start, goal, fast, "cube", cfg, seed=seed)
        b = plan(start, goal, plain, "cube", ref_cfg, seed=seed)
        assert a.found and a.best_restart == b.best_restart and a.iterations == b.iterations and a.nodes == b.nodes
        np.testing.assert_allclose([[*w.position, *w.quat] for w in a.waypoints],
                                   [[*w.position, *w.quat] for w in b.waypoints], atol=1e-12)
        np.testing.assert_allclose(a.edge_scores, b.edge_scores, atol=1e-5)
        # how many fewer depends on the model (the planner-edge models connect this query within
        # a few expansions, the old ones needed many); the share is tested on synthetic scorers
        # (tests/planner/test_rrt.py::test_scoring_shortcuts_change_pairs_not_results)
        assert a.pairs_scored < b.pairs_scored
