"""Training settings (:class:`TrainConfig`) and the names shared by the training modules."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

from rg_planner.learn.model import ModelConfig


UNIFIED = "unified"
PLANNER_THRESHOLD = 0.75
DEFAULT_CLOUD_POINTS = 1024
SIDECAR_SUFFIX = ".json"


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
    init_from: str | None = None
    """Warm start: begin from this model file's weights (``rg_planner.learn.model`` format, the
    same network settings) instead of a random initialisation, e.g. a model trained on a larger
    dataset of another distribution; the optimiser starts afresh. ``None``: random."""

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["model"] = self.model.to_dict()
        return d
