"""Score trained models on one dataset's validation split (the split training uses: by pose-pair
group, 10 %, seed 0), e.g. an old model on new data:

    uv run python benchmarks/score_models.py --data data/reach_planner \\
        runs/init_models/unified.pt services/planner/src/rg_planner/models/unified.pt

Prints per model the pooled ROC AUC, the mean of the per-object AUCs, and precision / recall at
the planner's 0.75, with the scores the planner gets (``registry.load_scorer``: prior correction
and temperature of each model). ``--json PATH`` writes them too."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("models", nargs="+", help=".pt model files")
    p.add_argument("--data", required=True, help="dataset folder of shards")
    p.add_argument("--val-fraction", type=float, default=0.1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", default=None)
    a = p.parse_args(argv)
    import torch

    from rg_lab.data.dataset import read_dataset
    from rg_lab.train.metrics import evaluate, split_by_group
    from rg_planner.learn import registry

    torch.set_num_threads(1)
    t = read_dataset(a.data).table
    _, val = split_by_group(t.group_keys(), a.val_fraction, a.seed)
    objects = sorted(set(t.object[val].tolist()))
    order = np.concatenate([val[t.object[val] == o] for o in objects])
    out = {}
    for path in a.models:
        scorer = registry.load_scorer(path)
        probs = np.concatenate([scorer.score(o, t.start[val][t.object[val] == o], t.goal[val][t.object[val] == o])
                                for o in objects])
        m = evaluate(t.label[order], probs, t.object[order])
        # evaluate() splits by object only when there are several
        per = {o: v["auc"] for o, v in m["per_object"].items()} if "per_object" in m else {objects[0]: m["auc"]}
        out[path] = {"rows": int(len(order)), "auc": m["auc"], "object_auc_mean": float(np.mean(list(per.values()))),
                     "per_object_auc": per, "precision@0.75": m["precision@0.75"], "recall@0.75": m["recall@0.75"]}
        r = out[path]
        print(f"{path}: {r['rows']} rows, AUC {r['auc']:.3f}, per-object mean {r['object_auc_mean']:.3f} "
              f"({', '.join(f'{o} {v:.3f}' for o, v in per.items())}), precision@0.75 {r['precision@0.75']:.3f}, "
              f"recall@0.75 {r['recall@0.75']:.3f}")
    if a.json:
        Path(a.json).write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
