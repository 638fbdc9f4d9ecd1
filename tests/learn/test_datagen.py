"""Data collection: shards, labels, rebalancing near positives, resuming; a real sim smoke run."""

from __future__ import annotations

import importlib
import math
import subprocess
import sys

import numpy as np
import pytest
from rg_lab.data.datagen import (
    REBALANCED_SHARD_OFFSET,
    DatagenConfig,
    Outcome,
    generate,
)
from rg_lab.data.dataset import completed_shards, read_dataset
from rg_common.quat import quat_angle_many
from rg_lab.train.train import split_by_group

PHYSICS = {"timestep_s": 0.001, "substeps": 10}
SETTLE_M = 0.0005


class FakeRunner:
    """Stands in for the simulator: the object settles 0.5 mm off the requested start, the
    controller "reaches" iff the rotation is under 60 degrees, every 7th grasp fails."""

    def __init__(self):
        self.calls = []

    def __call__(self, obj, starts, goals, seeds, steps, processes, advance):
        self.calls.append((obj, len(starts), seeds.copy()))
        out = []
        for s, g, seed in zip(starts, goals, seeds):
            settled = s.copy()
            settled[0] += SETTLE_M
            if seed % 7 == 3:
                out.append(Outcome(False, "grasp_failed", settled, 0, "", 0, math.nan, math.nan))
                continue
            ok = quat_angle_many(settled[3:], g[3:]) < math.radians(60)
            out.append(Outcome(True, "", settled, int(ok), "reached" if ok else "timeout", 50 if ok else steps, 0.001, 0.01))
        advance(len(starts))
        return out


def _gen(tmp_path, shards, runner, **kw):
    cfg = DatagenConfig("cube", shards, pairs_per_shard=40, rebalance=2, seed=5, **kw)
    return generate(cfg, tmp_path, runner=runner, progress=False, log=lambda s: None, physics=PHYSICS, ctl_version="fake 1")


def test_shards_labels_and_rebalancing(tmp_path):
    runner = FakeRunner()
    counts = _gen(tmp_path, 2, runner)
    assert counts["sampled_shards"] == 2 and counts["rebalanced_shards"] == 2
    assert completed_shards(tmp_path, "cube") == {0, 1, REBALANCED_SHARD_OFFSET, REBALANCED_SHARD_OFFSET + 1}
    ds = read_dataset(tmp_path)
    t = ds.table
    sampled = t.source == "sampled"
    assert sampled.sum() == 80 - sum(1 for _, _, seeds in runner.calls[::2] for s in seeds if s % 7 == 3)
    # labels are the (fake) controller's outcome; start is the settled pose, the request is kept
    assert np.array_equal(t.label == 1, t.reason == "reached")
    assert np.allclose(t.start[:, 0] - t.requested_start[:, 0], SETTLE_M)
    # rebalanced rows are near positives of the same object, and name them
    reb = ~sampled
    assert reb.sum() > 0 and np.all(t.parent_episode[reb] >= 0) and np.all(t.parent_episode[sampled] == -1)
    by_id = {e: i for i, e in enumerate(t.episode_id)}
    parents = np.array([by_id[p] for p in t.parent_episode[reb]])
    assert np.all(t.label[parents] == 1)
    assert np.all(np.linalg.norm(t.requested_start[reb, :3] - t.start[parents, :3], axis=1) < 0.03)
    # rebalanced positives make the data more balanced
    assert t.label[reb].mean() > t.label[sampled].mean()
    # metadata
    m = ds.metas[0]
    assert m.controller_version == "fake 1" and m.physics == PHYSICS and m.generator_seed == 5
    assert m.extra["grasp_failures"] >= 1 and m.sampling["pairs"] == 40
    from rg_common.object_geometry import geometry_digest

    assert m.extra["object_geometry"] == geometry_digest(m.object)  # the shape the labels describe
    # rows and their rebalanced copies stay on one side of the split
    tr, va = split_by_group(t.group_keys(), 0.2, 0)
    assert not set(t.group_keys()[tr]) & set(t.group_keys()[va])


def test_resume_skips_finished_shards_and_is_deterministic(tmp_path):
    a = FakeRunner()
    _gen(tmp_path / "a", 3, a)
    b = FakeRunner()
    _gen(tmp_path / "b", 1, b)
    # stop after one shard, then resume to three: only the missing shards run
    counts = _gen(tmp_path / "b", 3, b)
    assert counts["skipped_shards"] == 1 and counts["sampled_shards"] == 2
    assert len(b.calls) == len(a.calls)
    da, db = read_dataset(tmp_path / "a"), read_dataset(tmp_path / "b")
    assert np.array_equal(da.table.episode_id, db.table.episode_id)
    assert np.array_equal(da.table.goal, db.table.goal) and np.array_equal(da.table.label, db.table.label)
    assert _gen(tmp_path / "b", 3, b)["episodes"] == 0


def test_refuses_the_test_object():
    with pytest.raises(ValueError):
        DatagenConfig("prism_w_handle", 1)


def test_real_simulator_smoke(tmp_path):
    """Two short episodes through the sim's batch API and the aim-and-roll controller."""
    importlib.import_module("rg_lab.batch")  # always installed in the workspace: fail, never skip
    importlib.import_module("rg_controller.policy")
    cfg = DatagenConfig("cube", 1, pairs_per_shard=2, rebalance=0, seed=0, steps=20, processes=1)
    counts = generate(cfg, tmp_path, progress=False, log=lambda s: None)
    assert counts["sampled_shards"] == 1
    ds = read_dataset(tmp_path)
    m = ds.metas[0]
    assert m.physics["timestep_s"] > 0 and m.physics["substeps"] >= 1 and m.controller_version.startswith("rg-controller")
    assert len(ds) + m.extra["grasp_failures"] + m.extra["unhealthy"] == 2
    assert set(ds.table.reason) <= {"reached", "dropped", "stuck", "timeout"}
    assert np.all(ds.table.steps <= 21)


@pytest.mark.slow
def test_ray_backend_gives_the_process_pools_episodes(tmp_path):
    """`--ray local`: the same command on a Ray started in its process (a real Ray runtime, one
    actor per CPU) writes the same shard as the local process pool: same settled starts, labels,
    reasons and step counts for the same seeds."""
    args = ["--object", "cube", "--shards", "1", "--pairs-per-shard", "6", "--rebalance", "0", "--steps", "20",
            "--processes", "1", "--quiet"]
    run = subprocess.run([sys.executable, "-m", "rg_lab.data.datagen", *args, "--out", str(tmp_path / "ray"),
                          "--ray", "local"], capture_output=True, text=True, timeout=240,
                         env={**__import__("os").environ, "RAY_ENABLE_UV_RUN_RUNTIME_ENV": "0"})
    assert run.returncode == 0, run.stderr[-2000:]
    cfg = DatagenConfig("cube", 1, pairs_per_shard=6, rebalance=0, seed=0, steps=20, processes=1)
    generate(cfg, tmp_path / "pool", progress=False, log=lambda s: None)
    a, b = read_dataset(tmp_path / "ray"), read_dataset(tmp_path / "pool")
    assert len(b) >= 2, "the seed gives graspable starts"
    assert len(a) == len(b) and a.metas[0].extra["grasp_failures"] == b.metas[0].extra["grasp_failures"]
    np.testing.assert_array_equal(a.table.start, b.table.start)
    np.testing.assert_array_equal(a.table.label, b.table.label)
    np.testing.assert_array_equal(a.table.pos_error_m, b.table.pos_error_m)
    assert list(a.table.reason) == list(b.table.reason) and list(a.table.steps) == list(b.table.steps)


def test_cli_refuses_zero_processes_without_ray(tmp_path):
    from rg_lab.data.datagen import main

    with pytest.raises(SystemExit):
        main(["--object", "cube", "--out", str(tmp_path), "--shards", "1", "--processes", "0"])
