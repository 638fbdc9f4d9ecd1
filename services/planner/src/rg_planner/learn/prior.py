"""From the class-balanced network's output to a probability under the data's own class rates.

Training draws class-balanced batches (``train.BalancedBatches``: positives and negatives
equally often, each uniformly over the training rows), so for object ``o`` the network learns
the posterior under a *batch prior* ``b_o``, the share of ``o``'s rows among the drawn positives
relative to its drawn negatives:

    b_o = (P_o / P) / (P_o / P + N_o / N)

(``P_o``, ``N_o``: the object's positive and negative training rows; ``P``, ``N``: all of them).
The planner wants the probability that the controller reaches the goal for a pair drawn the way
pairs are drawn, whose positive rate is the *natural* rate ``pi_o`` of the object's sampled
(not rebalanced) training rows. Label shift changes only the prior, so by Bayes' rule

    logit p_natural = logit p_network + logit(pi_o) - logit(b_o)

(Saerens et al. 2002, "Adjusting the outputs of a classifier to new a priori probabilities").
A cloud of no known object (e.g. the unseen test object) gets the pooled correction
``logit(pi) - logit(1/2)``. The correction has no free parameter: it is computed from counts
of the training rows, before training, and does not change how pairs of one object rank (the
within-object ROC AUC); it moves every score of an object by the same logit offset, so the
planner's threshold 0.75 means a 75 % chance of success.

Bayes' rule fixes the base rate, not the sharpness: a network trained to a low training loss is
over-confident on pairs it has not seen (its corrected scores cross 0.75 for pairs that succeed
far less often). **Temperature scaling** (Guo et al. 2017, "On calibration of modern neural
networks") divides the corrected logit by one scalar ``T`` fitted after training by maximum
likelihood on the validation pairs of the sampling distribution (:func:`fit_temperature`):

    p = sigmoid((logit p_network + offset_o) / T)

One parameter for all objects; monotone, so no ranking (pooled or per object) changes, only
how many pairs clear the planner's threshold.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

EPS_RATE = 1e-3
"""Rates are clipped to [EPS_RATE, 1 - EPS_RATE] (an object with no positive yet)."""


def logit(p: float) -> float:
    p = min(max(float(p), EPS_RATE), 1.0 - EPS_RATE)
    return math.log(p / (1.0 - p))


def sigmoid(z: np.ndarray) -> np.ndarray:
    with np.errstate(over="ignore"):  # exp(-z) = inf for z < -709 gives 0, as it should
        return 1.0 / (1.0 + np.exp(-np.asarray(z, dtype=float)))


def scores_from_logits(logits: np.ndarray, prior: PriorCorrection | None, cloud: Any,
                       prior_object: str | None = None) -> np.ndarray:
    """A scorer's probabilities from its network's logits (float64): with ``prior``, corrected
    for ``prior_object`` (default: the cloud's name when it is one, else the correction for
    clouds of no known object); clipped to [0, 1]."""
    if prior is None:
        out = sigmoid(logits)
    else:
        out = prior.apply_logits(logits, prior.offset(prior_object or (cloud if isinstance(cloud, str) else None)))
    return np.clip(out, 0.0, 1.0)


@dataclass(frozen=True)
class PriorCorrection:
    offsets: dict[str, float] = field(default_factory=dict)
    """Object name -> logit offset."""
    default: float = 0.0
    """Offset for clouds of no known object."""
    natural_rate: dict[str, float] = field(default_factory=dict)
    batch_rate: dict[str, float] = field(default_factory=dict)
    temperature: float = 1.0
    """Divides the corrected logit (1: none; fitted by :func:`fit_temperature`)."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.temperature) and self.temperature > 0):
            raise ValueError(f"temperature must be finite and positive, got {self.temperature}")

    def offset(self, name: str | None) -> float:
        return self.offsets.get(name, self.default) if name is not None else self.default

    def apply(self, probs: np.ndarray, offset: float) -> np.ndarray:
        p = np.clip(np.asarray(probs, dtype=float), 1e-12, 1.0 - 1e-12)
        return self.apply_logits(np.log(p / (1.0 - p)), offset)

    def apply_logits(self, logits: np.ndarray, offset: float) -> np.ndarray:
        """``sigmoid((logit + offset) / T)`` from the network's logits themselves (no detour
        through a probability, which float rounding saturates near 0 and 1)."""
        return sigmoid((np.asarray(logits, dtype=float) + offset) / self.temperature)

    def apply_rows(self, probs: np.ndarray, objects: Iterable[str]) -> np.ndarray:
        """Per-row correction by each row's object."""
        objects = np.asarray(list(objects), dtype=object)
        out = np.asarray(probs, dtype=float).copy()
        for o in set(objects.tolist()):
            sel = objects == o
            out[sel] = self.apply(out[sel], self.offset(o))
        return out

    def to_dict(self) -> dict[str, Any]:
        return {"kind": "label_shift", "offsets": dict(self.offsets), "default": self.default,
                "natural_rate": dict(self.natural_rate), "batch_rate": dict(self.batch_rate),
                "temperature": self.temperature}

    @staticmethod
    def from_dict(d: dict[str, Any] | None) -> PriorCorrection | None:
        if not d:
            return None
        if d.get("kind") != "label_shift":
            raise ValueError(f"unknown prior correction {d.get('kind')!r}")
        return PriorCorrection({k: float(v) for k, v in d["offsets"].items()}, float(d["default"]),
                               dict(d.get("natural_rate", {})), dict(d.get("batch_rate", {})),
                               float(d.get("temperature", 1.0)))


def from_training_rows(objects: np.ndarray, labels: np.ndarray, sampled: np.ndarray) -> PriorCorrection:
    """The correction for a network trained with class-balanced batches on these rows.

    ``objects``, ``labels``: the training rows; ``sampled``: True for rows of the sampling
    distribution (not rebalanced copies), which give the natural rates."""
    objects = np.asarray(objects, dtype=object)
    labels = np.asarray(labels).astype(bool)
    sampled = np.asarray(sampled, dtype=bool)
    n_pos, n_neg = int(labels.sum()), int((~labels).sum())
    if n_pos == 0 or n_neg == 0:
        raise ValueError("class-balanced training needs positive and negative rows")
    offsets, natural, batch = {}, {}, {}
    for o in sorted(set(objects.tolist())):
        m = objects == o
        pos_share = labels[m].sum() / n_pos
        neg_share = (~labels[m]).sum() / n_neg
        b = pos_share / (pos_share + neg_share)
        nat_rows = m & sampled
        pi = labels[nat_rows].mean() if nat_rows.any() else labels[m].mean()
        natural[o], batch[o] = float(pi), float(b)
        offsets[o] = logit(pi) - logit(b)
    pooled = labels[sampled].mean() if sampled.any() else labels.mean()
    return PriorCorrection(offsets, logit(pooled) - logit(0.5), natural, batch)


TEMPERATURE_RANGE = (0.25, 8.0)
"""Search interval of :func:`fit_temperature` (a fit at an end means little data or no signal)."""


def fit_temperature(probs: np.ndarray, labels: np.ndarray) -> float:
    """The ``T`` that maximises the likelihood of ``labels`` under ``sigmoid(logit(probs) / T)``.

    ``probs``: prior-corrected probabilities (temperature 1) of held-out pairs. Golden-section
    search on ``log T`` over :data:`TEMPERATURE_RANGE` (the negative log-likelihood is convex in
    ``1/T``, hence unimodal in ``log T``). Returns 1.0 when there are no positives or no negatives."""
    p = np.clip(np.asarray(probs, dtype=float), 1e-12, 1.0 - 1e-12)
    y = np.asarray(labels).astype(bool)
    if p.shape != y.shape:
        raise ValueError(f"probs and labels differ in shape: {p.shape} vs {y.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError("probabilities must be finite")
    if y.all() or not y.any():
        return 1.0
    z = np.log(p / (1.0 - p))
    sign = np.where(y, 1.0, -1.0)

    def nll(log_t: float) -> float:
        return float(np.logaddexp(0.0, -sign * z / math.exp(log_t)).sum())

    lo, hi = (math.log(t) for t in TEMPERATURE_RANGE)
    g = (math.sqrt(5.0) - 1.0) / 2.0
    a, b = hi - g * (hi - lo), lo + g * (hi - lo)
    fa, fb = nll(a), nll(b)
    for _ in range(60):
        if fa < fb:
            hi, b, fb = b, a, fa
            a = hi - g * (hi - lo)
            fa = nll(a)
        else:
            lo, a, fa = a, b, fb
            b = lo + g * (hi - lo)
            fb = nll(b)
    return float(math.exp((lo + hi) / 2.0))
