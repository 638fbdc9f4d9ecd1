"""What the network is fed in training: object clouds (seeded samples and FPS subsets), class-
balanced symmetry-augmented batches, and batched prediction on table rows."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from rg_lab.data.dataset import PairTable
from rg_lab.data.symmetry import augment_pair, symmetry_group
from rg_planner.learn.model import ReachabilityNet, cloud_bank, farthest_point_sample
from .config import DEFAULT_CLOUD_POINTS, TrainConfig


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
