"""Shipped classifier weights: ``rg_planner/models/NAME.pt`` (+ ``NAME.json`` model card data).

``available_models()`` lists the names found; ``load_scorer(name)`` returns a ready
:class:`~rg_planner.learn.model.LearnedScorer`. Names are object names (``cube``, ...) or
``unified`` (all training objects); :func:`model_for_object` picks the object's own model when
there is one and the unified model otherwise.

Search path: the folders in ``$RG_PLANNER_MODELS`` (``os.pathsep``-separated; models trained
outside the package, tried first), then the package's ``models/`` folder. ``load_scorer`` also
accepts a path to a ``.pt`` file.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from rg_planner.learn.model import LearnedScorer, load_model

ENV_MODELS = "RG_PLANNER_MODELS"
MODEL_SUFFIX = ".pt"
SIDECAR_SUFFIX = ".json"
UNIFIED = "unified"
PACKAGE_MODELS_DIR = Path(__file__).resolve().parent.parent / "models"
"""``rg_planner/models/``: populated by the full training run (may not exist)."""


def model_dirs() -> list[Path]:
    extra = [Path(p) for p in os.environ.get(ENV_MODELS, "").split(os.pathsep) if p]
    return extra + [PACKAGE_MODELS_DIR]


def available_models() -> list[str]:
    """Names of the models on the search path (first occurrence wins), sorted."""
    names: set[str] = set()
    for d in model_dirs():
        if d.is_dir():
            names.update(p.stem for p in d.glob(f"*{MODEL_SUFFIX}") if not p.name.startswith("."))
    return sorted(names)


def model_path(name: str) -> Path:
    """The file of a model name (or the path itself when ``name`` is an existing file)."""
    p = Path(name)
    if p.suffix == MODEL_SUFFIX and p.is_file():
        return p
    if os.sep in name or (os.altsep and os.altsep in name) or name.startswith("."):
        raise KeyError(f"no model file {name!r}")
    for d in model_dirs():
        candidate = d / f"{name}{MODEL_SUFFIX}"
        if candidate.is_file():
            return candidate
    raise KeyError(f"no model {name!r}; available: {', '.join(available_models()) or 'none'}")


def model_info(name: str) -> dict[str, Any]:
    """The model's sidecar JSON (training data, metrics, settings), or {} if it has none."""
    side = model_path(name).with_suffix(SIDECAR_SUFFIX)
    return json.loads(side.read_text()) if side.is_file() else {}


def model_for_object(object_name: str) -> str | None:
    """The object's own model if shipped, else the unified one, else None."""
    avail = set(available_models())
    if object_name in avail:
        return object_name
    return UNIFIED if UNIFIED in avail else None


def load_scorer(name: str, device: str = "cpu", **kwargs: Any) -> LearnedScorer:
    """A :class:`LearnedScorer` for a shipped model name or a ``.pt`` path (``kwargs`` go to the
    scorer, e.g. ``batch_size``, ``cloud_provider``)."""
    path = model_path(name)
    model, meta = load_model(path, device=device)
    return LearnedScorer(model, device=device, name=path.stem, meta=meta, **kwargs)
