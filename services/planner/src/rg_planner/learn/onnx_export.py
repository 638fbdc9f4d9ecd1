"""ONNX export of a shipped ``.pt`` model (torch side; the planner service runs the result with
``onnx_scorer.OnnxScorer``, which needs only numpy and onnxruntime).

The graph is the network's eval-mode forward exactly as :class:`~rg_planner.learn.model.FactorisedNet`
computes it (batch norm folded, first point layer factorised per pose) from the raw inputs::

    logits = graph(points (P, 3) float32, starts (B, 7) float32, goals (B, 7) float32)   # (B,)

so the quaternion-to-matrix conversion, centring, input scaling and pose features are inside
the graph; the sigmoid, the prior correction and the temperature (``prior.py``) are applied by
the scorer, as :class:`~rg_planner.learn.model.LearnedScorer` does. ``B`` and ``P`` are dynamic.

Re-export after retraining (needs the ``export`` extra: onnx, onnxscript)::

    uv run --with onnx --with onnxscript python -m rg_planner.learn.onnx_export          # every shipped model
    uv run --with onnx --with onnxscript python -m rg_planner.learn.onnx_export cube.pt  # one file

It writes ``NAME.onnx`` next to ``NAME.pt`` and checks the result against torch
(:data:`EXPORT_TOLERANCE` on random pose pairs) with onnxruntime before replacing the file.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from rg_planner.learn.model import INPUT_SCALE_M, MODEL_FORMAT, FactorisedNet, ReachabilityNet, load_model, quat_to_matrix_torch

from rg_planner.learn.onnx_scorer import META_CONFIG, META_FORMAT, META_META, ONNX_SUFFIX, OUTPUT_NAME
OPSET = 18
EXPORT_TOLERANCE = 1e-5
"""Largest probability difference torch vs onnxruntime accepted by :func:`export_model`."""
INPUT_NAMES = ("points", "starts", "goals")


class ExportGraph(nn.Module):
    """:meth:`FactorisedNet.logits` without the chunking (onnxruntime bounds its own memory)."""

    def __init__(self, model: ReachabilityNet) -> None:
        super().__init__()
        fast = FactorisedNet(model)
        fast._refresh()
        self.meanmax = model.config.pooling == "meanmax"
        self.pose_features = model.config.pose_features
        for k in ("w_a", "w_b", "w_ca", "w_cb", "b1"):
            self.register_buffer(k, getattr(fast, k).detach().clone())
        self.rest_w = nn.ParameterList([nn.Parameter(w.detach().clone(), requires_grad=False) for w, _ in fast.rest])
        self.rest_b = nn.ParameterList([nn.Parameter(b.detach().clone(), requires_grad=False) for _, b in fast.rest])
        self.head = model.head

    def forward(self, points: torch.Tensor, starts: torch.Tensor, goals: torch.Tensor) -> torch.Tensor:
        ra = quat_to_matrix_torch(starts[:, 3:7])
        rb = quat_to_matrix_torch(goals[:, 3:7])
        c0 = points.mean(dim=0)
        y = points - c0
        ca = starts[:, :3] + ra @ c0
        cb = goals[:, :3] + rb @ c0
        m = ra.transpose(1, 2) @ self.w_a + rb.transpose(1, 2) @ self.w_b
        const = self.b1 + ca @ self.w_ca + cb @ self.w_cb
        h = torch.relu(torch.matmul(y, m) + const[:, None, :])  # (B, P, w1)
        pools = [h.mean(dim=1)] + ([h.amax(dim=1)] if self.meanmax else [])
        for w, bias in zip(self.rest_w, self.rest_b):
            h = torch.relu(torch.matmul(h, w) + bias)
            pools.append(h.mean(dim=1))
            if self.meanmax:
                pools.append(h.amax(dim=1))
        z = torch.cat(pools, dim=1)
        if self.pose_features:
            b = starts.shape[0]
            rel = rb @ ra.transpose(1, 2)
            cos = ((rel.diagonal(dim1=1, dim2=2).sum(-1) - 1.0) / 2.0).clamp(-1.0, 1.0)
            angle = torch.acos(cos) / math.pi
            pose = torch.cat([starts[:, :3] / INPUT_SCALE_M, goals[:, :3] / INPUT_SCALE_M, rel.reshape(b, 9),
                              angle[:, None]], dim=1)
            z = torch.cat([z, pose], dim=1)
        return self.head(z).squeeze(-1)


def random_pose_pairs(n: int, rng: np.random.Generator, max_pos_m: float = 0.02) -> tuple[np.ndarray, np.ndarray]:
    """``n`` random (start, goal) pairs ``(n, 7)``: positions in a +-``max_pos_m`` box, uniform
    random unit quaternions (wxyz)."""
    def poses() -> np.ndarray:
        q = rng.normal(size=(n, 4))
        q /= np.linalg.norm(q, axis=1, keepdims=True)
        return np.concatenate([rng.uniform(-max_pos_m, max_pos_m, size=(n, 3)), q], axis=1)
    return poses(), poses()


def _strip_trace(proto) -> None:
    """Drop the exporter's per-node metadata and doc strings: source stack traces holding this
    machine's absolute paths, which the shipped files must not carry (the graph is unchanged)."""
    graphs = [proto.graph] + [f for f in proto.functions]
    for g in graphs:
        for node in g.node:
            del node.metadata_props[:]
            node.doc_string = ""
        if hasattr(g, "doc_string"):
            g.doc_string = ""


def export_bytes(model: ReachabilityNet, meta: dict[str, Any] | None = None) -> bytes:
    """The serialised ONNX model of ``model`` (eval mode), with the model's config and ``meta``
    (prior correction, temperature, card data) as JSON in its metadata (:data:`META_CONFIG`,
    :data:`META_META`), so the ``.onnx`` file is self-contained."""
    model.eval()
    graph = ExportGraph(model).eval()
    rng = np.random.default_rng(0)
    s, g = random_pose_pairs(4, rng)
    pts = torch.as_tensor(rng.normal(scale=0.02, size=(model.config.n_points, 3)), dtype=torch.float32)
    args = (pts, torch.as_tensor(s, dtype=torch.float32), torch.as_tensor(g, dtype=torch.float32))
    batch, n_pts = torch.export.Dim("batch"), torch.export.Dim("points")
    with torch.no_grad():
        prog = torch.onnx.export(graph, args, input_names=list(INPUT_NAMES), output_names=[OUTPUT_NAME],
                                 dynamic_shapes={"points": {0: n_pts}, "starts": {0: batch}, "goals": {0: batch}},
                                 opset_version=OPSET, dynamo=True, external_data=False, verify=False)
    proto = prog.model_proto
    _strip_trace(proto)
    for key, value in ((META_FORMAT, MODEL_FORMAT), (META_CONFIG, json.dumps(model.config.to_dict())),
                       (META_META, json.dumps(meta or {}))):
        entry = proto.metadata_props.add()
        entry.key, entry.value = key, value
    return proto.SerializeToString()


def max_difference(model: ReachabilityNet, onnx_bytes: bytes, n: int = 512, seed: int = 1) -> float:
    """Largest |p_torch - p_onnx| (probabilities, before any prior correction) over ``n`` random
    pose pairs on a random cloud of the model's point count."""
    import onnxruntime as ort

    rng = np.random.default_rng(seed)
    s, g = random_pose_pairs(n, rng)
    pts = rng.normal(scale=0.02, size=(model.config.n_points, 3)).astype(np.float32)
    sess = ort.InferenceSession(onnx_bytes, providers=["CPUExecutionProvider"])
    z = sess.run([OUTPUT_NAME], {"points": pts, "starts": s.astype(np.float32), "goals": g.astype(np.float32)})[0]
    p_onnx = 1.0 / (1.0 + np.exp(-z.astype(float)))
    with torch.inference_mode():
        p_torch = FactorisedNet(model).probability(torch.as_tensor(pts), torch.as_tensor(s, dtype=torch.float32),
                                                   torch.as_tensor(g, dtype=torch.float32)).double().numpy()
    return float(np.max(np.abs(p_onnx - p_torch)))


def export_model(pt_path: str | os.PathLike, onnx_path: str | os.PathLike | None = None) -> tuple[Path, float]:
    """Export ``pt_path`` to ``onnx_path`` (default: same name, ``.onnx``); returns the path and
    the checked difference. Raises ``RuntimeError`` (and writes nothing) above the tolerance."""
    pt_path = Path(pt_path)
    out = Path(onnx_path) if onnx_path is not None else pt_path.with_suffix(ONNX_SUFFIX)
    model, meta = load_model(pt_path)
    data = export_bytes(model, meta)
    diff = max_difference(model, data)
    if not diff <= EXPORT_TOLERANCE:
        raise RuntimeError(f"{pt_path}: onnxruntime differs from torch by {diff:.3g} > {EXPORT_TOLERANCE}")
    tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp")
    tmp.write_bytes(data)
    os.replace(tmp, out)
    return out, diff


def main(argv: list[str] | None = None) -> int:
    from rg_planner.learn.registry import PACKAGE_MODELS_DIR

    p = argparse.ArgumentParser(prog="python -m rg_planner.learn.onnx_export", description=__doc__.split("\n\n")[0])
    p.add_argument("models", nargs="*", help=".pt files (default: every shipped model in rg_planner/models/)")
    args = p.parse_args(argv)
    paths = [Path(m) for m in args.models] or sorted(PACKAGE_MODELS_DIR.glob("*.pt"))
    for path in paths:
        out, diff = export_model(path)
        print(f"{out}  {out.stat().st_size / 1e6:.2f} MB  max |p_torch - p_onnx| = {diff:.2e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
