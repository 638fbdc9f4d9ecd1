"""The hold model: grasp attempts rebuilt from the shards, slerp along the path, a tiny hold
network learning a known rule, and a reachability network that embeds it frozen."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from rg_lab.data.datagen import DatagenConfig, generate
from rg_lab.data.dataset import episode_ids, read_shard, shard_name, write_shard
from rg_lab.train.hold import (
    HoldConfig,
    HoldTable,
    HoldTrainConfig,
    hold_attempts,
    interpolate_poses,
    load_hold,
    train_hold,
)
from rg_planner.learn.model import farthest_point_sample
from rg_common.quat import quat_angle_many, quat_from_axis_angle_many
from rg_lab.data.sampling import sample_pairs
from rg_lab.train.train import roc_auc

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
    from rg_common.quat import quat_to_matrix_many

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
