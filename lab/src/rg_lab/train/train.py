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
from dataclasses import replace
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from rg_common.object_geometry import GEOMETRY_UNRECORDED
from rg_lab.data.dataset import SOURCE_SAMPLED, Dataset, PairTable, code_version, read_dataset
from rg_lab.data.symmetry import TRAINING_EXCLUDED
from rg_planner.learn import prior
from rg_planner.learn.model import ModelConfig, ReachabilityNet, load_model, parameter_count, save_model

from .config import DEFAULT_CLOUD_POINTS, PLANNER_THRESHOLD, SIDECAR_SUFFIX, UNIFIED, TrainConfig
from .inputs import (
    BalancedBatches,
    CloudBanks,
    CloudSource,
    build_cloud_banks,
    folder_cloud_source,
    predict,
    sim_cloud_source,
)
from .metrics import SELECT_CHOICES, binary_metrics, evaluate, roc_auc, selection_score, split_by_group

__all__ = [  # re-exported: the training API in one place
    "DEFAULT_CLOUD_POINTS", "PLANNER_THRESHOLD", "SELECT_CHOICES", "SIDECAR_SUFFIX", "UNIFIED", "BalancedBatches",
    "CloudBanks", "CloudSource", "TrainConfig", "binary_metrics", "build_cloud_banks", "config_from_args", "evaluate",
    "folder_cloud_source", "predict", "roc_auc", "selection_score", "sim_cloud_source", "split_by_group", "train",
]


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
        "object_geometries": {o: sorted({str(m.extra.get("object_geometry", GEOMETRY_UNRECORDED)) for m in ds.metas if m.object == o})
                              for o in sorted({m.object for m in ds.metas})},
        "physics": sorted({json.dumps(m.physics, sort_keys=True) for m in ds.metas}),
        "generator_seeds": sorted({int(m.generator_seed) for m in ds.metas}),
    }


def default_device() -> str:
    return "cuda" if torch.cuda.is_available() else "cpu"


def training_objects(table: PairTable, target: str) -> list[str]:
    """The objects a model for ``target`` (an object name or ``unified``) trains on."""
    present = sorted(set(table.object.tolist()))
    if target == UNIFIED:
        objects = [o for o in present if o not in TRAINING_EXCLUDED]
    elif target in TRAINING_EXCLUDED:
        raise ValueError(f"{target!r} is the unseen test object and is never trained on")
    else:
        objects = [target] if target in present else []
    if not objects:
        raise ValueError(f"no training rows for {target!r} in the data (objects present: {present})")
    return objects


def _fresh_state() -> dict[str, Any]:
    return {"epoch": 0, "best_auc": -math.inf, "best_epoch": None, "since_best": 0,
            "history": [], "elapsed_s": 0.0, "best_metrics": None}


def _restore(checkpoint: Path, fingerprint: dict, model: nn.Module, opt: torch.optim.Optimizer,
             rng: np.random.Generator, dev: torch.device) -> dict[str, Any]:
    """The loop state saved in ``checkpoint`` (model, optimiser and RNGs restored in place)."""
    ck = torch.load(checkpoint, map_location=dev, weights_only=True)
    if ck["fingerprint"] != fingerprint:
        raise ValueError(f"{checkpoint} was made with other settings or data; remove it or drop --resume")
    model.load_state_dict(ck["model"])
    opt.load_state_dict(ck["optimizer"])
    rng.bit_generator.state = ck["numpy_rng"]
    torch.set_rng_state(ck["torch_rng"])
    return ck["state"]


def _warm_start(model: ReachabilityNet, path: str | Path, cfg: ModelConfig) -> None:
    """Copy the weights of the model file ``path`` into ``model`` (same network settings)."""
    init, _ = load_model(path)
    if init.config.to_dict() != cfg.to_dict():
        raise ValueError(f"--init-from {path}: its network settings {init.config.to_dict()} differ from this "
                         f"run's {cfg.to_dict()}")
    model.load_state_dict(init.state_dict())


def _save_checkpoint(checkpoint: Path, fingerprint: dict, model: nn.Module, opt: torch.optim.Optimizer,
                     rng: np.random.Generator, state: dict[str, Any]) -> None:
    checkpoint.parent.mkdir(parents=True, exist_ok=True)
    tmp = checkpoint.with_name(checkpoint.name + ".tmp")
    torch.save({"fingerprint": fingerprint, "model": model.state_dict(), "optimizer": opt.state_dict(),
                "numpy_rng": rng.bit_generator.state, "torch_rng": torch.get_rng_state(), "state": state}, tmp)
    tmp.replace(checkpoint)


def _train_epoch(model: ReachabilityNet, batches: BalancedBatches, steps: int, opt: torch.optim.Optimizer,
                 dev: torch.device, desc: str, progress: bool) -> float:
    """One epoch of class-balanced batches; returns the mean training loss."""
    from tqdm import tqdm

    loss_fn = nn.BCEWithLogitsLoss()
    model.train()
    total = 0.0
    bar = tqdm(range(steps), desc=desc, disable=not progress, leave=False, file=sys.stderr)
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
    return total / steps


def _validate(model: ReachabilityNet, table: PairTable, val_rows: np.ndarray, banks: CloudBanks, dev: torch.device,
              correction: prior.PriorCorrection, calibrate: bool) -> tuple[dict[str, Any], float]:
    """Validation metrics of the prior-corrected (and, with ``calibrate``, temperature-scaled)
    scores, and the temperature fitted to the validation pairs of the sampling distribution."""
    raw = predict(model, table, val_rows, banks, dev)
    probs = correction.apply_rows(raw, table.object[val_rows])
    temperature = 1.0
    if calibrate:  # on the validation pairs of the sampling distribution (prior.py)
        natural = table.source[val_rows] == SOURCE_SAMPLED
        temperature = prior.fit_temperature(probs[natural], table.label[val_rows][natural])
        probs = replace(correction, temperature=temperature).apply_rows(raw, table.object[val_rows])
    return evaluate(table.label[val_rows], probs, table.object[val_rows]), temperature


def _sidecar(out: Path, target: str, objects: list[str], dev: torch.device, model: ReachabilityNet,
             state: dict[str, Any], correction: prior.PriorCorrection, summary: dict, cfg: TrainConfig) -> dict[str, Any]:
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
        "prior_correction": replace(correction, temperature=state.get("temperature", 1.0)).to_dict(),
        "data": summary,
        "settings": cfg.to_dict(),
        "history": state["history"],
    })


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
    objects = training_objects(data.table, target)
    table = data.table.select(np.isin(data.table.object, objects))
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
    model = ReachabilityNet(cfg.model).to(dev)
    opt = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=cfg.lr, weight_decay=cfg.weight_decay)
    fingerprint = _fingerprint(cfg, objects, len(table))
    state = _fresh_state()
    if resume and checkpoint.is_file():
        state = _restore(checkpoint, fingerprint, model, opt, rng, dev)
        log(f"resumed from {checkpoint} after epoch {state['epoch']} (best val AUC {state['best_auc']:.4f})")
    elif resume:
        log(f"no checkpoint at {checkpoint}; starting afresh")
    if cfg.init_from and state["epoch"] == 0:
        _warm_start(model, cfg.init_from, cfg.model)
        log(f"warm start from {cfg.init_from}")
    summary = _data_summary(data, table, train_rows, val_rows, groups)
    log(f"{target}: {summary['train_rows']} train / {summary['val_rows']} val rows ({summary['positives']} positives), "
        f"{steps} steps/epoch, device {dev}, {parameter_count(model)} parameters")
    sidecar = lambda: _sidecar(out, target, objects, dev, model, state, correction, summary, cfg)  # noqa: E731
    last_time = time.monotonic()
    while state["epoch"] < cfg.epochs and state["since_best"] < cfg.patience:
        if cfg.max_time_s is not None and state["elapsed_s"] >= cfg.max_time_s:
            log(f"time budget of {cfg.max_time_s:.0f} s used up")
            break
        epoch = state["epoch"] + 1
        train_loss = _train_epoch(model, batches, steps, opt, dev, f"epoch {epoch}", progress)
        metrics, temperature = _validate(model, table, val_rows, banks, dev, correction, cfg.calibrate)
        now = time.monotonic()
        state["elapsed_s"] += now - last_time
        last_time = now
        state["epoch"] = epoch
        row = {"epoch": epoch, "train_loss": train_loss, "val_auc": metrics["auc"], "val_accuracy": metrics["accuracy"],
               "temperature": round(temperature, 4), "elapsed_s": round(state["elapsed_s"], 2)}
        state["history"].append(row)
        row["val_selection"] = auc = selection_score(metrics, cfg.select)
        improved = auc > state["best_auc"] + cfg.min_delta
        if improved:
            state.update(best_auc=auc, best_epoch=epoch, since_best=0, best_metrics=metrics, temperature=temperature)
            save_model(out, model, {"name": out.stem, "target": target, "objects": objects, "metrics": _json_safe(metrics),
                                    "epoch": epoch, "prior_correction": sidecar()["prior_correction"]})
            out.with_suffix(SIDECAR_SUFFIX).write_text(json.dumps(sidecar(), indent=2) + "\n")
        else:
            state["since_best"] += 1
        sel = "" if cfg.select == "auc" else f", {cfg.select} {auc:.4f}"
        log(f"epoch {epoch}: loss {train_loss:.4f}, val AUC {metrics['auc']:.4f}{sel}, acc {metrics['accuracy']:.3f}, "
            f"precision {metrics['precision']:.3f}, recall {metrics['recall']:.3f}{' (best)' if improved else ''}")
        _save_checkpoint(checkpoint, fingerprint, model, opt, rng, state)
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
    p.add_argument("--init-from", default=None, metavar="MODEL.pt",
                   help="warm start from this model's weights (same network settings; default: random)")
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
                       model=ModelConfig.from_dict(mk), calibrate=not a.no_calibrate,
                       init_from=a.init_from)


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
