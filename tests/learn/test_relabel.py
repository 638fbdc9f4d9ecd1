"""Relabelling: the same pairs run again by another (fake) controller; ids, parents and kinds kept;
resume; the source untouched."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from rg_common.quat import quat_angle_many
from rg_lab.data.datagen import DatagenConfig, Outcome, generate
from rg_lab.data.dataset import file_sha256, read_dataset, read_shard, shard_paths
from rg_lab.data.planner_edges import PlannerEdgeConfig
from rg_lab.data.relabel import relabel

PHYSICS = {"timestep_s": 0.001, "substeps": 10}


class ThresholdRunner:
    """The object settles where requested; "reached" iff the turn is under ``limit_deg``; every
    grasp whose seed is in ``fail`` fails."""

    def __init__(self, limit_deg: float, fail=()):
        self.limit = math.radians(limit_deg)
        self.fail = set(fail)
        self.seen = []

    def __call__(self, obj, starts, goals, seeds, steps, processes, advance):
        self.seen.append((starts.copy(), goals.copy(), seeds.copy(), steps))
        out = []
        for s, g, seed in zip(starts, goals, seeds):
            if int(seed) in self.fail:
                out.append(Outcome(False, "grasp_failed", s.copy(), 0, "", 0, math.nan, math.nan))
                continue
            ok = quat_angle_many(s[3:], g[3:]) < self.limit
            out.append(Outcome(True, "", s.copy(), int(ok), "reached" if ok else "timeout", 10, 0.0, 0.0))
        advance(len(starts))
        return out


def _source(tmp_path, **kw):
    src = tmp_path / "src"
    cfg = DatagenConfig("cube", 2, pairs_per_shard=30, rebalance=1, seed=3, steps=77, **kw)
    generate(cfg, src, runner=ThresholdRunner(60.0), progress=False, log=lambda s: None, physics=PHYSICS,
             ctl_version="old 1")
    return src


def test_same_pairs_new_labels_ids_and_parents_kept(tmp_path):
    src = _source(tmp_path)
    before = {p.name: file_sha256(p) for p in shard_paths(src)}
    old = read_dataset(src).table
    new_physics = {**PHYSICS, "grasp_finger_force_n": 4.0}
    fail_seed = int(old.seed[old.source == "sampled"][0])
    runner = ThresholdRunner(30.0, fail={fail_seed})
    total = relabel(src, tmp_path / "new", runner=runner, progress=False, log=lambda s: None, physics=new_physics,
                    ctl_version="new 2")
    assert {p.name: file_sha256(p) for p in shard_paths(src)} == before  # the source is not written
    new = read_dataset(tmp_path / "new").table
    assert total["shards"] == 4 and total["rows"] == len(old) and total["kept"] == len(old) - 1 == len(new)
    assert {steps for *_, steps in runner.seen} == {77}  # the shard's episode budget
    idx = {e: i for i, e in enumerate(old.episode_id)}
    o = np.array([idx[e] for e in new.episode_id])
    assert fail_seed not in set(new.seed.tolist())
    # the same pairs from the same requested starts, seeds, sources and parents
    assert np.array_equal(new.goal, old.goal[o]) and np.array_equal(new.requested_start, old.requested_start[o])
    assert np.array_equal(new.seed, old.seed[o]) and np.array_equal(new.parent_episode, old.parent_episode[o])
    assert np.array_equal(new.source, old.source[o])
    # labels are the new controller's: reached iff turned less than 30 deg (the old one: 60)
    turn = quat_angle_many(new.start[:, 3:], new.goal[:, 3:])
    assert np.array_equal(new.label == 1, turn < math.radians(30))
    changed = int(np.sum(new.label != old.label[o]))
    assert changed > 0 and total["changed"] == changed
    _, meta = read_shard(next(p for p in shard_paths(tmp_path / "new") if p.name.endswith("00000.parquet")))
    assert meta.controller_version == "new 2" and meta.physics == new_physics
    assert meta.extra["relabelled_from"]["controller_version"] == "old 1"
    assert meta.extra["relabelled_from"]["sha256"] == before[meta.extra["relabelled_from"]["file"]]
    assert meta.extra["grasp_failures"] == 1 and meta.sampling["episode_steps"] == 77


def test_planner_edge_kinds_follow_the_kept_rows_and_resume_skips(tmp_path):
    src = _source(tmp_path, distribution="planner", edges=PlannerEdgeConfig())
    old = read_dataset(src)
    first = int(old.table.seed[0])
    out = tmp_path / "new"
    relabel(src, out, runner=ThresholdRunner(30.0, fail={first}), progress=False, log=lambda s: None,
            physics=PHYSICS, ctl_version="new")
    new = read_dataset(out)
    kinds_old = dict(zip(old.table.episode_id, old.row_kinds()))
    assert [kinds_old[e] for e in new.table.episode_id] == list(new.row_kinds())  # still one kind per row
    runner = ThresholdRunner(30.0)
    assert relabel(src, out, runner=runner, progress=False, log=lambda s: None, physics=PHYSICS,
                   ctl_version="new")["skipped_shards"] == 4
    assert runner.seen == []


def test_refuses_to_write_into_the_source(tmp_path):
    src = _source(tmp_path)
    with pytest.raises(ValueError, match="another folder"):
        relabel(src, src, runner=ThresholdRunner(30.0), progress=False, log=lambda s: None, physics=PHYSICS,
                ctl_version="x")


def test_stats_report_what_the_relabel_changed(tmp_path):
    from rg_lab.data.stats import dataset_stats, markdown

    src = _source(tmp_path)
    old = read_dataset(src).table
    assert dataset_stats(read_dataset(src))["total"]["relabelled"] is None
    total = relabel(src, tmp_path / "new", runner=ThresholdRunner(30.0), progress=False, log=lambda s: None,
                    physics={**PHYSICS, "grasp_finger_force_n": 4.0}, ctl_version="new")
    rel = dataset_stats(read_dataset(tmp_path / "new"))["total"]["relabelled"]
    assert rel["rows"] == rel["kept"] == len(old) and rel["positives_before"] == int(old.label.sum())
    assert rel["labels_changed"] == total["changed"] > 0 and rel["from_physics"] == [json.dumps(PHYSICS, sort_keys=True)]
    text = markdown(dataset_stats(read_dataset(tmp_path / "new")), "new")
    assert f"{total['changed']:,} labels changed" in text
