"""The PointNet classifier: probabilities, invariance to point order and to object symmetry,
the fast eval path, sizes, model files, farthest-point sampling."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from rg_common.objects import OBJECTS
from rg_planner.learn.model import (
    ModelConfig,
    ReachabilityNet,
    farthest_point_sample,
    load_model,
    pair_features,
    parameter_count,
    pool_points_eval,
    pool_points_train,
    save_model,
)
from rg_lab.data.sampling import sample_pairs
from rg_lab.data.symmetry import augment_pair, symmetry_group

from ._clouds import box_surface

SMALL = ModelConfig(n_points=64, point_widths=(16, 32, 32), head_widths=(16, 8), dropout=0.0)  # deterministic in train mode


def _inputs(n=12, p=64, seed=0):
    rng = np.random.default_rng(seed)
    cloud = rng.uniform(-0.03, 0.03, size=(p, 3))
    s, g = sample_pairs(rng, n)
    return cloud, s, g


def _t(x):
    return torch.as_tensor(np.asarray(x), dtype=torch.float32)


def _warm(model, cloud, s, g, steps=3):
    """A few training-mode passes so batch-norm running statistics are not the defaults."""
    model.train()
    with torch.no_grad():
        for _ in range(steps):
            model(_t(cloud), _t(s), _t(g))
    model.eval()


@pytest.mark.parametrize("cfg", [SMALL, ModelConfig(n_points=64, pooling="mean", pose_features=False, dropout=0.0)])
def test_probabilities_and_point_order_invariance(cfg):
    torch.manual_seed(0)
    model = ReachabilityNet(cfg)
    cloud, s, g = _inputs()
    _warm(model, cloud, s, g)
    perm = np.random.default_rng(1).permutation(len(cloud))
    with torch.no_grad():
        p = model.probability(_t(cloud), _t(s), _t(g))
        p_perm = model.probability(_t(cloud[perm]), _t(s), _t(g))
        # per-row clouds, each permuted differently
        rows = np.stack([cloud[np.random.default_rng(k).permutation(len(cloud))] for k in range(len(s))])
        p_rows = model.probability(_t(rows), _t(s), _t(g))
    assert p.shape == (len(s),)
    assert torch.all((p >= 0) & (p <= 1))
    assert torch.allclose(p, p_perm, atol=1e-5) and torch.allclose(p, p_rows, atol=1e-5)
    # training mode (batch statistics) is order invariant too
    model.train()
    with torch.no_grad():
        assert torch.allclose(model(_t(cloud), _t(s), _t(g)), model(_t(cloud[perm]), _t(s), _t(g)), atol=1e-4)


def test_fast_eval_path_equals_plain_path():
    torch.manual_seed(1)
    model = ReachabilityNet(ModelConfig(n_points=64))
    cloud, s, g = _inputs(n=40)
    _warm(model, cloud, s, g)
    feats, _ = pair_features(_t(cloud), _t(s), _t(g), True)
    with torch.no_grad():
        fast = pool_points_eval(model.folded_point_layers(), feats, True)
        for bn in model.point_norms:  # the training path with eval-mode batch norm
            bn.eval()
        plain = pool_points_train(model.point_layers, model.point_norms, feats, True)
    assert torch.allclose(fast, plain, atol=1e-5)


def test_symmetric_cloud_makes_the_model_symmetry_invariant():
    """With a cloud that is exactly symmetric, augmented pairs are the same input up to point
    order, so even an untrained network scores them identically."""
    torch.manual_seed(2)
    cloud = box_surface(OBJECTS["cube"].size_m, 0.01)
    model = ReachabilityNet(ModelConfig(n_points=len(cloud)))
    _, s, g = _inputs(n=8, seed=3)
    _warm(model, cloud, s, g)
    with torch.no_grad():
        p = model.probability(_t(cloud), _t(s), _t(g))
        for e in symmetry_group("cube"):
            s2, g2 = augment_pair(s, g, e)
            assert torch.allclose(model.probability(_t(cloud), _t(s2), _t(g2)), p, atol=1e-5)


def test_pose_features_are_invariant_under_augmentation():
    cloud, s, g = _inputs(n=10, seed=4)
    _, pose = pair_features(_t(cloud), _t(s), _t(g), True)
    for e in symmetry_group("cube"):
        s2, g2 = augment_pair(s, g, e)
        _, pose2 = pair_features(_t(cloud), _t(s2), _t(g2), True)
        assert torch.allclose(pose, pose2, atol=1e-5)


def test_per_point_features_are_the_posed_recentred_cloud():
    cloud, s, g = _inputs(n=3, p=20, seed=5)
    feats, _ = pair_features(torch.as_tensor(cloud), torch.as_tensor(s), torch.as_tensor(g), False)
    from rg_planner.learn.model import INPUT_SCALE_M
    from rg_common.quat import quat_to_matrix_many

    c = cloud.mean(axis=0)
    for k in range(3):
        ra, rb = quat_to_matrix_many(s[k, 3:]), quat_to_matrix_many(g[k, 3:])
        want = np.concatenate([(cloud - c) @ ra.T, (cloud - c) @ rb.T,
                               np.tile(s[k, :3] + ra @ c, (20, 1)), np.tile(g[k, :3] + rb @ c, (20, 1))], axis=1)
        assert np.allclose(feats[k].numpy() * INPUT_SCALE_M, want, atol=1e-9)


def test_sizes(tmp_path):
    paper = ReachabilityNet(ModelConfig.paper())
    # 12->64->128->256 (+ batch norm), 448 -> 128 -> 64 -> 1
    conv = (12 * 64 + 64) + (64 * 128 + 128) + (128 * 256 + 256) + 2 * (64 + 128 + 256)
    head = (448 * 128 + 128) + (128 * 64 + 64) + (64 + 1)
    assert parameter_count(paper) == conv + head
    ours = ReachabilityNet(ModelConfig())
    assert parameter_count(ours) == conv + ((2 * 448 + 16) * 128 + 128) + (128 * 64 + 64) + 65
    path = save_model(tmp_path / "m.pt", ours)
    assert path.stat().st_size < 1_000_000  # well under the 5 MB budget


def test_model_file_round_trip(tmp_path):
    torch.manual_seed(3)
    model = ReachabilityNet(SMALL)
    cloud, s, g = _inputs()
    _warm(model, cloud, s, g)
    path = save_model(tmp_path / "m.pt", model, {"metrics": {"auc": 0.9}})
    loaded, meta = load_model(path)
    assert meta == {"metrics": {"auc": 0.9}} and loaded.config == SMALL and not loaded.training
    with torch.no_grad():
        assert torch.equal(loaded(_t(cloud), _t(s), _t(g)), model(_t(cloud), _t(s), _t(g)))
    (tmp_path / "bad.pt").write_bytes(b"nope")
    with pytest.raises(Exception):  # noqa: B017 - whatever torch.load raises for a non-zip file
        load_model(tmp_path / "bad.pt")
    torch.save({"format": "something else"}, tmp_path / "other.pt")
    with pytest.raises(ValueError):
        load_model(tmp_path / "other.pt")


def test_farthest_point_sampling():
    rng = np.random.default_rng(0)
    cloud = box_surface((0.08, 0.1, 0.06), 0.004)
    cloud = cloud + rng.normal(0, 1e-5, size=cloud.shape)  # no exact distance ties
    sub = farthest_point_sample(cloud, 100)
    assert sub.shape == (100, 3)
    assert all(np.any(np.all(cloud == q, axis=1)) for q in sub), "a subset of the input points"
    assert len(np.unique(sub, axis=0)) == 100
    # independent of the input order
    perm = rng.permutation(len(cloud))
    assert np.array_equal(np.sort(farthest_point_sample(cloud[perm], 100), axis=0), np.sort(sub, axis=0))
    # covers the surface better than a random subset: smaller largest gap
    def gap(s):
        d = np.sqrt(((cloud[:, None] - s[None]) ** 2).sum(-1)).min(1)
        return d.max()
    assert gap(sub) < 0.7 * gap(cloud[rng.choice(len(cloud), 100, replace=False)])
    # fewer points than asked: all kept, the rest repeated
    few = farthest_point_sample(cloud[:10], 25)
    assert few.shape == (25, 3) and len(np.unique(few, axis=0)) == 10
    with pytest.raises(ValueError):
        farthest_point_sample(np.zeros((0, 3)), 5)
    with pytest.raises(ValueError):
        farthest_point_sample(np.full((4, 3), np.nan), 2)
