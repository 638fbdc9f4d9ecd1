"""``rg eval --quick``: the ablation command end to end at CI size."""

from __future__ import annotations

import csv
import json
import subprocess
import sys


def test_eval_quick_writes_table_figure_and_recordings_and_resumes(tmp_path):
    out = tmp_path / "ablation"
    cmd = [sys.executable, "-m", "rg_stack", "eval", "--quick", "--conditions", "c3", "--processes", "1", "--out", str(out)]
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stdout + run.stderr
    rows = [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]
    assert {(r["object"], r["condition"]) for r in rows} == {("cube", "c3"), ("prism_w_handle", "c3")}
    for r in rows:
        assert r["grasp_ok"] and 0 < r["steps"] <= 150
        assert r["success"] == (r["pos_error_m"] < 0.005 and r["orientation_error"] < 0.05)
    table = list(csv.DictReader((out / "results.csv").open()))
    assert len(table) == 2 and {t["label"] for t in table} == {"A", "E"}
    assert (out / "fig6.png").stat().st_size > 10_000
    assert (out / "trial_cube_c3.rrd").exists()
    assert "| A cube | c3 | 1 |" in (out / "summary.md").read_text()
    # resumable: a second run finds every trial done and runs none
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0 and "2 trials done, 0 to run" in again.stdout
