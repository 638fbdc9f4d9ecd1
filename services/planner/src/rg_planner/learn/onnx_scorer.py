"""The planner's ``Scorer`` on ONNX Runtime: :class:`OnnxScorer`, the torch-free twin of
:class:`~rg_planner.learn.model.LearnedScorer` (numpy + onnxruntime; this module imports no torch,
directly or through another module, so the planner's image needs no torch: issue 16).

Same interface and the same computation: the cloud resampled to the model's point count by
farthest-point sampling and cached by content (``clouds.py``), the pairs validated and scored
in chunks of ``batch_size``, the network's logits (the ``.onnx`` graph written by
``onnx_export.py``: the eval-mode network as ``FactorisedNet`` computes it, float32), the
sigmoid, then the model's prior correction and temperature (``prior.py``), clipped to [0, 1].
Scores equal the torch scorer's to ~1e-6 (tests: 1e-5 on every shipped model).

The ``.onnx`` file is self-contained: the model's config (point count) and meta (prior
correction) are JSON in its metadata (:data:`META_CONFIG`, :data:`META_META`).
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import onnxruntime as ort

from rg_planner.learn.clouds import ResampledClouds, checked_pairs, default_cloud_provider
from rg_planner.learn.prior import PriorCorrection, scores_from_logits

ONNX_SUFFIX = ".onnx"
OUTPUT_NAME = "logits"
META_FORMAT = "rg_format"
META_CONFIG = "rg_config"
META_META = "rg_meta"
DEFAULT_BATCH = 256
"""Pairs per session run (as ``model.DEFAULT_BATCH``: bounds the activations' memory)."""
DEFAULT_THREADS = 1
"""onnxruntime intra-op threads (as the torch runtime's ``DEFAULT_INFERENCE_THREADS``: small
batches, 2 cores shared with the sim, controller and router)."""


def session_options(threads: int = DEFAULT_THREADS) -> ort.SessionOptions:
    """``threads`` intra-op threads, one inter-op thread, denormals flushed to zero (subnormal
    activations make a CPU matrix product 10-30x slower; issue 20)."""
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise ValueError(f"inference threads must be an int >= 1, got {threads!r}")
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    opts.inter_op_num_threads = 1
    opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    opts.add_session_config_entry("session.set_denormal_as_zero", "1")
    opts.add_session_config_entry("session.intra_op.allow_spinning", "0")
    return opts


class OnnxScorer:
    """``score(cloud, starts, goals, prior_object=None) -> (N,)`` float64 in [0, 1]: see
    :class:`~rg_planner.learn.model.LearnedScorer` (same arguments, same results)."""

    accepts_prior_object = True

    def __init__(self, model: str | os.PathLike | bytes, batch_size: int = DEFAULT_BATCH,
                 cloud_provider: Callable[[str], np.ndarray] = default_cloud_provider, name: str = "",
                 use_prior: bool = True, threads: int = DEFAULT_THREADS) -> None:
        if batch_size < 1:
            raise ValueError("batch_size must be positive")
        source = model if isinstance(model, bytes) else str(Path(model))
        self.session = ort.InferenceSession(source, sess_options=session_options(threads),
                                            providers=["CPUExecutionProvider"])
        props = self.session.get_modelmeta().custom_metadata_map
        if META_CONFIG not in props:
            raise ValueError(f"{name or model!r}: not an exported rg-reach model (no {META_CONFIG} metadata)")
        self.config: dict[str, Any] = json.loads(props[META_CONFIG])
        self.meta: dict[str, Any] = json.loads(props.get(META_META, "{}"))
        self.batch_size = batch_size
        self.cloud_provider = cloud_provider
        self.name = name or (Path(model).stem if not isinstance(model, bytes) else "")
        self.use_prior = use_prior
        self.prior = PriorCorrection.from_dict(self.meta.get("prior_correction")) if use_prior else None
        self._clouds = ResampledClouds(self.n_points, lambda pts: np.ascontiguousarray(pts, dtype=np.float32),
                                       cloud_provider)

    @property
    def n_points(self) -> int:
        return int(self.config["n_points"])

    def prepare(self, cloud: Any) -> np.ndarray:
        """The cloud resampled to ``n_points`` as float32 ``(n_points, 3)`` (cached)."""
        return self._clouds.get(cloud)

    def logits(self, points: np.ndarray, starts: np.ndarray, goals: np.ndarray) -> np.ndarray:
        """The network's logits (float32) of one batch: ``points`` ``(P, 3)``, poses ``(B, 7)``."""
        feed = {"points": np.ascontiguousarray(points, dtype=np.float32),
                "starts": np.ascontiguousarray(starts, dtype=np.float32),
                "goals": np.ascontiguousarray(goals, dtype=np.float32)}
        return self.session.run([OUTPUT_NAME], feed)[0]

    def score(self, cloud: Any, starts: np.ndarray, goals: np.ndarray, prior_object: str | None = None) -> np.ndarray:
        """Probabilities; with a prior correction, that of ``prior_object`` (default: the cloud's
        name when it is one, else the correction for clouds of no known object)."""
        starts, goals = checked_pairs(starts, goals)
        pts = self.prepare(cloud)
        n = starts.shape[0]
        z = np.empty(n, dtype=float)
        if n == 0:
            return z
        for i in range(0, n, self.batch_size):
            z[i:i + self.batch_size] = self.logits(pts, starts[i:i + self.batch_size], goals[i:i + self.batch_size])
        return scores_from_logits(z, self.prior, cloud, prior_object)
