"""Training: AUC, leak-free split, and the whole pipeline learning a known labelling."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from rg_planner.learn import registry
from rg_lab.data.dataset import (
    PairTable,
    ShardMeta,
    episode_ids,
    read_dataset,
    write_shard,
)
import torch
from rg_planner.learn.model import ModelConfig, load_model
from rg_common.quat import quat_angle_many
from rg_lab.data.sampling import rebalance_pairs, sample_pairs, shard_rng
from rg_lab.train.train import (
    TrainConfig,
    evaluate,
    main,
    roc_auc,
    split_by_group,
    train,
)

from ._clouds import box_surface

PHYSICS = {"timestep_s": 0.0002, "substeps": 50}
THRESHOLD_RAD = math.radians(60.0)


def _brute_auc(y, s):
    pos, neg = s[y == 1], s[y == 0]
    diff = pos[:, None] - neg[None, :]
    return float(np.mean((diff > 0) + 0.5 * (diff == 0)))


def test_auc_matches_the_pairwise_definition():
    rng = np.random.default_rng(0)
    for _ in range(5):
        y = rng.integers(0, 2, 300)
        s = np.round(rng.normal(size=300) + y, 1)  # with ties
        assert roc_auc(y, s) == pytest.approx(_brute_auc(y, s), abs=1e-12)
    y = np.array([0, 0, 1, 1])
    assert roc_auc(y, np.array([0.1, 0.2, 0.3, 0.4])) == 1.0
    assert roc_auc(y, np.array([0.4, 0.3, 0.2, 0.1])) == 0.0
    assert roc_auc(y, np.full(4, 0.5)) == 0.5
    assert math.isnan(roc_auc(np.ones(3), np.arange(3)))
    m = evaluate(y, np.array([0.1, 0.8, 0.7, 0.9]), np.array(["a", "a", "b", "b"]))
    assert (m["tp"], m["fp"], m["fn"], m["tn"]) == (2, 1, 0, 1)
    assert m["precision"] == pytest.approx(2 / 3) and m["recall"] == 1.0 and m["accuracy"] == 0.75
    assert m["precision@0.75"] == 0.5 and m["recall@0.75"] == 0.5 and set(m["per_object"]) == {"a", "b"}


def _rebalanced_table(n=300, seed=0):
    rng = np.random.default_rng(seed)
    s, g = sample_pairs(rng, n)
    base = PairTable.build("cube", s, g, rng.integers(0, 2, n), episode_ids=episode_ids(0, n))
    pos = np.flatnonzero(base.label == 1)
    s2, g2, parent = rebalance_pairs(rng, s[pos], g[pos], 2)
    reb = PairTable.build("cube", s2, g2, rng.integers(0, 2, len(s2)), episode_ids=episode_ids(1, len(s2)),
                          parent_episode=base.episode_id[pos][parent], source="rebalanced")
    mug = PairTable.build("mug", s, g, base.label, episode_ids=episode_ids(0, n))  # same ids, other object
    return PairTable.concat([base, reb, mug])


def test_split_has_no_leakage():
    t = _rebalanced_table()
    groups = t.group_keys()
    train_rows, val_rows = split_by_group(groups, 0.1, seed=0)
    assert len(train_rows) + len(val_rows) == len(t) and not set(train_rows) & set(val_rows)
    # no episode (nor the parent of a rebalanced row) on both sides
    assert not set(groups[train_rows]) & set(groups[val_rows])
    tr_eps = {(o, e) for o, e in zip(t.object[train_rows], t.episode_id[train_rows])}
    va_roots = {(o, p if p >= 0 else e) for o, e, p in zip(t.object[val_rows], t.episode_id[val_rows], t.parent_episode[val_rows])}
    assert not tr_eps & va_roots
    # about 10 % of the pose pairs; deterministic per seed, different across seeds
    n_groups = len(set(groups))
    assert abs(len(set(groups[val_rows])) - 0.1 * n_groups) <= 1
    again = split_by_group(groups, 0.1, seed=0)
    assert np.array_equal(again[1], val_rows)
    assert not np.array_equal(split_by_group(groups, 0.1, seed=1)[1], val_rows)
    with pytest.raises(ValueError):
        split_by_group(groups, 0.0, 0)


def _synthetic(folder, n, seed, shard=0):
    """Pairs of the rectangular box labelled by a known rule: relative rotation < 60 deg."""
    rng = shard_rng(seed, "rectangular", shard)
    s, g = sample_pairs(rng, n)
    label = (quat_angle_many(s[:, 3:], g[:, 3:]) < THRESHOLD_RAD).astype(int)
    t = PairTable.build("rectangular", s, g, label, episode_ids=episode_ids(shard, n))
    write_shard(folder, t, ShardMeta("rectangular", seed, "synthetic: angle < 60 deg", PHYSICS, shard_index=shard))
    return s, g, label


@pytest.mark.slow
def test_pipeline_learns_a_known_rule(tmp_path):
    """Data on disk -> CLI training -> model file + sidecar -> registry -> scorer: the scorer
    separates a fresh, independently labelled test set."""
    data = tmp_path / "data"
    for k in range(2):
        _synthetic(data, 600, seed=1, shard=k)
    clouds = tmp_path / "clouds"
    clouds.mkdir()
    np.save(clouds / "rectangular.npy", box_surface((0.080, 0.100, 0.060), 0.006))
    out = tmp_path / "models" / "rectangular.pt"
    rc = main(["--data", str(data), "--object", "rectangular", "--out", str(out), "--clouds", str(clouds),
               "--checkpoint", str(tmp_path / "ck.pt"), "--epochs", "3", "--batch-size", "64",
               "--steps-per-epoch", "20", "--paper-model", "--points", "32", "--point-widths", "16,32,32",
               "--head-widths", "32,16", "--cloud-samples", "1", "--cloud-copies", "4", "--quiet", "--lr", "3e-3"])
    assert rc == 0 and out.is_file()
    card = json.loads(out.with_suffix(".json").read_text())
    assert card["data"]["rows"] == 1200 and card["data"]["val_rows"] == 120 and card["data"]["shards"] == 2
    assert card["settings"]["model"]["pooling"] == "mean" and not card["settings"]["model"]["pose_features"]
    print("pipeline val AUC", card["metrics"]["auc"], card["history"])
    assert card["metrics"]["auc"] > 0.8, card["history"]
    assert str(tmp_path) not in json.dumps(card), "no absolute paths in the model card"
    # an independent test set, scored through the planner-facing API
    s, g, label = _synthetic(tmp_path / "test", 400, seed=99)
    scorer = registry.load_scorer(str(out), cloud_provider=lambda name: np.load(clouds / f"{name}.npy"))
    p = scorer.score("rectangular", s, g)
    print("pipeline test AUC", roc_auc(label, p))
    assert roc_auc(label, p) > 0.8
    # the shipped scores are corrected to the data's positive rate, and the model file carries it
    pc = card["prior_correction"]
    assert scorer.prior is not None and scorer.prior.offsets == pc["offsets"]
    raw = registry.load_scorer(str(out), use_prior=False,
                               cloud_provider=lambda name: np.load(clouds / f"{name}.npy")).score("rectangular", s, g)
    lg = lambda x: np.log(x / (1 - x))  # noqa: E731
    ok = (raw > 1e-6) & (raw < 1 - 1e-6)
    # ... and sharpened or softened by the temperature fitted to the validation pairs
    t = pc["temperature"]
    assert t > 0 and scorer.prior.temperature == t and [h["temperature"] for h in card["history"]]
    np.testing.assert_allclose(lg(p)[ok], ((lg(raw) + pc["offsets"]["rectangular"]) / t)[ok], atol=1e-5)
    # the metrics the training loop recorded are those of the scores the planner gets
    table = read_dataset(data).table
    _, val = split_by_group(table.group_keys(), 0.1, 0)
    got = evaluate(table.label[val], scorer.score("rectangular", table.start[val], table.goal[val]))
    for key in ("auc", "accuracy", "precision", "recall", "accuracy@0.75", "precision@0.75", "recall@0.75"):
        assert got[key] == pytest.approx(card["metrics"][key], abs=1e-6, nan_ok=True), key


def test_resume_continues_and_refuses_other_settings(tmp_path):
    data = tmp_path / "data"
    _synthetic(data, 300, seed=2)
    ds = read_dataset(data)
    cloud = box_surface((0.080, 0.100, 0.060), 0.01)
    cfg = TrainConfig(epochs=1, batch_size=32, steps_per_epoch=3, cloud_samples=1, cloud_copies=2,
                      model=ModelConfig(n_points=16, point_widths=(8, 8, 8), head_widths=(8,)))
    kw = {"cloud_source": lambda o, k: cloud, "checkpoint": tmp_path / "ck.pt", "progress": False, "log": lambda s: None}
    first = train(ds, "rectangular", tmp_path / "m.pt", cfg, **kw)
    assert first["epochs_run"] == 1
    more = train(ds, "rectangular", tmp_path / "m.pt", TrainConfig(**{**cfg.__dict__, "epochs": 3}), resume=True, **kw)
    assert more["epochs_run"] == 3 and [h["epoch"] for h in more["history"]] == [1, 2, 3]
    assert more["history"][0] == first["history"][0]
    with pytest.raises(ValueError, match="other settings"):
        train(ds, "rectangular", tmp_path / "m.pt", TrainConfig(**{**cfg.__dict__, "epochs": 4, "lr": 0.5}), resume=True, **kw)
    with pytest.raises(ValueError, match="never trained"):
        train(ds, "prism_w_handle", tmp_path / "p.pt", cfg, **kw)
    with pytest.raises(ValueError, match="no training rows"):
        train(ds, "mug", tmp_path / "p.pt", cfg, **kw)


def test_selection_by_mean_per_object_auc():
    """Pooled AUC rewards ranking the easy object above the hard one; object_auc only counts
    the ranking within each object. Counted by hand: cube's negative is on top (AUC 0), the
    mug's positive beats one of three negatives (1/3); pooled, 10 of 16 pairs are ordered."""
    from rg_lab.train.train import evaluate, selection_score

    labels = np.array([1, 1, 0, 1, 1, 0, 0, 0])
    objects = np.array(["cube"] * 4 + ["mug"] * 4)
    probs = np.array([0.8, 0.85, 0.9, 0.7, 0.1, 0.2, 0.05, 0.3])
    m = evaluate(labels, probs, objects)
    assert m["per_object"]["cube"]["auc"] == pytest.approx(0.0)
    assert m["per_object"]["mug"]["auc"] == pytest.approx(1 / 3)
    assert selection_score(m, "object_auc") == pytest.approx(1 / 6)
    assert selection_score(m, "auc") == pytest.approx(10 / 16) == m["auc"]
    with pytest.raises(ValueError):
        selection_score(m, "accuracy")



def test_warm_start_begins_from_the_given_weights(tmp_path):
    """--init-from: with a zero learning rate (and no weight decay) one epoch leaves the
    trainable weights where the initial model had them; without it they are a new random draw;
    a model of other network settings is refused."""
    data = tmp_path / "data"
    _synthetic(data, 300, seed=3)
    ds = read_dataset(data)
    cloud = box_surface((0.080, 0.100, 0.060), 0.01)
    net = ModelConfig(n_points=16, point_widths=(8, 8, 8), head_widths=(8,))
    cfg = TrainConfig(epochs=1, batch_size=32, steps_per_epoch=3, cloud_samples=1, cloud_copies=2, model=net,
                      seed=5)
    kw = {"cloud_source": lambda o, k: cloud, "progress": False, "log": lambda s: None}
    train(ds, "rectangular", tmp_path / "a.pt", cfg, checkpoint=tmp_path / "a.ck", **kw)
    frozen = TrainConfig(**{**cfg.__dict__, "lr": 0.0, "weight_decay": 0.0, "seed": 6})
    train(ds, "rectangular", tmp_path / "b.pt", TrainConfig(**{**frozen.__dict__, "init_from": str(tmp_path / "a.pt")}),
          checkpoint=tmp_path / "b.ck", **kw)
    train(ds, "rectangular", tmp_path / "c.pt", frozen, checkpoint=tmp_path / "c.ck", **kw)
    a, _ = load_model(tmp_path / "a.pt")
    b, _ = load_model(tmp_path / "b.pt")
    c, _ = load_model(tmp_path / "c.pt")
    pa, pb, pc = (dict(m.named_parameters()) for m in (a, b, c))
    for name in pa:
        torch.testing.assert_close(pb[name], pa[name], msg=f"warm-started {name} moved")
    assert any(not torch.equal(pc[n], pa[n]) for n in pa), "without --init-from the weights are the same"
    other = TrainConfig(**{**frozen.__dict__, "init_from": str(tmp_path / "a.pt"),
                           "model": ModelConfig(n_points=16, point_widths=(8, 8, 16), head_widths=(8,))})
    with pytest.raises(ValueError, match="network settings"):
        train(ds, "rectangular", tmp_path / "d.pt", other, checkpoint=tmp_path / "d.ck", **kw)
