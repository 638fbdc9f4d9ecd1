"""Pair shards: write/read round trip with metadata, atomic writes, resumable shard listing."""

from __future__ import annotations

import json

import numpy as np
import pyarrow.parquet as pq
import pytest
from rg_lab.data.dataset import (
    META_KEY,
    DatasetError,
    PairTable,
    ShardMeta,
    completed_shards,
    episode_ids,
    read_dataset,
    read_shard,
    shard_paths,
    write_shard,
)
from rg_lab.data.sampling import rebalance_pairs, sample_pairs, shard_rng

PHYSICS = {"timestep_s": 0.0002, "substeps": 50, "condim": 4}


def _table(obj: str, shard: int, n: int = 40, outcomes: bool = False) -> PairTable:
    rng = shard_rng(11, obj, shard)
    s, g = sample_pairs(rng, n)
    labels = rng.integers(0, 2, n)
    extra = {}
    if outcomes:
        extra = {"steps": rng.integers(1, 600, n), "pos_error_m": rng.uniform(0, 0.01, n),
                 "orientation_error": rng.uniform(0, 0.5, n),
                 "slipped": rng.integers(0, 2, n).astype(bool).astype(object),
                 "reason": np.array(["reached", "timeout"] * (n // 2), dtype=object),
                 "requested_start": s + 1e-3}
    return PairTable.build(obj, s, g, labels, seeds=rng.integers(0, 2**31, n), episode_ids=episode_ids(shard, n), **extra)


def _meta(obj: str, shard: int) -> ShardMeta:
    return ShardMeta(object=obj, generator_seed=11, controller_version="aim-roll 1", physics=PHYSICS, shard_index=shard,
                     sampling={"pos_half_extent_m": [0.02, 0.02, 0.01]}, extra={"note": "test"})


def test_round_trip_with_metadata(tmp_path):
    t = _table("cube", 0, outcomes=True)
    path = write_shard(tmp_path, t, _meta("cube", 0))
    assert path.name == "cube-00000.parquet"
    t2, m2 = read_shard(path)
    for name in ("object", "label", "seed", "episode_id", "parent_episode", "source", "steps", "reason"):
        assert np.array_equal(getattr(t2, name), getattr(t, name)), name
    assert np.array_equal(t2.start, t.start) and np.array_equal(t2.goal, t.goal)
    assert np.allclose(t2.pos_error_m, t.pos_error_m) and list(t2.slipped) == list(t.slipped)
    assert np.array_equal(t2.requested_start, t.requested_start)
    assert m2.object == "cube" and m2.generator_seed == 11 and m2.controller_version == "aim-roll 1"
    assert m2.physics == PHYSICS and m2.shard_index == 0 and m2.extra == {"note": "test"}
    assert m2.code_version.startswith("rg-planner") and m2.created_utc.endswith("+00:00")
    # the metadata is plain JSON in the Parquet schema, readable by any Parquet tool
    raw = json.loads(pq.read_schema(path).metadata[META_KEY])
    assert raw["format"] == "rg-reach-pairs" and raw["physics"]["substeps"] == 50
    # optional outcome columns may be absent
    t3, _ = read_shard(write_shard(tmp_path, _table("cube", 1), _meta("cube", 1)))
    assert t3.steps is None and t3.reason is None


def test_concatenating_shards_and_filtering(tmp_path):
    for obj in ("cube", "mug"):
        for k in range(3):
            write_shard(tmp_path, _table(obj, k, outcomes=(k == 1)), _meta(obj, k))
    ds = read_dataset(tmp_path)
    assert len(ds) == 6 * 40 and ds.objects == ["cube", "mug"] and len(ds.metas) == 6
    assert ds.table.steps is not None and np.isnan(ds.table.pos_error_m).sum() == 4 * 40
    only = read_dataset(tmp_path, ["mug"])
    assert len(only) == 120 and set(only.table.object) == {"mug"}
    assert completed_shards(tmp_path, "cube") == {0, 1, 2}
    assert completed_shards(tmp_path / "nowhere", "cube") == set()
    assert [p.name for p in shard_paths(tmp_path, ["mug"])] == ["mug-00000.parquet", "mug-00001.parquet", "mug-00002.parquet"]


def test_writes_are_atomic_and_once(tmp_path):
    write_shard(tmp_path, _table("cube", 0), _meta("cube", 0))
    with pytest.raises(FileExistsError):
        write_shard(tmp_path, _table("cube", 0), _meta("cube", 0))
    # a half-written temporary file is never read as a shard
    (tmp_path / ".cube-00001.parquet.123.tmp").write_bytes(b"partial")
    assert completed_shards(tmp_path, "cube") == {0}
    assert len(read_dataset(tmp_path)) == 40
    assert [p.name for p in tmp_path.glob("*.tmp")] == [".cube-00001.parquet.123.tmp"], "no leftovers of our own"


def test_validation(tmp_path):
    with pytest.raises(DatasetError):
        write_shard(tmp_path, _table("mug", 0), _meta("cube", 0))  # rows of another object
    with pytest.raises(DatasetError):
        ShardMeta(object="cube", generator_seed=0, controller_version="x", physics={"timestep_s": 0.001})
    t = _table("cube", 0)
    with pytest.raises(DatasetError):
        PairTable.build("cube", t.start, t.goal, np.full(len(t), 2))
    with pytest.raises(DatasetError):
        PairTable.build("cube", t.start, t.goal, t.label, source="invented")
    bad = t.start.copy()
    bad[0, 0] = np.nan
    with pytest.raises(DatasetError):
        PairTable.build("cube", bad, t.goal, t.label)
    (tmp_path / "junk-00000.parquet").write_bytes(b"not parquet")
    with pytest.raises(DatasetError):
        read_dataset(tmp_path)
    # repeated episode ids across shards are refused
    other = tmp_path / "dup"
    write_shard(other, _table("cube", 0), _meta("cube", 0))
    dup = _table("cube", 1)
    dup.episode_id[:] = episode_ids(0, len(dup))
    write_shard(other, dup, _meta("cube", 1))
    with pytest.raises(DatasetError):
        read_dataset(other)


def test_group_keys_tie_rebalanced_rows_to_their_parent():
    rng = np.random.default_rng(0)
    s, g = sample_pairs(rng, 5)
    base = PairTable.build("cube", s, g, np.ones(5), episode_ids=episode_ids(0, 5))
    s2, g2, parent = rebalance_pairs(rng, s, g, 2)
    reb = PairTable.build("cube", s2, g2, np.zeros(10), episode_ids=episode_ids(1, 10),
                          parent_episode=base.episode_id[parent], source="rebalanced")
    both = PairTable.concat([base, reb])
    keys = both.group_keys()
    assert len(set(keys)) == 5
    assert all(keys[5 + i] == keys[parent[i]] for i in range(10))
