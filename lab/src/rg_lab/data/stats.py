"""What a reachability dataset holds: pairs, positive rates before and after rebalancing,
how episodes ended, and what the simulation cost.

    rg lab stats data/reach [--markdown data/reach/README.md] [--json FILE]

* **before rebalancing**: the sampled pairs only (``source == "sampled"``), i.e. the controller's
  success rate on random pairs of the sampling distribution;
* **after rebalancing**: sampled + rebalanced pairs (the noisy copies near positives), what
  training sees before its class-balanced batches;
* **near-positive rate**: the reach rate of the rebalanced pairs alone: how often a pair within
  3 mm / 10 deg of a reached pair is reached itself (a measure of how smooth the label is);
* **episodes**: simulated episodes including grasp failures (from the shards' metadata);
* **by edge kind** (planner-edge shards, ``--distribution planner``): pairs and positive rate of
  the sampled pairs per kind (rotation, translation, weighted, goal, uniform), from each shard's
  ``sampling.kinds``.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from rg_lab.data.dataset import SOURCE_REBALANCED, SOURCE_SAMPLED, Dataset, read_dataset


def _rate(labels: np.ndarray) -> float:
    return float(labels.mean()) if len(labels) else float("nan")


def object_stats(ds: Dataset, obj: str) -> dict[str, Any]:
    t = ds.table
    m = t.object == obj
    sampled = m & (t.source == SOURCE_SAMPLED)
    rebal = m & (t.source == SOURCE_REBALANCED)
    metas = [x for x in ds.metas if x.object == obj]
    reasons = Counter(str(r) for r in t.reason[sampled]) if t.reason is not None else Counter()
    return {
        "shards": len(metas),
        "pairs": int(m.sum()),
        "sampled_pairs": int(sampled.sum()),
        "sampled_positives": int(t.label[sampled].sum()),
        "positive_rate_before_rebalancing": _rate(t.label[sampled]),
        "rebalanced_pairs": int(rebal.sum()),
        "rebalanced_positives": int(t.label[rebal].sum()),
        "near_positive_rate": _rate(t.label[rebal]),
        "positive_rate_after_rebalancing": _rate(t.label[m]),
        "episodes": int(sum(int(x.sampling.get("pairs", 0)) for x in metas)),
        "grasp_failures": int(sum(int(x.extra.get("grasp_failures", 0)) for x in metas)),
        "unhealthy": int(sum(int(x.extra.get("unhealthy", 0)) for x in metas)),
        "sim_wall_s": float(sum(float(x.extra.get("wall_s", 0.0)) for x in metas)),
        "sampled_reasons": dict(sorted(reasons.items())),
    }


def kind_stats(ds: Dataset) -> dict[str, dict[str, dict[str, int]]]:
    """``{object: {kind: {"pairs", "positives"}}}`` over the sampled rows of the shards that list
    their rows' kinds (planner-edge shards; empty for uniform data). A shard whose kind list does
    not match its rows is an error (``Dataset.row_kinds``)."""
    t = ds.table
    kinds = ds.row_kinds()
    out: dict[str, dict[str, dict[str, int]]] = {}
    listed = (t.source == SOURCE_SAMPLED) & (kinds != None)  # noqa: E711 - elementwise on an object array
    for o in sorted(set(t.object[listed].tolist())):
        per = out.setdefault(o, {})
        for k in sorted(set(kinds[listed & (t.object == o)].tolist())):
            m = listed & (t.object == o) & (kinds == k)
            per[str(k)] = {"pairs": int(m.sum()), "positives": int(t.label[m].sum())}
    return out


def relabel_stats(ds: Dataset) -> dict[str, Any] | None:
    """What ``rg lab relabel`` changed (None when no shard was relabelled): shards, rows run again,
    rows kept (grasped), reached before and after, labels that changed."""
    rel = [m.extra["relabelled_from"] for m in ds.metas if isinstance(m.extra.get("relabelled_from"), dict)]
    if not rel:
        return None
    kept = sum(n for m, n in zip(ds.metas, ds.shard_rows) if isinstance(m.extra.get("relabelled_from"), dict))
    return {"shards": len(rel), "rows": sum(int(r.get("rows", 0)) for r in rel), "kept": kept,
            "positives_before": sum(int(r.get("positives_before", 0)) for r in rel),
            "labels_changed": sum(int(r.get("labels_changed", 0)) for r in rel),
            "from_physics": sorted({json.dumps(r.get("physics"), sort_keys=True) for r in rel})}


def dataset_stats(ds: Dataset) -> dict[str, Any]:
    per = {o: object_stats(ds, o) for o in ds.objects}
    t = ds.table
    sampled = t.source == SOURCE_SAMPLED
    total = {
        "pairs": len(t),
        "sampled_pairs": int(sampled.sum()),
        "positive_rate_before_rebalancing": _rate(t.label[sampled]),
        "positive_rate_after_rebalancing": _rate(t.label),
        "episodes": sum(s["episodes"] for s in per.values()),
        "sim_wall_s": sum(s["sim_wall_s"] for s in per.values()),
        "generator_seeds": sorted({int(m.generator_seed) for m in ds.metas}),
        "controller_versions": len({m.controller_version for m in ds.metas}),
        "physics": sorted({json.dumps(m.physics, sort_keys=True) for m in ds.metas}),
        "relabelled": relabel_stats(ds),
    }
    return {"objects": per, "total": total, "by_kind": kind_stats(ds)}


def _pct(x: float) -> str:
    return "n/a" if not np.isfinite(x) else f"{100 * x:.1f} %"


def _relabel_lines(rel: dict[str, Any] | None) -> list[str]:
    if not rel:
        return []
    return [f"Relabelled (`rg lab relabel`): {rel['shards']} shards' {rel['rows']:,} pairs simulated again, "
            f"{rel['kept']:,} grasped; {rel['positives_before']:,} reached before, {rel['labels_changed']:,} labels "
            f"changed; the pairs were first simulated with physics {', '.join(rel['from_physics'])}.", ""]


def markdown(stats: dict[str, Any], folder: str) -> str:
    tot = stats["total"]
    lines = [
        f"# Reachability dataset `{folder}`",
        "",
        f"Written by `rg lab stats {folder} --markdown ...`; format: `rg_planner/learn/dataset.py`.",
        "",
        f"{tot['pairs']:,} labelled pairs (before symmetry augmentation) from {tot['episodes']:,} simulated episodes "
        f"({tot['sim_wall_s'] / 3600:.1f} h of simulation wall time); generator seeds {tot['generator_seeds']}; "
        f"physics {', '.join(tot['physics'])}.",
        "",
        *_relabel_lines(tot.get("relabelled")),
        "| object | pairs | sampled (reached) | positive rate before rebalancing | rebalanced (reached) | "
        "near-positive rate | positive rate after rebalancing | grasp failures / episodes | sampled: how episodes ended |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for o, s in stats["objects"].items():
        reasons = ", ".join(f"{k} {v}" for k, v in s["sampled_reasons"].items())
        lines.append(
            f"| {o} | {s['pairs']:,} | {s['sampled_pairs']:,} ({s['sampled_positives']:,}) | "
            f"{_pct(s['positive_rate_before_rebalancing'])} | {s['rebalanced_pairs']:,} ({s['rebalanced_positives']:,}) | "
            f"{_pct(s['near_positive_rate'])} | {_pct(s['positive_rate_after_rebalancing'])} | "
            f"{s['grasp_failures']:,} / {s['episodes']:,} | {reasons} |")
    lines += [
        f"| **all** | {tot['pairs']:,} | {tot['sampled_pairs']:,} | {_pct(tot['positive_rate_before_rebalancing'])} | | | "
        f"{_pct(tot['positive_rate_after_rebalancing'])} | | |",
        "",
        "Before rebalancing: sampled pairs only. After: sampled + rebalanced (noisy copies, 3 mm / 10 deg, of every "
        "reached sampled pair). Near-positive rate: how often such a copy is reached itself.",
        "",
    ]
    by_kind = stats.get("by_kind") or {}
    if by_kind:
        kinds = sorted({k for per in by_kind.values() for k in per})
        lines += ["Sampled pairs by edge kind (planner-edge shards): pairs (positive rate).", "",
                  "| object | " + " | ".join(kinds) + " |", "|---|" + "---|" * len(kinds)]
        for o, per in by_kind.items():
            cells = [f"{per[k]['pairs']:,} ({_pct(per[k]['positives'] / per[k]['pairs'])})" if k in per else "–"
                     for k in kinds]
            lines.append(f"| {o} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="rg lab stats", description=__doc__.split("\n\n")[0])
    p.add_argument("folder", help="dataset folder of shards")
    p.add_argument("--markdown", default=None, help="also write the table to this Markdown file")
    p.add_argument("--json", default=None, help="also write the numbers as JSON")
    a = p.parse_args(argv)
    stats = dataset_stats(read_dataset(a.folder))
    text = markdown(stats, a.folder)
    print(text)
    if a.markdown:
        Path(a.markdown).write_text(text)
    if a.json:
        Path(a.json).write_text(json.dumps(stats, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
