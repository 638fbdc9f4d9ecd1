"""Validation split and metrics of the reachability classifier: group split, ROC AUC (ties
averaged), precision/recall at 0.5 and at the planner's threshold, model selection."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .config import PLANNER_THRESHOLD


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
