"""Dataset statistics: positive rates before / after rebalancing counted by hand."""

from __future__ import annotations

import numpy as np
import pytest
from rg_lab.data.dataset import DatasetError, PairTable, ShardMeta, episode_ids, read_dataset, write_shard
from rg_lab.data.sampling import sample_pairs, shard_rng
from rg_lab.data.stats import dataset_stats, main, markdown

PHYSICS = {"timestep_s": 0.0002, "substeps": 50}


def _write(folder, shard, labels, source, parents=None, extra=None, pairs=None, kinds=None):
    s, g = sample_pairs(shard_rng(3, "mug", shard), len(labels))
    t = PairTable.build("mug", s, g, np.array(labels), episode_ids=episode_ids(shard, len(labels)), source=source,
                        parent_episode=parents, reason=np.array(["reached" if x else "stuck" for x in labels], dtype=object))
    meta = ShardMeta(object="mug", generator_seed=3, controller_version="c", physics=PHYSICS, shard_index=shard,
                     sampling={"pairs": pairs or len(labels), **({"kinds": kinds} if kinds else {})}, extra=extra or {})
    write_shard(folder, t, meta)


def test_rates_before_and_after_rebalancing(tmp_path):
    _write(tmp_path, 0, [1, 0, 0, 1, 0], "sampled", extra={"grasp_failures": 3, "wall_s": 10.0}, pairs=8)
    _write(tmp_path, 50_000, [1, 0, 1, 1], "rebalanced", parents=episode_ids(0, 5)[[0, 0, 3, 3]], extra={"wall_s": 5.0})
    s = dataset_stats(read_dataset(tmp_path))
    m = s["objects"]["mug"]
    assert m["sampled_pairs"] == 5 and m["positive_rate_before_rebalancing"] == pytest.approx(2 / 5)
    assert m["rebalanced_pairs"] == 4 and m["near_positive_rate"] == pytest.approx(3 / 4)
    assert m["positive_rate_after_rebalancing"] == pytest.approx(5 / 9)
    assert m["episodes"] == 12 and m["grasp_failures"] == 3 and m["sim_wall_s"] == pytest.approx(15.0)
    assert m["sampled_reasons"] == {"reached": 2, "stuck": 3}
    assert s["total"]["pairs"] == 9 and s["total"]["generator_seeds"] == [3]
    text = markdown(s, "x")
    assert "| mug | 9 | 5 (2) | 40.0 % | 4 (3) | 75.0 % | 55.6 % | 3 / 12 |" in text


def test_cli_writes_markdown_and_json(tmp_path):
    _write(tmp_path, 0, [1, 0], "sampled")
    assert main([str(tmp_path), "--markdown", str(tmp_path / "README.md"), "--json", str(tmp_path / "s.json")]) == 0
    assert "positive rate before rebalancing" in (tmp_path / "README.md").read_text()
    assert read_dataset(tmp_path).table.label.tolist() == [1, 0]  # the README beside the shards is ignored


def test_positive_rates_by_edge_kind(tmp_path):
    """Planner-edge shards list each row's kind: the rates per kind are counted over sampled rows
    only; a kind list of the wrong length is an error."""
    _write(tmp_path, 0, [1, 0, 1, 1, 0], "sampled", kinds=["rotation", "rotation", "goal", "rotation", "goal"])
    _write(tmp_path, 1, [0, 1], "sampled", kinds=["goal", "uniform"])
    _write(tmp_path, 50_000, [1, 1], "rebalanced", parents=episode_ids(0, 5)[[0, 2]])
    s = dataset_stats(read_dataset(tmp_path))
    assert s["by_kind"] == {"mug": {"goal": {"pairs": 3, "positives": 1}, "rotation": {"pairs": 3, "positives": 2},
                                    "uniform": {"pairs": 1, "positives": 1}}}
    text = markdown(s, "x")
    assert "| object | goal | rotation | uniform |" in text and "| mug | 3 (33.3 %) | 3 (66.7 %) | 1 (100.0 %) |" in text
    _write(tmp_path, 2, [1, 0], "sampled", kinds=["goal"])
    with pytest.raises(DatasetError, match="1 kinds listed for 2 rows"):
        dataset_stats(read_dataset(tmp_path))
