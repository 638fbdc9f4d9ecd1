"""benchmarks/score_selected.py: the calibration numbers on selected edges, from closed forms."""

import numpy as np

from benchmarks import score_selected as ss


def test_calibration_counts_and_shares():
    scores = np.array([0.9, 0.8, 0.76, 0.5, 0.74])
    labels = np.array([1.0, 0.0, 1.0, 1.0, 0.0])
    r = ss.calibration(scores, labels)
    assert r["edges"] == 5 and r["reached"] == 0.6 and abs(r["mean_score"] - 0.74) < 1e-12
    assert r["rated_above"] == 3 and abs(r["reached_above"] - 2 / 3) < 1e-12
    assert r["rated_below"] == 2 and r["reached_below"] == 0.5
    assert ss.calibration(np.array([0.9]), np.array([1.0]))["reached_below"] is None


def test_shard_ranges():
    assert list(ss.shard_range("7-8")) == [7, 8]
    assert list(ss.shard_range("4")) == [4]


def test_selected_rows_reads_only_selected_kinds(tmp_path):
    """The shipped data's cube shards: 0-2 hold no selected edges (first round), 3 and 4 hold
    256 each (second and third rounds), 512 in all, as `rg lab stats` counts them (the dataset
    README's kind table: selected 512, 88.1 % positive); a missing shard is skipped."""
    from pathlib import Path

    data = Path(__file__).resolve().parents[2] / "data" / "reach_planner"
    s, g, y = ss.selected_rows(data, "cube", range(0, 3))
    assert s.shape == (0, 7) and y.shape == (0,)
    s, g, y = ss.selected_rows(data, "cube", range(3, 7))
    assert s.shape == (512, 7) and g.shape == (512, 7)
    assert round(100 * y.mean(), 1) == 88.1
    assert ss.selected_rows(tmp_path, "cube", range(0, 3))[0].shape == (0, 7)
