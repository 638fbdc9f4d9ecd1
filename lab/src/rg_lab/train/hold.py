"""The hold model H(p): can the hand grasp the object at pose ``p``? A small PointNet whose
probability, at points along the start-goal path, is an input of the reachability network.

    rg lab hold --data data/reach --object unified|cube|... --out runs/hold/NAME.pt \\
        [--epochs 30] [--max-time-s 300] [--threads 1]

**Why.** The reachability label depends on whether the hand can still hold the object where the
controller takes it: a goal pose that four fingers cannot close on is not reached, and the
aim-and-roll controller drives through the straight path's poses to get there. The data
collection already measures this, for free: every sampled start is a grasp attempt (place the
object, close the hand, settle; ``rg_lab.batch``), and 27 % (cube) to 71 % (rectangular2) of them
fail. Those outcomes are not reachability rows (``datagen.py`` drops them) but they are labels of
a simpler, smoother function of one pose. On the same validation split, a boosted-tree probe on
the pose-pair features scored pooled ROC AUC 0.833 without and 0.850 with the hold probability
at the goal (run of 2026-12-13, issue 5 note); the network gets it the same way.

**Data** (:func:`hold_attempts`): the grasp attempts are rebuilt from the shards: a sampled
shard's requested starts are redrawn from its recorded generator (``sampling.shard_rng``, the
shard's sampling settings), which is checked against the ``requested_start`` column of the rows
that were kept; a start whose episode id is missing from the shard failed to grasp. Rebalanced
shards are not used (their starts are near-copies of grasped ones).

**Network** (:class:`HoldNet`): per point ``[R (y - c), X + R c] / 5 cm`` (6 features: the
cloud posed at p, re-centred, plus its centroid), a shared MLP 6 -> 32 -> 64 -> 128 with batch
norm + ReLU, mean + max pooling of every layer, joined with the pose (position / 5 cm, R as 9
numbers), head 64 -> 1. 40 673 parameters; about a quarter of the reachability network's cost
per point and pose. Trained with plain BCE (natural class rates: its output is a probability, not
a balanced score), symmetry-augmented (a pose and its symmetric copies are the same physical
configuration), 90 / 10 split of the attempts, early stopping on validation ROC AUC.

**Use** (``model.ModelConfig.hold_fractions``; ``train.py --hold-model``, ``train_all.py
--hold``): the reachability network embeds a copy of the trained hold model, frozen, and
evaluates it at the given fractions of the straight path (:func:`interpolate_poses`: positions
linearly, orientations by slerp; default midway and at the goal, (0.5, 1.0)); those
probabilities join its pose features.

**Measured, and why it is off by default.** The hold model itself is good: validation ROC AUC
0.970 over the five training objects after 5 epochs (30 080 attempts, 44 % held). But the
reachability network did not gain from it: unified, the same 16 240 pairs and split, 1 500 s of
training each (runs of 2026-12-13): best validation mean per-object AUC 0.832 with vs 0.831
without; on the 200 fresh pairs per object (``fresh.py``) AUC cube 0.684 vs 0.739,
cube_w_opening 0.831 vs 0.859, mug 0.826 vs 0.816, rectangular 0.843 vs 0.847, rectangular2
0.864 vs 0.863. The PointNet features of the cloud posed at the goal evidently carry what the
hold probability adds to the boosted-tree probe. The shipped models are trained without it; the
option stays for objects or hands where the grasp is the limiting factor.
``prism_w_handle`` is never trained on, here either: for it (as for any cloud) the hold model
answers from the cloud, as the reachability network does.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from rg_lab.data.dataset import SOURCE_SAMPLED, episode_ids, read_shard, shard_paths
from rg_planner.learn.model import (
    INPUT_SCALE_M,
    cloud_bank,
    farthest_point_sample,
    fold_batch_norm,
    parameter_count,
    pool_points_eval,
    pool_points_train,
    quat_to_matrix_torch,
)
from rg_lab.data.sampling import PairSamplingConfig, sample_pairs, shard_rng
from rg_lab.data.symmetry import TRAINING_EXCLUDED, augment_pair, symmetry_group

HOLD_FORMAT = "rg-hold-model"
HOLD_FORMAT_VERSION = 1
UNIFIED = "unified"
POINT_FEATURES = 6
POSE_FEATURES = 12
SIDECAR_SUFFIX = ".json"


# ------------------------------------------------------------------------ the network
@dataclass(frozen=True)
class HoldConfig:
    n_points: int = 256
    point_widths: tuple[int, ...] = (32, 64, 128)
    head_widths: tuple[int, ...] = (64,)
    dropout: float = 0.2

    def __post_init__(self) -> None:
        object.__setattr__(self, "point_widths", tuple(int(w) for w in self.point_widths))
        object.__setattr__(self, "head_widths", tuple(int(w) for w in self.head_widths))
        if self.n_points < 1 or not self.point_widths or min(self.point_widths) < 1:
            raise ValueError("n_points and point widths must be positive")

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["point_widths"] = list(self.point_widths)
        d["head_widths"] = list(self.head_widths)
        return d

    @staticmethod
    def from_dict(d: dict[str, Any]) -> HoldConfig:
        known = set(HoldConfig.__dataclass_fields__)
        return HoldConfig(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in d.items() if k in known})


def pose_point_features(points: torch.Tensor, poses: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-point ``(B, P, 6)`` and pose ``(B, 12)`` features of the cloud at ``poses`` ``(B, 7)``;
    ``points``: ``(P, 3)`` shared by the batch or ``(B, P, 3)``."""
    r = quat_to_matrix_torch(poses[:, 3:7])
    if points.dim() == 2:
        c = points.mean(dim=0)
        y = torch.einsum("bij,pj->bpi", r, points - c)
        centre = poses[:, :3] + r @ c
    else:
        c = points.mean(dim=1)
        y = torch.einsum("bij,bpj->bpi", r, points - c[:, None, :])
        centre = poses[:, :3] + torch.einsum("bij,bj->bi", r, c)
    b, p = y.shape[0], y.shape[1]
    feats = torch.cat([y, centre[:, None, :].expand(b, p, 3)], dim=2) / INPUT_SCALE_M
    pose = torch.cat([poses[:, :3] / INPUT_SCALE_M, r.reshape(b, 9)], dim=1)
    return feats, pose


class HoldNet(nn.Module):
    """``forward(points, poses) -> logits (B,)``: can the hand grasp the object at each pose?"""

    def __init__(self, config: HoldConfig | None = None) -> None:
        super().__init__()
        self.config = config or HoldConfig()
        widths = (POINT_FEATURES,) + self.config.point_widths
        self.point_layers = nn.ModuleList(nn.Linear(a, b) for a, b in zip(widths[:-1], widths[1:]))
        self.point_norms = nn.ModuleList(nn.BatchNorm1d(w) for w in self.config.point_widths)
        head_in = 2 * sum(self.config.point_widths) + POSE_FEATURES
        layers: list[nn.Module] = []
        for w in self.config.head_widths:
            layers += [nn.Linear(head_in, w), nn.ReLU()]
            if self.config.dropout > 0:
                layers.append(nn.Dropout(self.config.dropout))
            head_in = w
        layers.append(nn.Linear(head_in, 1))
        self.head = nn.Sequential(*layers)

    def forward(self, points: torch.Tensor, poses: torch.Tensor) -> torch.Tensor:
        feats, pose = pose_point_features(points, poses)
        if self.training:
            pooled = pool_points_train(self.point_layers, self.point_norms, feats, True)
        else:
            pooled = pool_points_eval(fold_batch_norm(self.point_layers, self.point_norms), feats, True)
        return self.head(torch.cat([pooled, pose], dim=1)).squeeze(-1)

    def probability(self, points: torch.Tensor, poses: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(self.forward(points, poses))


def interpolate_poses(starts: torch.Tensor, goals: torch.Tensor, fraction: float) -> torch.Tensor:
    """Poses ``(B, 7)`` a ``fraction`` of the way from ``starts`` to ``goals``: positions
    linearly, orientations by slerp along the shorter arc (0: the start, 1: the goal)."""
    pos = starts[:, :3] + fraction * (goals[:, :3] - starts[:, :3])
    qa = starts[:, 3:7] / starts[:, 3:7].norm(dim=1, keepdim=True).clamp_min(1e-12)
    qb = goals[:, 3:7] / goals[:, 3:7].norm(dim=1, keepdim=True).clamp_min(1e-12)
    dot = (qa * qb).sum(dim=1, keepdim=True)
    qb = torch.where(dot < 0, -qb, qb)
    dot = dot.abs().clamp(max=1.0)
    theta = torch.acos(dot)
    sin = torch.sin(theta)
    near = sin < 1e-6
    safe = torch.where(near, torch.ones_like(sin), sin)
    wa = torch.where(near, 1.0 - fraction * torch.ones_like(sin), torch.sin((1.0 - fraction) * theta) / safe)
    wb = torch.where(near, fraction * torch.ones_like(sin), torch.sin(fraction * theta) / safe)
    q = wa * qa + wb * qb
    q = q / q.norm(dim=1, keepdim=True).clamp_min(1e-12)
    return torch.cat([pos, q], dim=1)


def save_hold(path: str | Path, model: HoldNet, meta: dict[str, Any] | None = None) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    blob = {"format": HOLD_FORMAT, "format_version": HOLD_FORMAT_VERSION, "config": model.config.to_dict(),
            "state_dict": {k: v.detach().cpu() for k, v in model.state_dict().items()}, "meta": meta or {}}
    tmp = path.with_name(f".{path.name}.tmp")
    torch.save(blob, tmp)
    tmp.replace(path)
    return path


def load_hold(path: str | Path) -> tuple[HoldNet, dict[str, Any]]:
    blob = torch.load(Path(path), map_location="cpu", weights_only=True)
    if not isinstance(blob, dict) or blob.get("format") != HOLD_FORMAT:
        raise ValueError(f"{path} is not a {HOLD_FORMAT} file")
    if int(blob.get("format_version", -1)) > HOLD_FORMAT_VERSION:
        raise ValueError(f"{path}: hold model format {blob.get('format_version')} is newer than this code")
    model = HoldNet(HoldConfig.from_dict(blob["config"]))
    model.load_state_dict(blob["state_dict"])
    return model.eval(), dict(blob.get("meta", {}))


# ------------------------------------------------------------------------ the data
@dataclass
class HoldTable:
    """One row per grasp attempt: object, requested pose ``(N, 7)``, whether the grasp held."""

    object: np.ndarray
    pose: np.ndarray
    held: np.ndarray

    def __len__(self) -> int:
        return len(self.held)

    def select(self, index) -> HoldTable:
        return HoldTable(self.object[index], self.pose[index], self.held[index])


def _sampling_config(sampling: dict[str, Any]) -> PairSamplingConfig:
    known = set(PairSamplingConfig.__dataclass_fields__)
    return PairSamplingConfig(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in sampling.items() if k in known})


def hold_attempts(source: str | Path | Iterable[str | Path], objects: Iterable[str] | None = None) -> HoldTable:
    """The grasp attempts behind a dataset's sampled shards (see the module docstring)."""
    paths = shard_paths(source, objects) if isinstance(source, (str, Path)) else [Path(p) for p in source]
    wanted = None if objects is None else set(objects)
    objs, poses, held = [], [], []
    for path in paths:
        table, meta = read_shard(path)
        if meta.sampling.get("source") != SOURCE_SAMPLED or (wanted is not None and meta.object not in wanted):
            continue
        n = int(meta.sampling["pairs"])
        starts, _ = sample_pairs(shard_rng(meta.generator_seed, meta.object, meta.shard_index), n,
                                 _sampling_config(meta.sampling))
        ok = np.isin(episode_ids(meta.shard_index, n), table.episode_id)
        if table.requested_start is not None and len(table) and not np.allclose(starts[ok], table.requested_start):
            raise ValueError(f"{path}: the redrawn starts do not match the shard's requested starts")
        objs.append(np.full(n, meta.object, dtype=object))
        poses.append(starts)
        held.append(ok.astype(np.int8))
    if not objs:
        return HoldTable(np.zeros(0, dtype=object), np.zeros((0, 7)), np.zeros(0, dtype=np.int8))
    return HoldTable(np.concatenate(objs), np.concatenate(poses), np.concatenate(held))


# ------------------------------------------------------------------------ training
@dataclass(frozen=True)
class HoldTrainConfig:
    epochs: int = 30
    batch_size: int = 256
    lr: float = 1e-3
    weight_decay: float = 1e-4
    patience: int = 5
    val_fraction: float = 0.1
    seed: int = 0
    cloud_samples: int = 2
    cloud_copies: int = 8
    max_time_s: float | None = None
    model: HoldConfig = field(default_factory=HoldConfig)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["model"] = self.model.to_dict()
        return d


def _auc(labels: np.ndarray, scores: np.ndarray) -> float:
    from rg_lab.train.train import roc_auc

    return roc_auc(labels, scores)


def predict_hold(model: HoldNet, table: HoldTable, clouds: dict[str, np.ndarray], batch: int = 2048) -> np.ndarray:
    model.eval()
    out = np.empty(len(table))
    with torch.inference_mode():
        for o in set(table.object.tolist()):
            sel = np.flatnonzero(table.object == o)
            pts = torch.as_tensor(clouds[o], dtype=torch.float32)
            for i in range(0, len(sel), batch):
                r = sel[i:i + batch]
                out[r] = model.probability(pts, torch.as_tensor(table.pose[r], dtype=torch.float32)).double().numpy()
    return out


def train_hold(table: HoldTable, target: str, out: str | Path, cfg: HoldTrainConfig | None = None, *,
               cloud_source: Callable[[str, int], np.ndarray] | None = None, progress: bool = True,
               log: Callable[[str], None] = print) -> dict[str, Any]:
    """Train a hold model on ``table`` for ``target`` (an object or ``unified``); writes the
    best model (by validation AUC) to ``out`` and a JSON sidecar beside it; returns the sidecar."""
    from tqdm import tqdm

    from rg_lab.train.train import sim_cloud_source

    cfg = cfg or HoldTrainConfig()
    cloud_source = cloud_source or sim_cloud_source
    out = Path(out)
    if target in TRAINING_EXCLUDED:
        raise ValueError(f"{target!r} is the unseen test object and is never trained on")
    present = sorted(set(table.object.tolist()) - set(TRAINING_EXCLUDED))
    objects = present if target == UNIFIED else [o for o in present if o == target]
    if not objects:
        raise ValueError(f"no grasp attempts for {target!r} (objects present: {present})")
    table = table.select(np.isin(table.object, objects))
    rng = np.random.default_rng(cfg.seed)
    torch.manual_seed(cfg.seed)
    order = rng.permutation(len(table))
    n_val = max(1, round(cfg.val_fraction * len(table)))
    val, tr = np.sort(order[:n_val]), order[n_val:]
    if len(tr) == 0 or len(set(table.held[tr].tolist())) < 2:
        raise ValueError("hold training needs held and failed grasps in the training split")
    n = cfg.model.n_points
    banks, infer = {}, {}
    for o in objects:
        samples = [np.asarray(cloud_source(o, k), dtype=float) for k in range(cfg.cloud_samples)]
        infer[o] = farthest_point_sample(samples[0], n)
        banks[o] = np.concatenate([cloud_bank(s, n, cfg.cloud_copies, rng) for s in samples])
    groups = {o: symmetry_group(o) for o in objects}
    model = HoldNet(cfg.model)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    loss_fn = nn.BCEWithLogitsLoss()
    steps = max(1, math.ceil(len(tr) / cfg.batch_size))
    vt = table.select(val)
    best = {"auc": -math.inf, "epoch": None, "metrics": None}
    history = []
    since_best = 0
    t0 = time.monotonic()
    log(f"hold {target}: {len(tr)} train / {len(val)} val attempts ({table.held.mean():.1%} held), "
        f"{parameter_count(model)} parameters")
    for epoch in range(1, cfg.epochs + 1):
        if cfg.max_time_s is not None and time.monotonic() - t0 >= cfg.max_time_s:
            log(f"time budget of {cfg.max_time_s:.0f} s used up")
            break
        model.train()
        perm = rng.permutation(tr)
        total = 0.0
        for i in tqdm(range(steps), desc=f"hold epoch {epoch}", disable=not progress, leave=False, file=sys.stderr):
            idx = perm[i * cfg.batch_size:(i + 1) * cfg.batch_size]
            if len(idx) < 2:
                continue
            objs = table.object[idx]
            poses = table.pose[idx].copy()
            clouds = np.empty((len(idx), n, 3))
            for o in set(objs.tolist()):
                sel = objs == o
                k = int(sel.sum())
                clouds[sel] = banks[o][rng.integers(0, len(banks[o]), size=k)]
                g = groups[o][rng.integers(0, len(groups[o]), size=k)]
                poses[sel], _ = augment_pair(poses[sel], poses[sel], g)
            logits = model(torch.as_tensor(clouds, dtype=torch.float32), torch.as_tensor(poses, dtype=torch.float32))
            loss = loss_fn(logits, torch.as_tensor(table.held[idx], dtype=torch.float32))
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            total += loss.item()
        p = predict_hold(model, vt, infer)
        metrics = {"n": len(vt), "held": int(vt.held.sum()), "auc": _auc(vt.held, p),
                   "per_object": {o: {"n": int(np.sum(vt.object == o)), "auc": _auc(vt.held[vt.object == o], p[vt.object == o])}
                                  for o in objects}}
        history.append({"epoch": epoch, "train_loss": total / steps, "val_auc": metrics["auc"],
                        "elapsed_s": round(time.monotonic() - t0, 1)})
        improved = metrics["auc"] > best["auc"] + 1e-4
        if improved:
            best = {"auc": metrics["auc"], "epoch": epoch, "metrics": metrics}
            since_best = 0
            save_hold(out, model, {"target": target, "objects": objects, "metrics": metrics, "epoch": epoch,
                                   "attempts": len(table), "train_attempts": len(tr)})
        else:
            since_best += 1
        log(f"hold epoch {epoch}: loss {total / steps:.4f}, val AUC {metrics['auc']:.4f}{' (best)' if improved else ''}")
        if since_best >= cfg.patience:
            break
    if best["epoch"] is None:
        raise RuntimeError("no epoch produced a finite validation AUC")
    sidecar = {"name": out.stem, "target": target, "objects": objects, "attempts": len(table),
               "held_rate": {o: float(table.held[table.object == o].mean()) for o in objects},
               "best_epoch": best["epoch"], "epochs_run": len(history), "metrics": best["metrics"],
               "parameters": parameter_count(model), "train_time_s": round(time.monotonic() - t0, 1),
               "settings": cfg.to_dict(), "history": history, "torch": torch.__version__,
               "created_utc": datetime.now(UTC).isoformat(timespec="seconds")}
    out.with_suffix(SIDECAR_SUFFIX).write_text(json.dumps(sidecar, indent=2) + "\n")
    log(f"hold {target}: best val AUC {best['auc']:.4f} at epoch {best['epoch']}; model {out}")
    return sidecar


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="rg lab hold", description=__doc__.split("\n\n")[0])
    p.add_argument("--data", required=True, help="folder of pair shards (the grasp attempts are rebuilt from them)")
    p.add_argument("--object", required=True, help="object name, or 'unified' for all training objects")
    p.add_argument("--out", required=True, help="hold model file to write (NAME.pt; sidecar NAME.json beside it)")
    d = HoldTrainConfig()
    p.add_argument("--epochs", type=int, default=d.epochs)
    p.add_argument("--patience", type=int, default=d.patience)
    p.add_argument("--seed", type=int, default=d.seed)
    p.add_argument("--points", type=int, default=d.model.n_points, help="points per cloud (use the reachability model's)")
    p.add_argument("--max-time-s", type=float, default=None)
    p.add_argument("--threads", type=int, default=None, help="torch CPU threads")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    a = p.parse_args(argv)
    if a.threads:
        torch.set_num_threads(a.threads)
    objects = None if a.object == UNIFIED else [a.object]
    table = hold_attempts(a.data, objects)
    cfg = HoldTrainConfig(epochs=a.epochs, patience=a.patience, seed=a.seed, max_time_s=a.max_time_s,
                          model=HoldConfig(n_points=a.points))
    train_hold(table, a.object, a.out, cfg, progress=not a.quiet)
    return 0


if __name__ == "__main__":
    sys.exit(main())
