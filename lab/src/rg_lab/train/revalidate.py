"""Recompute a trained model's validation metrics from its weights and write them into its sidecar.

    rg lab revalidate --models services/planner/src/rg_planner/models [NAME ...]

The validation split is rebuilt as ``train.py`` drew it (the sidecar's shards, object filter,
``split_by_group`` with its seed and fraction; the shards must be the recorded ones, same
SHA-256), scored through the planner's path (``registry.load_scorer``: the seed-0 sampler cloud,
the model's prior correction and temperature), and ``evaluate`` gives the metrics. For when the
metrics code changes after training: the weights, and so the planner's scores, stay as they are;
the sidecar's ``metrics`` are replaced (the earlier ones kept as ``metrics_at_training``) and
``revalidated_utc`` is set, and the model card is rewritten (``--no-card``: not).
"""

from __future__ import annotations

import argparse
import json
import sys
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from rg_planner.learn import registry
from rg_lab.train.card import file_sha256, write_card
from rg_lab.data.dataset import read_dataset
from rg_lab.train.train import _json_safe, evaluate, split_by_group
from rg_lab.train.train_all import resolve_data_dir


def validation_metrics(pt: Path, side: dict[str, Any]) -> dict[str, Any]:
    """The metrics of the weights at ``pt`` on the validation split its sidecar ``side`` records."""
    ds_info = side.get("dataset") or {}
    if not ds_info.get("files"):
        raise ValueError(f"{pt.name}: the sidecar lists no training shards")
    data_dir = resolve_data_dir(ds_info["dir"])
    paths = [data_dir / f["name"] for f in ds_info["files"]]
    missing = [p.name for p in paths if not p.is_file()]
    if missing:
        raise FileNotFoundError(f"{pt.name}: training shards missing from {data_dir}: {missing[:5]}")
    changed = [p.name for p, f in zip(paths, ds_info["files"]) if file_sha256(p) != f["sha256"]]
    if changed:
        raise ValueError(f"{pt.name}: shards changed since training: {changed[:5]}")
    table = read_dataset(paths, ds_info.get("objects_filter")).table
    table = table.select(np.isin(table.object, side["objects"]))
    settings = side["settings"]
    _, val = split_by_group(table.group_keys(), settings["val_fraction"], settings["seed"])
    if len(val) != side["data"]["val_rows"]:
        raise ValueError(f"{pt.name}: rebuilt {len(val)} validation rows, the sidecar records {side['data']['val_rows']}")
    scorer = registry.load_scorer(str(pt))
    objects = table.object[val]
    probs = np.empty(len(val))
    for o in sorted(set(objects.tolist())):
        sel = objects == o
        probs[sel] = scorer.score(o, table.start[val][sel], table.goal[val][sel])
    return _json_safe(evaluate(table.label[val], probs, objects))


def revalidate(pt: Path, log=print) -> dict[str, Any]:
    side_path = pt.with_suffix(registry.SIDECAR_SUFFIX)
    side = json.loads(side_path.read_text())
    metrics = validation_metrics(pt, side)
    old = side.get("metrics") or {}
    side.setdefault("metrics_at_training", old)
    side["metrics"] = metrics
    side["revalidated_utc"] = datetime.now(UTC).isoformat(timespec="seconds")
    side_path.write_text(json.dumps(side, indent=2) + "\n")
    log(f"{pt.stem}: val AUC {metrics['auc']:.4f} (sidecar had {old.get('auc')}), accuracy {metrics['accuracy']:.4f} "
        f"(had {old.get('accuracy')}), precision@0.75 {metrics.get('precision@0.75')} (had {old.get('precision@0.75')})")
    return metrics


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="rg lab revalidate", description=__doc__.split("\n\n")[0])
    p.add_argument("--models", default=str(registry.PACKAGE_MODELS_DIR), help="models folder (default: the package's)")
    p.add_argument("names", nargs="*", help="models to revalidate (default: every NAME.pt in the folder)")
    p.add_argument("--no-card", action="store_true", help="do not rewrite the model card")
    a = p.parse_args(argv)
    folder = Path(a.models)
    names = a.names or sorted(q.stem for q in folder.glob(f"*{registry.MODEL_SUFFIX}"))
    if not names:
        print(f"no models in {folder}")
        return 2
    for n in names:
        revalidate(folder / f"{n}{registry.MODEL_SUFFIX}")
    if not a.no_card:
        print(write_card(folder))
    return 0


if __name__ == "__main__":
    sys.exit(main())
