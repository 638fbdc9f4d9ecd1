"""The hold model: grasp attempts rebuilt from the shards, slerp along the path, a tiny hold
network learning a known rule, and a reachability network that embeds it frozen."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch
from rg_planner.learn.datagen import DatagenConfig, generate
from rg_planner.learn.dataset import episode_ids, read_dataset, read_shard, shard_name, write_shard
from rg_planner.learn.hold import (
    HoldConfig,
    HoldNet,
    HoldTable,
    HoldTrainConfig,
    hold_attempts,
    interpolate_poses,
    load_hold,
    save_hold,
    train_hold,
)
from rg_planner.learn.model import ModelConfig, ReachabilityNet, farthest_point_sample, load_model, save_model
from rg_planner.learn.quat import quat_angle_many, quat_from_axis_angle_many
from rg_planner.learn.sampling import sample_pairs
from rg_planner.learn.train import TrainConfig, roc_auc, train

from ._clouds import box_surface
from .test_datagen import PHYSICS, FakeRunner

TINY_HOLD = HoldConfig(n_points=32, point_widths=(8, 16, 16), head_widths=(16,), dropout=0.0)


def _t(x):
    return torch.as_tensor(np.asarray(x), dtype=torch.float32)


def test_interpolation_is_linear_in_position_and_slerp_in_orientation():
    axis = np.array([[0.0, 0.0, 1.0]])
    start = np.concatenate([[0.0, 0.0, 0.0], quat_from_axis_angle_many(axis, np.array([0.2]))[0]])
    goal = np.concatenate([[0.02, -0.01, 0.004], quat_from_axis_angle_many(axis, np.array([1.4]))[0]])
    for f in (0.0, 0.25, 0.5, 1.0):
        p = interpolate_poses(_t(start[None]), _t(goal[None]), f).double().numpy()[0]
        assert np.allclose(p[:3], (1 - f) * start[:3] + f * goal[:3], atol=1e-7)
        # about one axis, slerp is the angle interpolated linearly: 0.2 + f * 1.2 rad
        want = quat_from_axis_angle_many(axis, np.array([0.2 + 1.2 * f]))[0]
        assert quat_angle_many(p[None, 3:], want[None]) == pytest.approx(0.0, abs=1e-3)
    # the goal's quaternion with the other sign is the same rotation: the shorter arc is taken
    flipped = goal.copy()
    flipped[3:] *= -1
    mid = interpolate_poses(_t(start[None]), _t(flipped[None]), 0.5).double().numpy()[0]
    want = quat_from_axis_angle_many(axis, np.array([0.8]))[0]
    assert quat_angle_many(mid[None, 3:], want[None]) == pytest.approx(0.0, abs=1e-3)
    # identical orientations (sin theta = 0) do not divide by zero
    same = interpolate_poses(_t(start[None]), _t(start[None]), 0.3)
    assert torch.all(torch.isfinite(same))


def test_grasp_attempts_are_rebuilt_from_the_shards(tmp_path):
    """FakeRunner fails every 7th seed's grasp; the rebuilt table has every sampled start, with
    exactly those marked as not held, and leaves the rebalanced shards out."""
    cfg = DatagenConfig("cube", 2, pairs_per_shard=40, rebalance=2, seed=5)
    generate(cfg, tmp_path, runner=FakeRunner(), progress=False, log=lambda s: None, physics=PHYSICS, ctl_version="fake 1")
    table = hold_attempts(tmp_path)
    assert len(table) == 80 and set(table.object) == {"cube"}
    seeds = np.concatenate([episode_ids(k, 40) for k in range(2)])
    assert np.array_equal(table.held, (seeds % 7 != 3).astype(np.int8))
    for k in range(2):
        t, _ = read_shard(tmp_path / shard_name("cube", k))
        rows = slice(40 * k, 40 * (k + 1))
        assert np.allclose(table.pose[rows][table.held[rows] == 1], t.requested_start)
    assert len(hold_attempts(tmp_path, ["mug"])) == 0
    # a shard whose requested starts are not what its generator draws is refused
    t, meta = read_shard(tmp_path / shard_name("cube", 0))
    t.requested_start[0, 0] += 0.01
    (tmp_path / shard_name("cube", 0)).unlink()
    write_shard(tmp_path, t, meta)
    with pytest.raises(ValueError, match="do not match"):
        hold_attempts(tmp_path)


def _rule_table(n, seed):
    """Cube poses 'held' iff a face of the cube points nearly straight up (the largest |world z|
    of the body axes above 0.9): a known rule of the orientation alone, and invariant under the
    cube's symmetries (which only permute and flip the body axes)."""
    from rg_planner.learn.quat import quat_to_matrix_many

    s, _ = sample_pairs(np.random.default_rng(seed), n)
    up = np.abs(quat_to_matrix_many(s[:, 3:])[:, 2, :]).max(axis=1)
    return HoldTable(np.full(n, "cube", dtype=object), s, (up > 0.9).astype(np.int8))


def test_hold_network_learns_a_known_rule(tmp_path):
    cloud = box_surface((0.05, 0.05, 0.05), 0.01)
    table = _rule_table(1500, 0)
    cfg = HoldTrainConfig(epochs=8, batch_size=64, lr=3e-3, patience=6, cloud_samples=1, cloud_copies=2, model=TINY_HOLD)
    side = train_hold(table, "cube", tmp_path / "hold.pt", cfg, cloud_source=lambda o, k: cloud, progress=False,
                      log=lambda s: None)
    assert side["metrics"]["auc"] > 0.85, side["history"]
    model, meta = load_hold(tmp_path / "hold.pt")
    test = _rule_table(400, 1)
    with torch.no_grad():
        p = model.probability(_t(farthest_point_sample(cloud, 32)), _t(test.pose)).numpy()
    assert roc_auc(test.held, p) > 0.85 and meta["target"] == "cube"
    assert json.loads((tmp_path / "hold.json").read_text())["best_epoch"] == side["best_epoch"]
    with pytest.raises(ValueError, match="never trained"):
        train_hold(table, "prism_w_handle", tmp_path / "x.pt", cfg, cloud_source=lambda o, k: cloud)


def test_reachability_network_embeds_the_hold_model_frozen(tmp_path):
    torch.manual_seed(0)
    hold = HoldNet(TINY_HOLD)
    cfg = ModelConfig(n_points=32, point_widths=(8, 16, 16), head_widths=(16,), dropout=0.0,
                      hold_fractions=(0.5, 1.0), hold=TINY_HOLD.to_dict())
    net = ReachabilityNet(cfg)
    rng = np.random.default_rng(1)
    cloud = rng.uniform(-0.03, 0.03, size=(32, 3))
    s, g = sample_pairs(rng, 16)
    hold.train()
    with torch.no_grad():
        hold(_t(cloud), _t(s))  # batch-norm statistics that are not the defaults
    hold.eval()
    net.attach_hold(hold)
    net.train()
    assert not net.hold.training, "the embedded hold model stays in eval mode"
    # its features are the hold probabilities midway and at the goal
    feats = net.hold_features(_t(cloud), _t(s), _t(g))
    with torch.no_grad():
        at_goal = hold.probability(_t(cloud), _t(g))
        midway = hold.probability(_t(cloud), interpolate_poses(_t(s), _t(g), 0.5))
    assert torch.allclose(feats[:, 1], at_goal, atol=1e-6) and torch.allclose(feats[:, 0], midway, atol=1e-6)
    # training moves the head, never the hold model
    before = {k: v.clone() for k, v in net.hold.state_dict().items()}
    opt = torch.optim.SGD([p for p in net.parameters() if p.requires_grad], lr=0.1)
    loss = net(_t(cloud), _t(s), _t(g)).sum()
    loss.backward()
    opt.step()
    assert all(p.grad is None for p in net.hold.parameters())
    assert all(torch.equal(before[k], v) for k, v in net.hold.state_dict().items())
    # the model file carries the hold model
    net.eval()
    loaded, _ = load_model(save_model(tmp_path / "m.pt", net))
    with torch.no_grad():
        assert torch.allclose(loaded(_t(cloud), _t(s), _t(g)), net(_t(cloud), _t(s), _t(g)), atol=1e-6)
    with pytest.raises(ValueError, match="needs the hold"):
        ModelConfig(hold_fractions=(1.0,))
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        ModelConfig(hold_fractions=(1.5,), hold=TINY_HOLD.to_dict())


def test_training_with_a_hold_model_records_it(tmp_path):
    from .test_train import _synthetic

    data = tmp_path / "data"
    _synthetic(data, 300, seed=2)
    cloud = box_surface((0.080, 0.100, 0.060), 0.01)
    hold = HoldNet(HoldConfig(n_points=16, point_widths=(8, 8, 8), head_widths=(8,)))
    hold_path = save_hold(tmp_path / "hold.pt", hold.eval(), {"target": "rectangular", "metrics": {"auc": 0.9}})
    cfg = TrainConfig(epochs=1, batch_size=32, steps_per_epoch=3, cloud_samples=1, cloud_copies=2,
                      model=ModelConfig(n_points=16, point_widths=(8, 8, 8), head_widths=(8,)), hold_model=str(hold_path))
    kw = {"cloud_source": lambda o, k: cloud, "checkpoint": tmp_path / "ck.pt", "progress": False, "log": lambda s: None}
    side = train(read_dataset(data), "rectangular", tmp_path / "m.pt", cfg, **kw)
    assert side["hold"]["fractions"] == [0.5, 1.0] and side["hold"]["metrics"] == {"auc": 0.9}
    model, _ = load_model(tmp_path / "m.pt")
    assert model.config.hold_fractions == (0.5, 1.0)
    assert all(torch.equal(a, b) for a, b in zip(model.hold.state_dict().values(), hold.state_dict().values()))
    # another hold model is other settings: no resume from this checkpoint
    save_hold(hold_path, HoldNet(HoldConfig(n_points=16, point_widths=(8, 8, 8), head_widths=(8,))).eval())
    with pytest.raises(ValueError, match="other settings"):
        train(read_dataset(data), "rectangular", tmp_path / "m.pt", TrainConfig(**{**cfg.__dict__, "epochs": 2}),
              resume=True, **kw)
    assert math.isfinite(side["metrics"]["auc"])


def test_train_all_trains_and_embeds_a_hold_model(tmp_path):
    """train_all --hold on shards with grasp attempts (FakeRunner's): a hold model per job, in the
    run folder, embedded in the network and described in its sidecar; --force retrains it."""
    from rg_planner.learn import train_all

    data, models, runs = tmp_path / "data", tmp_path / "models", tmp_path / "runs"
    cfg = DatagenConfig("cube", 3, pairs_per_shard=60, rebalance=1, seed=5)
    generate(cfg, data, runner=FakeRunner(), progress=False, log=lambda s: None, physics=PHYSICS, ctl_version="fake 1")
    tiny = ("--epochs 1 --steps-per-epoch 2 --batch-size 32 --points 16 --point-widths 8,8,8 --head-widths 8 "
            "--cloud-samples 1 --cloud-copies 2")
    argv = ["--data", str(data), "--out", str(models), "--models", "cube", "--parallel", "1", "--threads", "1",
            "--max-time-s-object", "20", "--hold-max-time-s", "5", "--runs", str(runs), "--train-args", tiny, "--no-card", "--hold"]
    assert train_all.main(argv) == 0
    hold_path = runs / "cube" / "hold.pt"
    hold_side = json.loads(hold_path.with_suffix(".json").read_text())
    assert hold_side["attempts"] == 180 and hold_side["settings"]["model"]["n_points"] == 16
    side = json.loads((models / "cube.json").read_text())
    assert side["hold"]["fractions"] == [0.5, 1.0] and side["hold"]["target"] == "cube"
    model, _ = load_model(models / "cube.pt")
    hold, _ = load_hold(hold_path)
    assert all(torch.equal(a, b) for a, b in zip(model.hold.state_dict().values(), hold.state_dict().values()))
    mtime = hold_path.stat().st_mtime_ns
    assert train_all.main([*argv, "--force"]) == 0
    assert hold_path.stat().st_mtime_ns != mtime
