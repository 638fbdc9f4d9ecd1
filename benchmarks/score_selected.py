"""How well models rate the edges a planner search kept: the ``selected`` rows of a dataset's
shards (``rg lab datagen --edge-shares selected=1``), scored as the planner scores them, against
what the controller did on them.

    uv run python benchmarks/score_selected.py --data data/reach_planner --shards 7-8 \\
        --objects cube_w_opening,mug OLD/unified.pt OLD/cube_w_opening.pt OLD/mug.pt

Per object and model (a model scores the objects it was trained on, or every object for the
unified one): the selected edges, the share reached, the mean score, and the share reached among
the edges rated at or above the planner's threshold and below it. A model calibrated where the
planner uses it has a mean score near the reached share. Score the models that *selected* the
edges (the ones shipped before the round's retraining), not models trained on them. ``--json``
writes the numbers too."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from rg_lab.train.config import PLANNER_THRESHOLD as THRESHOLD


def shard_range(text: str) -> range:
    lo, _, hi = text.partition("-")
    return range(int(lo), int(hi or lo) + 1)


def selected_rows(folder: Path, obj: str, shards: range) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    from rg_lab.data.dataset import read_shard

    starts, goals, labels = [], [], []
    for k in shards:
        path = folder / f"{obj}-{k:05d}.parquet"
        if not path.exists():
            continue
        table, meta = read_shard(path)
        sel = np.array([kind == "selected" for kind in (meta.sampling.get("kinds") or [])], dtype=bool)
        if sel.size != len(table.label) or not sel.any():
            continue
        starts.append(np.asarray(table.start)[sel])
        goals.append(np.asarray(table.goal)[sel])
        labels.append(np.asarray(table.label)[sel])
    if not starts:
        return np.zeros((0, 7)), np.zeros((0, 7)), np.zeros(0)
    return np.concatenate(starts), np.concatenate(goals), np.concatenate(labels).astype(float)


def calibration(scores: np.ndarray, labels: np.ndarray, threshold: float = THRESHOLD) -> dict:
    above = scores >= threshold
    return {"edges": int(len(labels)), "reached": float(labels.mean()), "mean_score": float(scores.mean()),
            "rated_above": int(above.sum()), "reached_above": float(labels[above].mean()) if above.any() else None,
            "rated_below": int((~above).sum()), "reached_below": float(labels[~above].mean()) if (~above).any() else None}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("models", nargs="+", help=".pt model files (NAME.pt: 'unified' or an object's name)")
    p.add_argument("--data", required=True, help="dataset folder of shards")
    p.add_argument("--shards", required=True, help="shard indices, e.g. 7-8 or 4")
    p.add_argument("--objects", default="cube,cube_w_opening,mug,rectangular,rectangular2")
    p.add_argument("--json", default=None)
    a = p.parse_args(argv)
    import torch

    from rg_planner.learn import registry

    torch.set_num_threads(1)
    out: dict = {}
    for obj in [o for o in a.objects.split(",") if o]:
        s, g, y = selected_rows(Path(a.data), obj, shard_range(a.shards))
        if not len(y):
            continue
        for path in a.models:
            name = Path(path).stem
            if name not in ("unified", obj):
                continue
            r = calibration(np.asarray(registry.load_scorer(path).score(obj, s, g), dtype=float), y)
            out[f"{obj}/{name}"] = r
            fmt = lambda v: "n/a" if v is None else f"{v:.2f}"  # noqa: E731
            print(f"{obj}, model {name}: {r['edges']} selected edges, reached {r['reached']:.2f}, mean score "
                  f"{r['mean_score']:.2f}; rated >= {THRESHOLD}: {r['rated_above']}, reached {fmt(r['reached_above'])}; "
                  f"below: {r['rated_below']}, reached {fmt(r['reached_below'])}")
    if a.json:
        Path(a.json).write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
