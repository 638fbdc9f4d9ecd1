"""Shipped classifier weights: ``rg_planner/models/NAME.pt`` (+ ``NAME.json`` model card data).

``available_models()`` lists the names found; ``load_scorer(name)`` returns a ready
:class:`~rg_planner.learn.model.LearnedScorer`. Names are object names (``cube``, ...) or
``unified`` (all training objects); :func:`model_for_object` picks the object's own model when
there is one and the unified model otherwise.

Search path: the folders in ``$RG_PLANNER_MODELS`` (``os.pathsep``-separated; models trained
outside the package, tried first), then the package's ``models/`` folder. ``load_scorer`` also
accepts a path to a ``.pt`` (or, with the onnx runtime, ``.onnx``) file.

Runtimes (``runtime=``): ``"torch"`` loads ``NAME.pt`` into a
:class:`~rg_planner.learn.model.LearnedScorer`; ``"onnx"`` loads ``NAME.onnx`` (exported from the
``.pt`` by ``onnx_export.py``) into a :class:`~rg_planner.learn.onnx_scorer.OnnxScorer`, which needs
no torch. Default (:func:`default_runtime`): torch when it is installed, else onnx. This module
imports neither runtime until a scorer is loaded.
"""

from __future__ import annotations

import importlib.util
import json
import os
from pathlib import Path
from typing import Any

ENV_MODELS = "RG_PLANNER_MODELS"
MODEL_SUFFIX = ".pt"
ONNX_SUFFIX = ".onnx"
RUNTIME_TORCH = "torch"
RUNTIME_ONNX = "onnx"
RUNTIMES = (RUNTIME_TORCH, RUNTIME_ONNX)
SUFFIXES = {RUNTIME_TORCH: MODEL_SUFFIX, RUNTIME_ONNX: ONNX_SUFFIX}
SIDECAR_SUFFIX = ".json"
UNIFIED = "unified"
PACKAGE_MODELS_DIR = Path(__file__).resolve().parent.parent / "models"
"""``rg_planner/models/``: populated by the full training run (may not exist)."""


def model_dirs() -> list[Path]:
    extra = [Path(p) for p in os.environ.get(ENV_MODELS, "").split(os.pathsep) if p]
    return extra + [PACKAGE_MODELS_DIR]


def default_runtime() -> str:
    """``"torch"`` when torch is installed (found, not imported), else ``"onnx"``."""
    return RUNTIME_TORCH if importlib.util.find_spec("torch") is not None else RUNTIME_ONNX


def _suffix(runtime: str | None) -> str:
    runtime = runtime or default_runtime()
    if runtime not in RUNTIMES:
        raise ValueError(f"unknown runtime {runtime!r}; use one of {RUNTIMES}")
    return SUFFIXES[runtime]


def available_models(runtime: str | None = None) -> list[str]:
    """Names of the models on the search path for ``runtime`` (default: :func:`default_runtime`;
    first occurrence wins), sorted."""
    suffix = _suffix(runtime)
    names: set[str] = set()
    for d in model_dirs():
        if d.is_dir():
            names.update(p.stem for p in d.glob(f"*{suffix}") if not p.name.startswith("."))
    return sorted(names)


def model_path(name: str, runtime: str | None = None) -> Path:
    """The file of a model name for ``runtime`` (or the path itself when ``name`` is an existing
    file of that runtime's suffix)."""
    suffix = _suffix(runtime)
    p = Path(name)
    if p.suffix == suffix and p.is_file():
        return p
    if os.sep in name or (os.altsep and os.altsep in name) or name.startswith("."):
        raise KeyError(f"no model file {name!r}")
    for d in model_dirs():
        candidate = d / f"{name}{suffix}"
        if candidate.is_file():
            return candidate
    raise KeyError(f"no model {name!r} ({suffix}); available: {', '.join(available_models(runtime)) or 'none'}")


def model_info(name: str) -> dict[str, Any]:
    """The model's sidecar JSON (training data, metrics, settings), or {} if it has none."""
    side = model_path(name, RUNTIME_TORCH).with_suffix(SIDECAR_SUFFIX)
    return json.loads(side.read_text()) if side.is_file() else {}


def model_for_object(object_name: str, runtime: str | None = None) -> str | None:
    """The object's own model if shipped, else the unified one, else None."""
    avail = set(available_models(runtime))
    if object_name in avail:
        return object_name
    return UNIFIED if UNIFIED in avail else None


def load_scorer(name: str, device: str = "cpu", runtime: str | None = None, threads: int | None = None,
                **kwargs: Any) -> Any:
    """A scorer for a shipped model name or a model file: a
    :class:`~rg_planner.learn.model.LearnedScorer` (``runtime="torch"``, ``.pt``) or an
    :class:`~rg_planner.learn.onnx_scorer.OnnxScorer` (``"onnx"``, ``.onnx``; ``device`` must be
    ``"cpu"``); default :func:`default_runtime`. ``kwargs`` go to the scorer (``batch_size``,
    ``cloud_provider``, ``use_prior``); ``threads``: the onnx session's intra-op threads (the
    torch runtime's are process-wide: ``model.configure_inference``)."""
    runtime = runtime or default_runtime()
    path = model_path(name, runtime)
    if runtime == RUNTIME_ONNX:
        if device != "cpu":
            raise ValueError(f"the onnx runtime runs on the CPU only, not {device!r}")
        from rg_planner.learn.onnx_scorer import DEFAULT_THREADS, OnnxScorer

        return OnnxScorer(path, name=path.stem, threads=DEFAULT_THREADS if threads is None else threads, **kwargs)
    from rg_planner.learn.model import LearnedScorer, load_model

    model, meta = load_model(path, device=device)
    return LearnedScorer(model, device=device, name=path.stem, meta=meta, **kwargs)
