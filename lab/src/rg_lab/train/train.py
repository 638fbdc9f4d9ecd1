"""Train the reachability classifier on a folder of pair shards.

    rg lab train --data DIR --object cube|cube_w_opening|mug|rectangular|rectangular2|unified \\
        --out services/planner/src/rg_planner/models/NAME.pt [--resume] [--epochs 100] [--device cpu|cuda]

* **Split** (paper: 90 / 10): by pose pair *before* augmentation, over groups of rows that are
  copies of one another: a rebalanced pair goes with the positive it was drawn near (it is a
  near-copy), and symmetry copies are made on the fly from training rows only. No group is in
  both sets (:func:`split_by_group`).
* **Batches**: class-balanced (half positives, half negatives, each drawn uniformly), every row
  rotated by a random element of its object's symmetry group (``symmetry.py``) and paired with one
  of several FPS subsets of one of several cloud samples (``--cloud-samples`` x ``--cloud-copies``).
  The network thus learns a balanced prior (corrected afterwards, below).
* **Reported probabilities**: the network's output is corrected from the batches' class prior
  to the data's own positive rate per object (``prior.py``, Bayes' rule for label shift, no free
  parameter); validation metrics, the saved model and the planner's scores all use the
  corrected probability, so the planner's 0.75 means a 75 % chance of reaching the goal.
  After each epoch a temperature is fitted to the validation pairs of the sampling distribution
  (``prior.fit_temperature``; ``--no-calibrate``: none), since a network trained this long is
  over-confident on unseen pairs; the validation metrics at 0.5 / 0.75 use the calibrated score
  (one fitted scalar; the fresh pairs of ``fresh.py`` are the held-out check).
* **Loss / optimiser**: BCE on logits, Adam. ``--lr 1e-3`` (ours; the authors' 1e-5 over ~10^6
  GPU steps is far too slow for a CPU run; Adam at 1e-3 with batch norm trains this size of
  network stably).
* **Validation** each epoch on the untouched validation rows with the inference cloud (the
  deterministic FPS of cloud sample 0, what ``LearnedScorer`` uses): accuracy, precision,
  recall at 0.5 and at the planner's 0.75, ROC AUC (rank formula, ties averaged). Early stopping on
  validation AUC (``--patience`` epochs without improvement).
* **Outputs**: the best model (by validation AUC) at ``--out`` whenever it improves, and a JSON
  sidecar ``NAME.json`` beside it (data size, metrics, settings, history) for the model card;
  a checkpoint after every epoch at ``--checkpoint`` (default ``runs/NAME/checkpoint.pt``)
  that ``--resume`` continues from (same settings and data required).
* CPU by default when no GPU is present, CUDA when it is (``--device``); seeded (``--seed``).

Point clouds come from ``--clouds DIR`` (``<object>.npy``, M x 3, metres, object frame) or, by
default, from the simulator's seeded surface sampler (``rg_common.object_geometry.sample_surface``).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from rg_planner.learn import prior
from rg_lab.data.dataset import SOURCE_SAMPLED, Dataset, PairTable, code_version, read_dataset
from rg_planner.learn.model import (
    ModelConfig,
    ReachabilityNet,
    cloud_bank,
    farthest_point_sample,
    parameter_count,
    save_model,
)
from rg_lab.data.symmetry import TRAINING_EXCLUDED, augment_pair, symmetry_group

UNIFIED = "unified"
PLANNER_THRESHOLD = 0.75
DEFAULT_CLOUD_POINTS = 1024
SIDECAR_SUFFIX = ".json"


# ------------------------------------------------------------------------ split and metrics
def split_by_group(groups: np.ndarray, val_fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Row indices ``(train, val)``: whole groups go to one side; about ``val_fraction`` of the
    groups (at least one when there are two or more) are validation."""
    if not 0.0 < val_fraction < 1.0:
        raise ValueError("val_fraction must be in (0, 1)")
    groups = np.asarray(groups, dtype=object)
    uniq, inverse = np.unique(groups.astype(str), return_inverse=True)
    rng = np.random.default_rng(seed)
    order = rng.permutation(len(uniq))
    n_val = round(val_fraction * len(uniq))
    if len(uniq) >= 2:
        n_val = min(max(n_val, 1), len(uniq) - 1)
    is_val_group = np.zeros(len(uniq), dtype=bool)
    is_val_group[order[:n_val]] = True
    val_rows = is_val_group[inverse]
    return np.flatnonzero(~val_rows), np.flatnonzero(val_rows)


def _average_ranks(x: np.ndarray) -> np.ndarray:
    """1-based ranks with ties given their average rank."""
    order = np.argsort(x, kind="mergesort")
    xs = x[order]
    ranks = np.empty(len(x), dtype=float)
    boundaries = np.flatnonzero(np.diff(xs) != 0) + 1
    starts = np.concatenate([[0], boundaries])
    ends = np.concatenate([boundaries, [len(x)]])
    for s, e in zip(starts, ends):
        ranks[order[s:e]] = 0.5 * (s + 1 + e)
    return ranks


def roc_auc(labels: np.ndarray, scores: np.ndarray) -> float:
    """Area under the ROC curve by the Mann-Whitney rank formula (ties count one half);
    NaN when only one class is present."""
    y = np.asarray(labels).astype(bool)
    s = np.asarray(scores, dtype=float)
    n1 = int(y.sum())
    n0 = len(y) - n1
    if n1 == 0 or n0 == 0:
        return float("nan")
    r = _average_ranks(s)
    return float((r[y].sum() - n1 * (n1 + 1) / 2.0) / (n1 * n0))


def binary_metrics(labels: np.ndarray, probs: np.ndarray, threshold: float = 0.5) -> dict[str, float]:
    y = np.asarray(labels).astype(bool)
    pred = np.asarray(probs) >= threshold
    tp = int(np.sum(pred & y))
    fp = int(np.sum(pred & ~y))
    fn = int(np.sum(~pred & y))
    tn = int(np.sum(~pred & ~y))
    n = len(y)
    return {
        "accuracy": (tp + tn) / n if n else float("nan"),
        "precision": tp / (tp + fp) if tp + fp else float("nan"),
        "recall": tp / (tp + fn) if tp + fn else float("nan"),
        "tp": tp, "fp": fp, "fn": fn, "tn": tn,
    }


def evaluate(labels: np.ndarray, probs: np.ndarray, objects: np.ndarray | None = None) -> dict[str, Any]:
    """Validation metrics: AUC, accuracy / precision / recall at 0.5 and at the planner's 0.75,
    and the same per object when there are several."""
    labels = np.asarray(labels)
    probs = np.asarray(probs)
    m: dict[str, Any] = {"n": len(labels), "positives": int(np.sum(labels)), "auc": roc_auc(labels, probs)}
    m.update(binary_metrics(labels, probs, 0.5))
    at = binary_metrics(labels, probs, PLANNER_THRESHOLD)
    m.update({f"{k}@{PLANNER_THRESHOLD}": at[k] for k in ("accuracy", "precision", "recall")})
    if objects is not None and len(set(objects.tolist())) > 1:
        m["per_object"] = {
            o: {"n": int(np.sum(objects == o)), "positives": int(np.sum(labels[objects == o])),
                "auc": roc_auc(labels[objects == o], probs[objects == o]),
                **{k: v for k, v in binary_metrics(labels[objects == o], probs[objects == o]).items() if k in ("accuracy", "precision", "recall")}}
            for o in sorted(set(objects.tolist()))
        }
    return m


SELECT_CHOICES = ("auc", "object_auc")


def selection_score(metrics: dict[str, Any], select: str) -> float:
    """The validation number model selection maximises (``-inf`` when undefined)."""
    if select == "auc":
        v = metrics["auc"]
    elif select == "object_auc":
        per = [m["auc"] for m in metrics.get("per_object", {}).values() if math.isfinite(m["auc"])]
        v = float(np.mean(per)) if per else metrics["auc"]
    else:
        raise ValueError(f"select must be one of {SELECT_CHOICES}, got {select!r}")
    return v if math.isfinite(v) else -math.inf


# ------------------------------------------------------------------------ settings
@dataclass(frozen=True)
class TrainConfig:
    epochs: int = 100
    steps_per_epoch: int | None = None
    """Batches per epoch (default: as many as the training rows fill)."""
    batch_size: int = 256
    lr: float = 1e-3
    weight_decay: float = 5e-4
    patience: int = 20
    """Stop after this many epochs without a better validation selection score."""
    min_delta: float = 1e-4
    val_fraction: float = 0.1
    seed: int = 0
    augment: bool = True
    cloud_samples: int = 4
    """Independent surface samples per object (default source: the sim sampler, seeds 0..k-1)."""
    cloud_copies: int = 16
    """FPS subsets (random starts) drawn from each cloud sample for training."""
    max_time_s: float | None = None
    """Stop (after the current epoch) once training has run this long."""
    select: str = "object_auc"
    """Model selection / early stopping on ``auc`` (pooled validation ROC AUC) or ``object_auc``
    (the mean of the per-object AUCs: how well pairs are ranked *within* an object, which is
    what the planner needs; a pooled AUC also rewards knowing that the cube is easier than the
    mug)."""
    model: ModelConfig = field(default_factory=ModelConfig)
    calibrate: bool = True
    """Fit a temperature to the validation pairs after each epoch (``prior.fit_temperature``):
    the saved model's scores and the validation metrics use it."""

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["model"] = self.model.to_dict()
        return d


# ------------------------------------------------------------------------ clouds
CloudSource = Callable[[str, int], np.ndarray]
"""``(object, sample index) -> (M, 3)`` object-frame cloud."""


def sim_cloud_source(name: str, sample: int) -> np.ndarray:
    from rg_common.object_geometry import sample_surface  # the planner does not depend on rg_sim

    return sample_surface(name, DEFAULT_CLOUD_POINTS, sample)


def folder_cloud_source(folder: str | Path) -> CloudSource:
    """Clouds from ``<folder>/<object>.npy`` (one fixed cloud: every sample index is the same)."""
    folder = Path(folder)

    def source(name: str, sample: int) -> np.ndarray:
        path = folder / f"{name}.npy"
        if not path.is_file():
            raise FileNotFoundError(f"no point cloud for {name!r} at {path}")
        return np.load(path)

    return source


@dataclass
class CloudBanks:
    """Per object: training subsets ``(K, P, 3)`` and the inference cloud ``(P, 3)``."""

    train: dict[str, np.ndarray]
    infer: dict[str, np.ndarray]


def build_cloud_banks(objects: list[str], source: CloudSource, cfg: TrainConfig, rng: np.random.Generator) -> CloudBanks:
    n = cfg.model.n_points
    train, infer = {}, {}
    for o in objects:
        samples = [np.asarray(source(o, k), dtype=float) for k in range(cfg.cloud_samples)]
        infer[o] = farthest_point_sample(samples[0], n)
        train[o] = np.concatenate([cloud_bank(s, n, cfg.cloud_copies, rng) for s in samples])
    return CloudBanks(train, infer)


# ------------------------------------------------------------------------ batches
class BalancedBatches:
    """Class-balanced batches of training rows, symmetry-augmented, with a cloud per row."""

    def __init__(self, table: PairTable, rows: np.ndarray, banks: CloudBanks, cfg: TrainConfig, rng: np.random.Generator) -> None:
        self.table = table
        self.rng = rng
        self.cfg = cfg
        self.banks = banks
        lab = table.label[rows].astype(bool)
        self.pos = rows[lab]
        self.neg = rows[~lab]
        if len(self.pos) == 0 or len(self.neg) == 0:
            raise ValueError(f"training needs both classes; got {len(self.pos)} positives and {len(self.neg)} negatives")
        self.groups = {o: symmetry_group(o) for o in set(table.object[rows].tolist())}

    def sample(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        b = self.cfg.batch_size
        n_pos = b // 2
        idx = np.concatenate([self.rng.choice(self.pos, n_pos), self.rng.choice(self.neg, b - n_pos)])
        self.rng.shuffle(idx)
        t = self.table
        starts, goals = t.start[idx], t.goal[idx]
        objs = t.object[idx]
        clouds = np.empty((b, self.cfg.model.n_points, 3))
        for o in set(objs.tolist()):
            sel = objs == o
            k = int(sel.sum())
            bank = self.banks.train[o]
            clouds[sel] = bank[self.rng.integers(0, len(bank), size=k)]
            if self.cfg.augment:
                grp = self.groups[o]
                g = grp[self.rng.integers(0, len(grp), size=k)]
                starts[sel], goals[sel] = augment_pair(starts[sel], goals[sel], g)
        return clouds, starts, goals, t.label[idx].astype(np.float32)


def predict(model: ReachabilityNet, table: PairTable, rows: np.ndarray, banks: CloudBanks, device: torch.device,
            batch: int = 1024) -> np.ndarray:
    """Probabilities for the given rows with each object's inference cloud (eval mode)."""
    model.eval()
    out = np.empty(len(rows))
    objs = table.object[rows]
    with torch.inference_mode():
        for o in set(objs.tolist()):
            sel = np.flatnonzero(objs == o)
            pts = torch.as_tensor(banks.infer[o], dtype=torch.float32, device=device)
            for i in range(0, len(sel), batch):
                r = rows[sel[i:i + batch]]
                s = torch.as_tensor(table.start[r], dtype=torch.float32, device=device)
                g = torch.as_tensor(table.goal[r], dtype=torch.float32, device=device)
                out[sel[i:i + batch]] = model.probability(pts, s, g).double().cpu().numpy()
    return out


# ------------------------------------------------------------------------ the loop
def _fingerprint(cfg: TrainConfig, objects: list[str], n_rows: int) -> dict[str, Any]:
    d = cfg.to_dict()
    d.pop("epochs")
    d.pop("max_time_s")
    d.pop("patience")
    return {"settings": d, "objects": objects, "rows": n_rows}


def _json_safe(x: Any) -> Any:
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_safe(v) for v in x]
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating,)):
        return _json_safe(float(x))
    return x


def _data_summary(ds: Dataset, table: PairTable, train_rows: np.ndarray, val_rows: np.ndarray, groups: np.ndarray) -> dict[str, Any]:
    def counts(values: np.ndarray) -> dict[str, int]:
        u, c = np.unique(values.astype(str), return_counts=True)
        return {str(k): int(v) for k, v in zip(u, c)}

    return {
        "shards": len(ds.paths),
        "rows": len(table),
        "positives": int(table.label.sum()),
        "train_rows": len(train_rows),
        "val_rows": len(val_rows),
        "train_groups": len(set(groups[train_rows].tolist())),
        "val_groups": len(set(groups[val_rows].tolist())),
        "by_object": counts(table.object),
        "by_source": counts(table.source),
        "controller_versions": sorted({m.controller_version for m in ds.metas}),
        "physics": sorted({json.dumps(m.physics, sort_keys=True) for m in ds.metas}),
        "generator_seeds": sorted({int(m.generator_seed) for m in ds.metas}),
    }


def default_device() -> str:
    return "cuda" if torch.cuda.is_available() else "cpu"


def train(
    data: Dataset,
    target: str,
    out: str | Path,
    cfg: TrainConfig | None = None,
    *,
    cloud_source: CloudSource = sim_cloud_source,
    checkpoint: str | Path | None = None,
    resume: bool = False,
    device: str | None = None,
    progress: bool = True,
    log: Callable[[str], None] = print,
) -> dict[str, Any]:
    """Train on ``data`` for ``target`` (an object name or ``unified``); returns the sidecar dict."""
    cfg = cfg or TrainConfig()
    out = Path(out)
    checkpoint = Path(checkpoint) if checkpoint else Path("runs") / out.stem / "checkpoint.pt"
    dev = torch.device(device or default_device())
    t_start = time.monotonic()

    table = data.table
    present = sorted(set(table.object.tolist()))
    if target == UNIFIED:
        objects = [o for o in present if o not in TRAINING_EXCLUDED]
    elif target in TRAINING_EXCLUDED:
        raise ValueError(f"{target!r} is the unseen test object and is never trained on")
    else:
        objects = [target] if target in present else []
    if not objects:
        raise ValueError(f"no training rows for {target!r} in the data (objects present: {present})")
    table = table.select(np.isin(table.object, objects))

    groups = table.group_keys()
    train_rows, val_rows = split_by_group(groups, cfg.val_fraction, cfg.seed)
    if len(val_rows) == 0:
        raise ValueError("too little data for a validation split")
    # scores are reported (and shipped) under the data's own class rates, not the batches' (prior.py)
    correction = prior.from_training_rows(table.object[train_rows], table.label[train_rows],
                                          table.source[train_rows] == SOURCE_SAMPLED)
    rng = np.random.default_rng(cfg.seed)
    torch.manual_seed(cfg.seed)
    banks = build_cloud_banks(objects, cloud_source, cfg, rng)
    batches = BalancedBatches(table, train_rows, banks, cfg, rng)
    steps = cfg.steps_per_epoch or max(1, math.ceil(len(train_rows) / cfg.batch_size))

    model = ReachabilityNet(cfg.model)
    model.to(dev)
    opt = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=cfg.lr, weight_decay=cfg.weight_decay)
    loss_fn = nn.BCEWithLogitsLoss()
    fingerprint = _fingerprint(cfg, objects, len(table))
    state: dict[str, Any] = {"epoch": 0, "best_auc": -math.inf, "best_epoch": None, "since_best": 0,
                             "history": [], "elapsed_s": 0.0, "best_metrics": None}
    if resume and checkpoint.is_file():
        ck = torch.load(checkpoint, map_location=dev, weights_only=True)
        if ck["fingerprint"] != fingerprint:
            raise ValueError(f"{checkpoint} was made with other settings or data; remove it or drop --resume")
        model.load_state_dict(ck["model"])
        opt.load_state_dict(ck["optimizer"])
        rng.bit_generator.state = ck["numpy_rng"]
        torch.set_rng_state(ck["torch_rng"])
        state = ck["state"]
        log(f"resumed from {checkpoint} after epoch {state['epoch']} (best val AUC {state['best_auc']:.4f})")
    elif resume:
        log(f"no checkpoint at {checkpoint}; starting afresh")

    summary = _data_summary(data, table, train_rows, val_rows, groups)
    log(f"{target}: {summary['train_rows']} train / {summary['val_rows']} val rows "
        f"({summary['positives']} positives), {steps} steps/epoch, device {dev}, "
        f"{parameter_count(model)} parameters")

    def best_correction() -> prior.PriorCorrection:
        return replace(correction, temperature=state.get("temperature", 1.0))

    def sidecar() -> dict[str, Any]:
        return _json_safe({
            "name": out.stem,
            "target": target,
            "objects": objects,
            "created_utc": datetime.now(UTC).isoformat(timespec="seconds"),
            "code_version": code_version(),
            "torch": torch.__version__,
            "device": str(dev),
            "parameters": parameter_count(model),
            "best_epoch": state["best_epoch"],
            "epochs_run": state["epoch"],
            "train_time_s": state["elapsed_s"],
            "metrics": state["best_metrics"],
            "prior_correction": best_correction().to_dict(),
            "data": summary,
            "settings": cfg.to_dict(),
            "history": state["history"],
        })

    from tqdm import tqdm

    last_time = time.monotonic()
    while state["epoch"] < cfg.epochs and state["since_best"] < cfg.patience:
        if cfg.max_time_s is not None and state["elapsed_s"] >= cfg.max_time_s:
            log(f"time budget of {cfg.max_time_s:.0f} s used up")
            break
        epoch = state["epoch"] + 1
        model.train()
        total = 0.0
        bar = tqdm(range(steps), desc=f"epoch {epoch}", disable=not progress, leave=False, file=sys.stderr)
        for _ in bar:
            clouds, s, g, y = batches.sample()
            logits = model(torch.as_tensor(clouds, dtype=torch.float32, device=dev),
                           torch.as_tensor(s, dtype=torch.float32, device=dev),
                           torch.as_tensor(g, dtype=torch.float32, device=dev))
            loss = loss_fn(logits, torch.as_tensor(y, device=dev))
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            value = loss.item()
            total += value
            bar.set_postfix(loss=f"{value:.3f}")
        raw = predict(model, table, val_rows, banks, dev)
        probs = correction.apply_rows(raw, table.object[val_rows])
        temperature = 1.0
        if cfg.calibrate:  # on the validation pairs of the sampling distribution (prior.py)
            natural = table.source[val_rows] == SOURCE_SAMPLED
            temperature = prior.fit_temperature(probs[natural], table.label[val_rows][natural])
            probs = replace(correction, temperature=temperature).apply_rows(raw, table.object[val_rows])
        metrics = evaluate(table.label[val_rows], probs, table.object[val_rows])
        now = time.monotonic()
        state["elapsed_s"] += now - last_time
        last_time = now
        state["epoch"] = epoch
        row = {"epoch": epoch, "train_loss": total / steps, "val_auc": metrics["auc"],
               "val_accuracy": metrics["accuracy"], "temperature": round(temperature, 4),
               "elapsed_s": round(state["elapsed_s"], 2)}
        state["history"].append(row)
        auc = selection_score(metrics, cfg.select)
        row["val_selection"] = auc
        improved = auc > state["best_auc"] + cfg.min_delta
        if improved:
            state.update(best_auc=auc, best_epoch=epoch, since_best=0, best_metrics=metrics, temperature=temperature)
            save_model(out, model, {"name": out.stem, "target": target, "objects": objects, "metrics": _json_safe(metrics),
                                    "epoch": epoch, "prior_correction": best_correction().to_dict()})
            out.with_suffix(SIDECAR_SUFFIX).write_text(json.dumps(sidecar(), indent=2) + "\n")
        else:
            state["since_best"] += 1
        sel = "" if cfg.select == "auc" else f", {cfg.select} {auc:.4f}"
        log(f"epoch {epoch}: loss {row['train_loss']:.4f}, val AUC {metrics['auc']:.4f}{sel}, acc {metrics['accuracy']:.3f}, "
            f"precision {metrics['precision']:.3f}, recall {metrics['recall']:.3f}{' (best)' if improved else ''}")
        checkpoint.parent.mkdir(parents=True, exist_ok=True)
        tmp = checkpoint.with_name(checkpoint.name + ".tmp")
        torch.save({"fingerprint": fingerprint, "model": model.state_dict(), "optimizer": opt.state_dict(),
                    "numpy_rng": rng.bit_generator.state, "torch_rng": torch.get_rng_state(), "state": state}, tmp)
        tmp.replace(checkpoint)
    if state["best_epoch"] is None:
        raise RuntimeError("no epoch produced a finite validation AUC")
    result = sidecar()
    out.with_suffix(SIDECAR_SUFFIX).write_text(json.dumps(result, indent=2) + "\n")
    log(f"best val AUC {state['best_auc']:.4f} at epoch {state['best_epoch']}; model {out}, "
        f"{time.monotonic() - t_start:.0f} s this run")
    return result


# ------------------------------------------------------------------------ command line
def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="rg lab train", description=__doc__.split("\n\n")[0])
    p.add_argument("--data", required=True, help="folder of pair shards (rg_lab.data.dataset)")
    p.add_argument("--object", required=True, help="object name, or 'unified' for all training objects")
    p.add_argument("--out", required=True, help="model file to write (NAME.pt; sidecar NAME.json beside it)")
    p.add_argument("--checkpoint", default=None, help="checkpoint file (default runs/NAME/checkpoint.pt)")
    p.add_argument("--resume", action="store_true", help="continue from the checkpoint")
    p.add_argument("--clouds", default=None, help="folder of <object>.npy clouds (default: the sim's sampler)")
    p.add_argument("--device", default=None, help="cpu or cuda (default: cuda when present)")
    p.add_argument("--threads", type=int, default=None, help="torch CPU threads")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    d = TrainConfig()
    for name in ("epochs", "batch_size", "patience", "seed", "cloud_samples", "cloud_copies"):
        p.add_argument(f"--{name.replace('_', '-')}", type=int, default=getattr(d, name))
    p.add_argument("--steps-per-epoch", type=int, default=None)
    for name in ("lr", "weight_decay", "val_fraction", "min_delta"):
        p.add_argument(f"--{name.replace('_', '-')}", type=float, default=getattr(d, name))
    p.add_argument("--max-time-s", type=float, default=None)
    p.add_argument("--select", choices=SELECT_CHOICES, default=d.select,
                   help="validation number for model selection and early stopping (default: %(default)s)")
    p.add_argument("--no-augment", action="store_true", help="no symmetry augmentation")
    p.add_argument("--no-calibrate", action="store_true", help="no temperature fitted to the validation pairs")
    m = ModelConfig()
    p.add_argument("--paper-model", action="store_true", help="the authors' network (1024 points, mean pooling, no pose features)")
    p.add_argument("--points", type=int, default=None, help=f"points per cloud (default {m.n_points})")
    p.add_argument("--pooling", choices=("mean", "meanmax"), default=None)
    p.add_argument("--no-pose-features", action="store_true")
    p.add_argument("--point-widths", default=None, help="comma-separated, e.g. 64,128,256")
    p.add_argument("--head-widths", default=None, help="comma-separated, e.g. 128,64")
    p.add_argument("--dropout", type=float, default=None)
    return p


def config_from_args(a: argparse.Namespace) -> TrainConfig:
    m = ModelConfig.paper() if a.paper_model else ModelConfig()
    mk = m.to_dict()
    if a.points is not None:
        mk["n_points"] = a.points
    if a.pooling is not None:
        mk["pooling"] = a.pooling
    if a.no_pose_features:
        mk["pose_features"] = False
    if a.point_widths:
        mk["point_widths"] = [int(x) for x in a.point_widths.split(",")]
    if a.head_widths:
        mk["head_widths"] = [int(x) for x in a.head_widths.split(",")]
    if a.dropout is not None:
        mk["dropout"] = a.dropout
    return TrainConfig(epochs=a.epochs, steps_per_epoch=a.steps_per_epoch, batch_size=a.batch_size, lr=a.lr,
                       weight_decay=a.weight_decay, patience=a.patience, min_delta=a.min_delta,
                       val_fraction=a.val_fraction, seed=a.seed, augment=not a.no_augment,
                       cloud_samples=a.cloud_samples, cloud_copies=a.cloud_copies, max_time_s=a.max_time_s, select=a.select,
                       model=ModelConfig.from_dict(mk), calibrate=not a.no_calibrate)


def main(argv: list[str] | None = None) -> int:
    a = build_parser().parse_args(argv)
    if a.threads:
        torch.set_num_threads(a.threads)
    cfg = config_from_args(a)
    objects = None if a.object == UNIFIED else [a.object]
    data = read_dataset(a.data, objects)
    source = folder_cloud_source(a.clouds) if a.clouds else sim_cloud_source
    train(data, a.object, a.out, cfg, cloud_source=source, checkpoint=a.checkpoint, resume=a.resume,
          device=a.device, progress=not a.quiet)
    return 0


if __name__ == "__main__":
    sys.exit(main())
