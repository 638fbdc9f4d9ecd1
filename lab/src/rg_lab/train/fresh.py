"""Check a trained model on fresh pose pairs simulated after training.

    rg lab fresh --model NAME [--object OBJ ...] [--pairs 200] [--seed 12345] \\
        [--processes 2] [--steps 600] [--distribution uniform|planner] [--out FILE.json] [--cache runs/fresh]

The issue's acceptance test: on ``--pairs`` fresh pairs per object, the classifier's precision at
the planner's threshold (0.75) - when it says reachable, does the controller get there?

* **Pairs**: :func:`sampling.sample_pairs` with generator seed ``--seed``, which must differ from
  every generator seed of the model's training data (its sidecar lists them): independent
  streams (``sampling.shard_rng``), so no training pair is redrawn.
* **Episodes**: exactly datagen's (``datagen.generate`` with ``rebalance=0``: the sim batch API,
  ``AimAndRollPolicy``, the controller's own termination test as the label, the settled start as
  the pair's start; grasp failures are not controller outcomes and are left out). Shards are
  written to ``--cache``/seed<S>-pairs<N>-steps<T>/ and reused, so the per-object models and the
  unified model are scored on the same simulated pairs and the simulation runs once per object.
  Grasp failures are topped up with further shards until ``--pairs`` episodes count (at most
  ``MAX_ROUNDS`` shards); the first ``--pairs`` in shard order are used.
* **Scoring**: ``registry.load_scorer`` (the planner's path: the object's seed-0 sampler cloud,
  farthest-point sampled) on (settled start, goal).
* **Distribution** (``--distribution``): uniform pairs (the facts sheet's) or the planner's own
  edges (``planner_edges``: steps from feasible tree poses, goal connections, uniform pairs);
  with the latter the report adds, per edge kind, the share of candidate edges the classifier
  rates above the threshold, precision and recall there.
* **Report** per object: pairs, reached (positive rate), number predicted reachable at the
  threshold, precision there with a 95 % Wilson interval, recall, ROC AUC, accuracy, and a note
  when the evidence is thin (few or no pairs predicted reachable, no pair reached, fewer usable
  pairs than asked). Written as JSON (default ``NAME.fresh.json`` beside the model, merged with
  the results of other objects for the same weights and settings), which ``card.py`` puts in the
  model card; the card beside the model is rewritten (``--no-card``: not).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from rg_lab.train.card import CARD_NAME, FEW_POSITIVES, FRESH_SUFFIX, file_sha256, wilson_interval, write_card
from rg_lab.data.dataset import PairTable, read_dataset, shard_paths

DEFAULT_SEED = 12345
DEFAULT_PAIRS = 200
PLANNER_THRESHOLD = 0.75
DEFAULT_CACHE = Path("runs") / "fresh"
MAX_ROUNDS = 6
"""Shards drawn per object at most (the first, then top-ups for grasp failures)."""
MIN_USABLE_RATE = 0.2
"""Top-ups assume at least this fraction of episodes is usable (grasp succeeded)."""


# ------------------------------------------------------------------------ simulation
def cache_folder(cache: str | Path, seed: int, pairs: int, steps: int, distribution: str = "uniform") -> Path:
    tail = "" if distribution == "uniform" else f"-{distribution}"
    return Path(cache) / f"seed{seed}-pairs{pairs}-steps{steps}{tail}"


def simulate_fresh(object_name: str, pairs: int, seed: int, steps: int, processes: int, folder: str | Path,
                   log: Callable[[str], None] = print, progress: bool = False, runner=None,
                   distribution: str = "uniform") -> tuple[PairTable, dict[str, Any]]:
    """``pairs`` usable episodes of fresh pairs (fewer only if ``MAX_ROUNDS`` shards do not give
    them) and counts ``{"episodes", "grasp_failures", "unhealthy", "shards", "kinds"}`` (``kinds``:
    each returned pair's edge kind with the planner distribution, else None)."""
    from rg_lab.data.datagen import DatagenConfig, controller_version, generate, physics_matches, sim_physics

    folder = Path(folder)
    ctl = controller_version()
    physics = sim_physics()
    kw = {"runner": runner} if runner is not None else {}
    per = pairs
    for rnd in range(MAX_ROUNDS):
        cfg = DatagenConfig(object_name, shards=rnd + 1, pairs_per_shard=per, rebalance=0, seed=seed, steps=steps,
                            processes=processes, distribution=distribution)
        generate(cfg, folder, progress=progress, log=log, physics=physics, ctl_version=ctl, **kw)
        paths = shard_paths(folder, [object_name])[: rnd + 1]
        ds = read_dataset(paths)
        stale = sorted({m.controller_version for m in ds.metas} - {ctl})
        if stale:
            raise RuntimeError(f"{folder} holds episodes of another controller version; delete it or pass another --cache")
        if any(not physics_matches(m.physics, physics) for m in ds.metas):
            raise RuntimeError(f"{folder} holds episodes simulated with other physics (grasp force, time step); "
                               "delete it or pass another --cache")
        episodes = sum(int(m.sampling.get("pairs", 0)) for m in ds.metas)
        if len(ds) >= pairs:
            break
        rate = max(MIN_USABLE_RATE, len(ds) / episodes if episodes else 1.0)
        per = math.ceil((pairs - len(ds)) / rate * 1.1) + 1
        log(f"{object_name}: {len(ds)} usable of {episodes} episodes; drawing {per} more")
    counts = {
        "episodes": episodes,
        "grasp_failures": sum(int(m.extra.get("grasp_failures", 0)) for m in ds.metas),
        "unhealthy": sum(int(m.extra.get("unhealthy", 0)) for m in ds.metas),
        "shards": len(ds.metas),
        "controller_version": ctl,
        "physics": physics,
    }
    n = min(pairs, len(ds))
    kinds = ds.row_kinds()[:n]
    counts["kinds"] = kinds.tolist() if all(k is not None for k in kinds) else None
    return ds.table.select(np.arange(n)), counts


# ------------------------------------------------------------------------ metrics
def fresh_metrics(labels: np.ndarray, probs: np.ndarray, threshold: float = PLANNER_THRESHOLD,
                  requested: int | None = None) -> dict[str, Any]:
    from rg_lab.train.train import binary_metrics, roc_auc

    labels = np.asarray(labels).astype(int)
    probs = np.asarray(probs, dtype=float)
    n = len(labels)
    at = binary_metrics(labels, probs, threshold)
    half = binary_metrics(labels, probs, 0.5)
    pred = at["tp"] + at["fp"]
    ci = wilson_interval(at["tp"], pred)
    auc = roc_auc(labels, probs)
    notes = []
    if requested is not None and n < requested:
        notes.append(f"only {n} of {requested} pairs usable (grasp failures)")
    if pred == 0:
        notes.append(f"no pair predicted reachable at {threshold}: precision undefined")
    elif pred < FEW_POSITIVES:
        notes.append(f"only {pred} of {n} pairs predicted reachable: precision {at['tp'] / pred:.2f} is a rough "
                     f"estimate (95 % CI {ci[0]:.2f}-{ci[1]:.2f})")
    if int(labels.sum()) == 0:
        notes.append("no pair reached: recall and AUC undefined")

    def clean(x):
        return None if isinstance(x, float) and not math.isfinite(x) else x

    return {
        "pairs": n,
        "positives": int(labels.sum()),
        "positive_rate": clean(float(labels.mean())) if n else None,
        "predicted_positive": pred,
        "tp": at["tp"], "fp": at["fp"], "fn": at["fn"], "tn": at["tn"],
        "precision": clean(at["precision"]),
        "precision_ci95": list(ci) if ci else None,
        "recall": clean(at["recall"]),
        "accuracy": clean(at["accuracy"]),
        "auc": clean(auc),
        "precision@0.5": clean(half["precision"]),
        "recall@0.5": clean(half["recall"]),
        "mean_score": clean(float(probs.mean())) if n else None,
        "share_above_threshold": clean(pred / n) if n else None,
        "note": "; ".join(notes),
    }


def per_kind_metrics(kinds: list[str], labels: np.ndarray, probs: np.ndarray, threshold: float) -> dict[str, Any]:
    """Per edge kind (planner distribution): pairs, reached, the share the classifier rates above
    the threshold (how many of the RRT's candidate edges of that kind it lets through), precision
    and recall there, ROC AUC."""
    kinds_arr = np.asarray(kinds, dtype=object)
    out = {}
    for k in sorted(set(kinds)):
        sel = kinds_arr == k
        m = fresh_metrics(np.asarray(labels)[sel], np.asarray(probs)[sel], threshold)
        out[k] = {key: m[key] for key in ("pairs", "positives", "share_above_threshold", "precision", "recall", "auc")}
    return out


# ------------------------------------------------------------------------ the check
def check_model(model: str, objects: list[str] | None = None, pairs: int = DEFAULT_PAIRS, seed: int = DEFAULT_SEED,
                steps: int | None = None, processes: int = 2, cache: str | Path = DEFAULT_CACHE,
                threshold: float = PLANNER_THRESHOLD, log: Callable[[str], None] = print, progress: bool = False,
                runner=None, distribution: str = "uniform") -> dict[str, Any]:
    """Simulate and score; returns the JSON document (not written)."""
    from rg_planner.learn import registry
    from rg_lab.data.datagen import DEFAULT_STEPS
    from rg_lab.data.symmetry import TRAINING_EXCLUDED

    steps = DEFAULT_STEPS if steps is None else steps
    path = registry.model_path(model)
    side_path = path.with_suffix(".json")
    info = json.loads(side_path.read_text()) if side_path.is_file() else {}
    data = info.get("data") or {}
    train_seeds = [int(s) for s in data.get("generator_seeds") or []]
    if seed in train_seeds:
        raise ValueError(f"--seed {seed} is a generator seed of {path.stem}'s training data ({train_seeds}): not fresh")
    if not info:
        log(f"warning: {path} has no sidecar: cannot check the seed against the training data's")
    objects = list(objects or info.get("objects") or [])
    if not objects:
        raise ValueError("no objects: pass --object (the model has no sidecar naming its training objects)")
    bad = [o for o in objects if o in TRAINING_EXCLUDED]
    if bad:
        raise ValueError(f"{bad} cannot be simulated by datagen (the unseen test object)")
    scorer = registry.load_scorer(str(path))
    folder = cache_folder(cache, seed, pairs, steps, distribution)
    results: dict[str, Any] = {}
    ctl = physics = None
    for o in objects:
        table, counts = simulate_fresh(o, pairs, seed, steps, processes, folder, log=log, progress=progress, runner=runner,
                                       distribution=distribution)
        ctl, physics = counts.pop("controller_version"), counts.pop("physics")
        kinds = counts.pop("kinds")
        probs = scorer.score(o, table.start, table.goal) if len(table) else np.zeros(0)
        r = fresh_metrics(table.label, probs, threshold, requested=pairs)
        r.update(counts)
        if kinds is not None:
            r["by_kind"] = per_kind_metrics(kinds, table.label, probs, threshold)
        results[o] = r
        log(f"{path.stem} on {r['pairs']} fresh {o} pairs: {r['positives']} reached, {r['predicted_positive']} predicted "
            f"reachable at {threshold}, precision {_f(r['precision'])}, recall {_f(r['recall'])}, AUC {_f(r['auc'])}"
            + (f" ({r['note']})" if r["note"] else ""))
    train_ctl = data.get("controller_versions")
    return {
        "model": path.stem,
        "model_sha256": file_sha256(path),
        "threshold": threshold,
        "seed": seed,
        "training_generator_seeds": train_seeds,
        "pairs_requested": pairs,
        "distribution": distribution,
        "steps": steps,
        "controller_version": ctl,
        "controller_matches_training": None if not train_ctl else ctl in train_ctl,
        "physics": physics,
        "created_utc": datetime.now(UTC).isoformat(timespec="seconds"),
        "results": results,
    }


def _f(x: Any) -> str:
    return "n/a" if x is None else f"{x:.3f}"


def merge_write(doc: dict[str, Any], out: Path) -> dict[str, Any]:
    """Write ``doc``, keeping other objects' results from an existing file of the same weights
    and settings."""
    old = None
    if out.is_file():
        try:
            old = json.loads(out.read_text())
        except ValueError:
            old = None
    same = ("model_sha256", "threshold", "seed", "pairs_requested", "steps", "controller_version", "distribution")
    if old and all(old.get(k) == doc.get(k) for k in same):
        doc = {**doc, "results": {**(old.get("results") or {}), **doc["results"]}}
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.tmp")
    tmp.write_text(json.dumps(doc, indent=2) + "\n")
    tmp.replace(out)
    return doc


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="rg lab fresh", description=__doc__.split("\n\n")[0])
    p.add_argument("--model", required=True, help="model name (registry) or .pt path")
    p.add_argument("--object", nargs="+", default=None, help="objects (default: the model's training objects)")
    p.add_argument("--pairs", type=int, default=DEFAULT_PAIRS, help="usable episodes per object")
    p.add_argument("--seed", type=int, default=DEFAULT_SEED, help="pair generator seed (not one of the training data's)")
    p.add_argument("--processes", type=int, default=2)
    p.add_argument("--steps", type=int, default=None, help="control-step budget per episode (default: datagen's)")
    p.add_argument("--threshold", type=float, default=PLANNER_THRESHOLD)
    p.add_argument("--distribution", choices=("uniform", "planner"), default="uniform",
                   help="fresh pairs as datagen draws them: uniform pairs or the planner's own edges (the card then "
                        "reports, per edge kind, the share of candidate edges rated above the threshold)")
    p.add_argument("--cache", default=str(DEFAULT_CACHE), help="folder for the simulated shards (default: %(default)s)")
    p.add_argument("--out", default=None, help="JSON file (default: NAME.fresh.json beside the model)")
    p.add_argument("--no-card", action="store_true", help="do not rewrite the model card beside the model")
    p.add_argument("--progress", action="store_true", help="episode progress bar")
    a = p.parse_args(argv)
    if a.pairs < 1:
        raise SystemExit("--pairs must be >= 1")
    from rg_planner.learn import registry

    doc = check_model(a.model, a.object, a.pairs, a.seed, a.steps, a.processes, a.cache, a.threshold, progress=a.progress,
                      distribution=a.distribution)
    path = registry.model_path(a.model)
    out = Path(a.out) if a.out else path.with_name(f"{path.stem}{FRESH_SUFFIX}")
    merge_write(doc, out)
    print(f"wrote {out}")
    if not a.no_card and out.parent == path.parent:
        print(f"model card: {write_card(path.parent)}")
    elif not a.no_card and (path.parent / CARD_NAME).is_file():
        print(f"note: {out} is not beside the model; the card in {path.parent} does not include it")
    return 0


if __name__ == "__main__":
    sys.exit(main())
