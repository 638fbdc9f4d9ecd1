"""The reachability classifier F(p_a, p_b) (paper IV-B-1): PointNet features of the object's
point cloud posed at p_a and at p_b, then an MLP; and :class:`LearnedScorer`, the planner's
batched ``Scorer``.

Per point (the authors' variant, facts sheet): 12 features, the cloud posed at the start and at
the goal, each re-centred on its centroid, plus both centroids::

    f_i = [R_a (y_i - c), R_b (y_i - c), X_a + R_a c, X_b + R_b c]      c = mean_i y_i

so the same object point is seen at both poses (the per-point motion is in the features).
Coordinates are divided by ``INPUT_SCALE_M`` (5 cm) so inputs are O(1). A shared point-wise MLP
(1-D convolutions of kernel 1) 12 -> 64 -> 128 -> 256, each layer batch norm + ReLU; every
layer's output is pooled over the points and the pools concatenated, then an MLP -> 128 -> 64 -> 1
(ReLU) and a sigmoid.

Two changes from the authors' network, both switchable in :class:`ModelConfig`
(``ModelConfig.paper()`` is their variant exactly, 1024 points):

* ``pooling="meanmax"`` (default): mean *and* max pooling of each layer (2 x 448 = 896).
  Mean pooling alone sees the average of the per-point features; max pooling keeps extremes
  (the points that move most, a protruding handle, the points nearest a roller), which is what
  the original PointNet relies on. Cost: nothing measurable (pooling is cheap next to the 128 ->
  256 layer).
* ``pose_features=True`` (default): 16 pose-pair features joined to the pooled vector before the
  MLP: both positions (scaled), the world-frame relative rotation R_b R_a^T as a matrix (9,
  continuous, unlike a rotation vector or quaternion at 180 degrees) and its angle / pi. The
  controller acts on exactly these quantities (it steers along log(R_b R_a^T) and X_b - X_a), so
  the classifier gets them directly instead of having to recover them from pooled point
  statistics. They are invariant under the symmetry augmentation (R_b G (R_a G)^T = R_b R_a^T),
  so the augmentation's label argument (``symmetry.py``) holds for the network's input too.

Point count: ``n_points=256`` by default (the authors used 1024). The cost is linear in the
point count and dominated by the 128 -> 256 layer; 256 points on a 68 mm object are ~10 mm apart,
finer than the 21.5 mm-radius rollers and the 5 mm success tolerance, and give a 4x speed-up on
CPU. Clouds are resampled to ``n_points`` by farthest-point sampling (deterministic, starting at
the point farthest from the centroid, so it does not depend on the order of the points); training
uses the same sampler from random starts, plus plain random subsets (``cloud_bank``), so both an
FPS cloud and a cloud a caller subsampled at random are inputs of the training distribution.

Regularisation (``dropout=0.5`` in the head, with weight decay 5e-4 and selection on the mean
per-object validation AUC in ``train.py``; the authors had none): with a few thousand pairs the
unregularised network fits its training set within ~20 epochs while its *within-object*
validation AUC stays where an almost untrained network already is (0.79 after one epoch, 2 766
training pairs); dropout 0.3 / 0.5 with weight decay 1e-4 / 5e-4 raised it to 0.820 / 0.824 on
the same split (runs of 2026-12-13, noted in issue 5).
"""

from __future__ import annotations

import itertools
import math
import os
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from rg_planner.learn.clouds import ResampledClouds, checked_pairs, farthest_point_sample
from rg_planner.learn.prior import scores_from_logits
from rg_planner.learn.clouds import default_cloud_provider as _default_cloud_provider

INPUT_SCALE_M = 0.05
"""Coordinates (metres) are divided by this before entering the network."""
POINT_FEATURES = 12
POSE_FEATURES = 16
POOLING = ("mean", "meanmax")
MODEL_FORMAT = "rg-reach-model"
MODEL_FORMAT_VERSION = 1
DEFAULT_BATCH = 256
"""Pairs per forward pass in the scorer: larger calls are chunked, which bounds memory (the widest
layer holds batch x points x 256 floats: 256 x 256 x 256 x 4 B = 64 MB)."""
EVAL_CHUNK_ROWS = 4096
"""In eval mode the point MLP runs on about this many points (pairs x points) at a time."""


@dataclass(frozen=True)
class ModelConfig:
    n_points: int = 256
    point_widths: tuple[int, ...] = (64, 128, 256)
    head_widths: tuple[int, ...] = (128, 64)
    pooling: str = "meanmax"
    pose_features: bool = True
    dropout: float = 0.5
    """Dropout after each hidden head layer (see the module docstring: regularisation)."""
    def __post_init__(self) -> None:
        if self.pooling not in POOLING:
            raise ValueError(f"pooling must be one of {POOLING}, got {self.pooling!r}")
        if self.n_points < 1 or not self.point_widths or min(self.point_widths) < 1:
            raise ValueError("n_points and point widths must be positive")
        object.__setattr__(self, "point_widths", tuple(int(w) for w in self.point_widths))
        object.__setattr__(self, "head_widths", tuple(int(w) for w in self.head_widths))

    @staticmethod
    def paper() -> ModelConfig:
        """The authors' network: 1024 points, mean pooling, no pose features."""
        return ModelConfig(n_points=1024, pooling="mean", pose_features=False, dropout=0.0)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["point_widths"] = list(self.point_widths)
        d["head_widths"] = list(self.head_widths)
        return d

    @staticmethod
    def from_dict(d: dict[str, Any]) -> ModelConfig:
        if d.get("hold_fractions"):
            raise ValueError("this model embeds a hold model; hold features were removed from the network "
                             "(they measured no gain, issue 5); retrain without them")
        known = set(ModelConfig.__dataclass_fields__)
        return ModelConfig(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in d.items() if k in known})


def _quadratic_form_map() -> torch.Tensor:
    """``(16, 9)``: the rotation matrix of a unit quaternion q (wxyz) is linear in the products
    q_i q_j: ``R.flatten() = (q q^T).flatten() @ C`` (the diagonal uses w^2 + x^2 - y^2 - z^2
    = 1 - 2 (y^2 + z^2), which holds for unit q)."""
    c = torch.zeros(4, 4, 9)
    w, x, y, z = range(4)

    def put(entry: int, terms: list[tuple[int, int, float]]) -> None:
        for i, j, v in terms:
            c[i, j, entry] += v

    put(0, [(w, w, 1), (x, x, 1), (y, y, -1), (z, z, -1)])
    put(1, [(x, y, 2), (w, z, -2)])
    put(2, [(x, z, 2), (w, y, 2)])
    put(3, [(x, y, 2), (w, z, 2)])
    put(4, [(w, w, 1), (x, x, -1), (y, y, 1), (z, z, -1)])
    put(5, [(y, z, 2), (w, x, -2)])
    put(6, [(x, z, 2), (w, y, -2)])
    put(7, [(y, z, 2), (w, x, 2)])
    put(8, [(w, w, 1), (x, x, -1), (y, y, -1), (z, z, 1)])
    return c.reshape(16, 9)


_QUAT_TO_MATRIX = _quadratic_form_map()


def quat_to_matrix_torch(q: torch.Tensor) -> torch.Tensor:
    """``(..., 4)`` wxyz quaternions (normalised here) to ``(..., 3, 3)`` rotation matrices: one
    outer product and one ``(16, 9)`` product (:func:`_quadratic_form_map`) instead of ~25
    elementwise operations (a planner call on one pair spent ~0.3 ms here)."""
    q = q / q.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    outer = (q[..., :, None] * q[..., None, :]).reshape(*q.shape[:-1], 16)
    return (outer @ _QUAT_TO_MATRIX.to(dtype=q.dtype, device=q.device)).reshape(*q.shape[:-1], 3, 3)


def pair_features(points: torch.Tensor, starts: torch.Tensor, goals: torch.Tensor, with_pose: bool) -> tuple[torch.Tensor, torch.Tensor | None]:
    """Per-point features ``(B, P, 12)`` and pose-pair features ``(B, 16)`` (or None).

    ``points``: ``(P, 3)`` shared by the batch, or ``(B, P, 3)``; ``starts``/``goals``: ``(B, 7)``."""
    ra = quat_to_matrix_torch(starts[:, 3:7])
    rb = quat_to_matrix_torch(goals[:, 3:7])
    if points.dim() == 2:
        c = points.mean(dim=0)
        y = points - c
        ya = torch.einsum("bij,pj->bpi", ra, y)
        yb = torch.einsum("bij,pj->bpi", rb, y)
        ca = starts[:, :3] + ra @ c
        cb = goals[:, :3] + rb @ c
    else:
        c = points.mean(dim=1)
        y = points - c[:, None, :]
        ya = torch.einsum("bij,bpj->bpi", ra, y)
        yb = torch.einsum("bij,bpj->bpi", rb, y)
        ca = starts[:, :3] + torch.einsum("bij,bj->bi", ra, c)
        cb = goals[:, :3] + torch.einsum("bij,bj->bi", rb, c)
    b, p = ya.shape[0], ya.shape[1]
    centres = torch.cat([ca, cb], dim=1)[:, None, :].expand(b, p, 6)
    feats = torch.cat([ya, yb, centres], dim=2) / INPUT_SCALE_M
    if not with_pose:
        return feats, None
    rel = rb @ ra.transpose(1, 2)
    cos = ((rel.diagonal(dim1=1, dim2=2).sum(-1) - 1.0) / 2.0).clamp(-1.0, 1.0)
    angle = torch.acos(cos) / math.pi
    pose = torch.cat([starts[:, :3] / INPUT_SCALE_M, goals[:, :3] / INPUT_SCALE_M, rel.reshape(b, 9), angle[:, None]], dim=1)
    return feats, pose


def pool_points_train(layers: nn.ModuleList, norms: nn.ModuleList, feats: torch.Tensor, meanmax: bool) -> torch.Tensor:
    """Shared point MLP (linear + batch norm + ReLU per layer) on ``(B, P, F)`` features; every
    layer's output pooled over the points (mean, and max when ``meanmax``), concatenated."""
    b, p, f = feats.shape
    h = feats.reshape(b * p, f)
    pools: list[torch.Tensor] = []
    for lin, bn in zip(layers, norms):
        h = torch.relu(bn(lin(h)))
        hb = h.reshape(b, p, -1)
        pools.append(hb.mean(dim=1))
        if meanmax:
            pools.append(hb.amax(dim=1))
    return torch.cat(pools, dim=1)


def fold_batch_norm(layers: nn.ModuleList, norms: nn.ModuleList) -> list[tuple[torch.Tensor, torch.Tensor]]:
    """(W', b') per point layer with the eval-mode batch norm folded into the linear map:
    gamma (W x + b - mu) / sqrt(var + eps) + beta = W' x + b'."""
    out = []
    for lin, bn in zip(layers, norms):
        scale = bn.weight / torch.sqrt(bn.running_var + bn.eps)
        out.append(((lin.weight * scale[:, None]).t().contiguous(), (lin.bias - bn.running_mean) * scale + bn.bias))
    return out


def pool_points_eval(folded: list[tuple[torch.Tensor, torch.Tensor]], feats: torch.Tensor, meanmax: bool) -> torch.Tensor:
    """:func:`pool_points_train` in eval mode, faster on CPU: batch norm folded into the linear
    maps, in-place ReLU, and the batch taken a few rows at a time so that each chunk's
    activations stay in cache (measured ~2x faster than one big batch here)."""
    b, p, f = feats.shape
    chunk = max(1, EVAL_CHUNK_ROWS // p)
    out = []
    for i in range(0, b, chunk):
        x = feats[i:i + chunk]
        n = x.shape[0]
        h = x.reshape(n * p, f)
        pools: list[torch.Tensor] = []
        for w, bias in folded:
            h = torch.addmm(bias, h, w).relu_()
            hv = h.view(n, p, -1)
            pools.append(hv.mean(dim=1))
            if meanmax:
                pools.append(hv.amax(dim=1))
        out.append(torch.cat(pools, dim=1))
    return torch.cat(out, dim=0)


class ReachabilityNet(nn.Module):
    """``forward(points, starts, goals) -> logits (B,)``; :meth:`probability` applies the sigmoid."""

    def __init__(self, config: ModelConfig | None = None) -> None:
        super().__init__()
        self.config = config or ModelConfig()
        cfg = self.config
        widths = (POINT_FEATURES,) + cfg.point_widths
        self.point_layers = nn.ModuleList(nn.Linear(a, b) for a, b in itertools.pairwise(widths))
        self.point_norms = nn.ModuleList(nn.BatchNorm1d(w) for w in cfg.point_widths)
        pooled = sum(cfg.point_widths) * (2 if cfg.pooling == "meanmax" else 1)
        head_in = pooled + (POSE_FEATURES if cfg.pose_features else 0)
        layers: list[nn.Module] = []
        for w in cfg.head_widths:
            layers += [nn.Linear(head_in, w), nn.ReLU()]
            if cfg.dropout > 0:
                layers.append(nn.Dropout(cfg.dropout))
            head_in = w
        layers.append(nn.Linear(head_in, 1))
        self.head = nn.Sequential(*layers)

    def forward(self, points: torch.Tensor, starts: torch.Tensor, goals: torch.Tensor) -> torch.Tensor:
        feats, pose = pair_features(points, starts, goals, self.config.pose_features)
        meanmax = self.config.pooling == "meanmax"
        if self.training:
            pooled = pool_points_train(self.point_layers, self.point_norms, feats, meanmax)
        else:
            pooled = pool_points_eval(self.folded_point_layers(), feats, meanmax)
        extra = [pose] if pose is not None else []
        z = torch.cat([pooled] + extra, dim=1)
        return self.head(z).squeeze(-1)

    def folded_point_layers(self) -> list[tuple[torch.Tensor, torch.Tensor]]:
        return fold_batch_norm(self.point_layers, self.point_norms)

    def probability(self, points: torch.Tensor, starts: torch.Tensor, goals: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(self.forward(points, starts, goals))


def parameter_count(model: nn.Module, trainable_only: bool = False) -> int:
    return sum(p.numel() for p in model.parameters() if p.requires_grad or not trainable_only)


# ------------------------------------------------------------------------ point clouds
def cloud_bank(points: np.ndarray, n: int, copies: int, rng: np.random.Generator, random_fraction: float = 0.5) -> np.ndarray:
    """``copies`` training subsets ``(copies, n, 3)`` of one cloud: FPS from random start points
    and, for ``random_fraction`` of them, plain random subsets (so the network also handles
    clouds that a caller resampled at random, as the planner service does for request clouds)."""
    pts = np.asarray(points, dtype=float)
    m = pts.shape[0]
    n_random = round(random_fraction * copies) if m > n else 0
    out = []
    for i in range(copies):
        if i < n_random:
            out.append(pts[rng.choice(m, n, replace=False)])
        else:
            out.append(farthest_point_sample(pts, n, int(rng.integers(0, m))))
    return np.stack(out)


# ------------------------------------------------------------------------ model files
def save_model(path: str | os.PathLike, model: ReachabilityNet, meta: dict[str, Any] | None = None) -> Path:
    """Write weights + config + metadata atomically (``torch.load(weights_only=True)`` safe)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    blob = {
        "format": MODEL_FORMAT,
        "format_version": MODEL_FORMAT_VERSION,
        "config": model.config.to_dict(),
        "state_dict": {k: v.detach().cpu() for k, v in model.state_dict().items()},
        "meta": meta or {},
    }
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    torch.save(blob, tmp)
    os.replace(tmp, path)
    return path


def zero_subnormals(state_dict: dict[str, torch.Tensor]) -> int:
    """Set subnormal float weights (|w| < float32's smallest normal, ~1.2e-38) to zero, in place;
    returns how many. They change no score measurably (each contributes < 1e-36 to a logit) but
    make a CPU matrix product 10-30x slower where the hardware does not flush them (the shipped
    unified model held 8 266 in ``head.0.weight``; issue 20)."""
    n = 0
    for v in state_dict.values():
        if torch.is_floating_point(v):
            tiny = (v != 0) & (v.abs() < torch.finfo(v.dtype).tiny)
            n += int(tiny.sum())
            v[tiny] = 0.0
    return n


def load_model(path: str | os.PathLike, device: str | torch.device = "cpu") -> tuple[ReachabilityNet, dict[str, Any]]:
    """The network (eval mode, subnormal weights zeroed: :func:`zero_subnormals`) and its meta."""
    blob = torch.load(Path(path), map_location=device, weights_only=True)
    if not isinstance(blob, dict) or blob.get("format") != MODEL_FORMAT:
        raise ValueError(f"{path} is not a {MODEL_FORMAT} file")
    if int(blob.get("format_version", -1)) > MODEL_FORMAT_VERSION:
        raise ValueError(f"{path}: model format {blob.get('format_version')} is newer than this code")
    model = ReachabilityNet(ModelConfig.from_dict(blob["config"]))
    zero_subnormals(blob["state_dict"])
    model.load_state_dict(blob["state_dict"])
    model.to(device).eval()
    return model, dict(blob.get("meta", {}))


# ------------------------------------------------------------------------ fast inference
DEFAULT_INFERENCE_THREADS = 1
"""Torch threads in the planner service: the classifier's batches are small (2..40 pairs), and on
this 2-core machine a second torch thread fights the sim, controller and router for the cores
(issue 20: 1 thread 1.04 -> 0.80 s with the stack running)."""


def configure_inference(threads: int = DEFAULT_INFERENCE_THREADS) -> bool:
    """Process-wide torch settings for the planner service: ``threads`` intra-op threads and
    denormal floats flushed to zero (subnormal activations make a CPU matrix product 10-30x
    slower; flushing changes no score by more than ~1e-30). Returns whether the CPU supports
    flushing. For services only: it changes global state (the tests and lab code do not call it)."""
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise ValueError(f"torch threads must be an int >= 1, got {threads!r}")
    torch.set_num_threads(threads)
    return bool(torch.set_flush_denormal(True))


class FactorisedNet:
    """Eval-mode :class:`ReachabilityNet` probabilities computed with the first point layer
    factorised per pose (same function, float rounding aside: scores equal to within ~1e-6).

    Why only the first layer. The network sees both poses *jointly*: every point's 12 features
    ``[R_a y_i, R_b y_i, c_a, c_b] / s`` (``y_i`` the centred cloud, ``c = X + R c0``) go through
    a shared MLP whose first ReLU mixes the two poses, so the pooled PointNet embedding is a
    function of the pair, not of each orientation: it cannot be cached per orientation (that
    needs a two-branch network ``head(E(p_a), E(p_b), pose features)`` and retrained models).
    What does separate exactly is the first layer's pre-activation (linear in the features, batch
    norm folded)::

        W f_i + b = y_i (R_a^T W_a + R_b^T W_b) / s + (c_a W_ca + c_b W_cb) / s + b

    i.e. one ``3 x 64`` matrix per orientation (``R^T W``, cheap enough not to cache) and one
    64-vector per pair, instead of building the ``(B, P, 12)`` feature tensor and a 12-wide
    product per point. Layers 2, 3 (~98 % of the FLOPs), the pooling and the head are unchanged.
    The folded weights are computed once and refreshed when the model's parameters change."""

    def __init__(self, model: ReachabilityNet) -> None:
        self.model = model
        self._version: tuple[int, ...] | None = None
        self._tensors = tuple(itertools.chain(model.parameters(), model.buffers()))
        """The model's tensors, listed once (walking the module tree took ~0.4 ms a call). The
        folded weights follow every in-place change of them (optimizer steps, ``load_state_dict``);
        a tensor *replaced* by a new object is not seen: build a new ``FactorisedNet`` then."""

    def _params_version(self) -> tuple[int, ...]:
        return tuple(t._version for t in self._tensors)

    def _refresh(self) -> None:
        v = self._params_version()
        if v == self._version:
            return
        with torch.no_grad():
            folded = fold_batch_norm(self.model.point_layers, self.model.point_norms)
            w1, b1 = folded[0]  # (12, w1), (w1,)
            w1 = w1 / INPUT_SCALE_M
            self.w_a, self.w_b = w1[0:3].contiguous(), w1[3:6].contiguous()
            self.w_ca, self.w_cb = w1[6:9].contiguous(), w1[9:12].contiguous()
            self.b1 = b1.contiguous()
            self.rest = [(w.contiguous(), b.contiguous()) for w, b in folded[1:]]
        self._version = v

    def probability(self, points: torch.Tensor, starts: torch.Tensor, goals: torch.Tensor) -> torch.Tensor:
        """``points`` ``(P, 3)`` shared by the batch; ``starts``/``goals`` ``(B, 7)``."""
        return torch.sigmoid(self.logits(points, starts, goals))

    def logits(self, points: torch.Tensor, starts: torch.Tensor, goals: torch.Tensor) -> torch.Tensor:
        """The network's ``forward`` (eval mode)."""
        if self.model.training:
            raise RuntimeError("FactorisedNet is for eval mode (call model.eval())")
        self._refresh()
        cfg = self.model.config
        meanmax = cfg.pooling == "meanmax"
        ra = quat_to_matrix_torch(starts[:, 3:7])
        rb = quat_to_matrix_torch(goals[:, 3:7])
        c0 = points.mean(dim=0)
        y = points - c0
        ca = starts[:, :3] + ra @ c0
        cb = goals[:, :3] + rb @ c0
        m = ra.transpose(1, 2) @ self.w_a + rb.transpose(1, 2) @ self.w_b  # (B, 3, w1)
        const = torch.addmm(torch.addmm(self.b1, ca, self.w_ca), cb, self.w_cb)  # (B, w1)
        b, p = starts.shape[0], points.shape[0]
        chunk = max(1, EVAL_CHUNK_ROWS // p)
        pooled = []
        for i in range(0, b, chunk):
            n = min(chunk, b - i)
            h = torch.matmul(y, m[i:i + n]).add_(const[i:i + n, None, :]).relu_()  # (n, P, w1)
            pools = [h.mean(dim=1)] + ([h.amax(dim=1)] if meanmax else [])
            h = h.view(n * p, -1)
            for w, bias in self.rest:
                h = torch.addmm(bias, h, w).relu_()
                hv = h.view(n, p, -1)
                pools.append(hv.mean(dim=1))
                if meanmax:
                    pools.append(hv.amax(dim=1))
            pooled.append(torch.cat(pools, dim=1))
        z = torch.cat(pooled, dim=0)
        if cfg.pose_features:
            rel = rb @ ra.transpose(1, 2)
            cos = ((rel.diagonal(dim1=1, dim2=2).sum(-1) - 1.0) / 2.0).clamp(-1.0, 1.0)
            angle = torch.acos(cos) / math.pi
            pose = torch.cat([starts[:, :3] / INPUT_SCALE_M, goals[:, :3] / INPUT_SCALE_M, rel.reshape(b, 9),
                              angle[:, None]], dim=1)
            z = torch.cat([z, pose], dim=1)
        return self.model.head(z).squeeze(-1)


# ------------------------------------------------------------------------ the planner's scorer
@dataclass
class LearnedScorer:
    """The planner's ``Scorer`` backed by a :class:`ReachabilityNet`.

    ``score(cloud, starts, goals)``: ``cloud`` is an ``(M, 3)`` object-frame point cloud (metres),
    or a known object's name (resolved by ``cloud_provider``, default the simulator's sampler);
    it is resampled to the model's point count once and cached (by content). Pairs are scored in
    chunks of ``batch_size`` under ``torch.inference_mode``; returns ``(N,)`` float64 in [0, 1].
    """

    model: ReachabilityNet
    device: str = "cpu"
    batch_size: int = DEFAULT_BATCH
    cloud_provider: Callable[[str], np.ndarray] = _default_cloud_provider
    name: str = ""
    meta: dict[str, Any] = field(default_factory=dict)
    use_prior: bool = True
    """Apply the model's prior correction (``prior.py``; in ``meta`` when training recorded one)."""
    accepts_prior_object = True
    """``score`` takes ``prior_object`` (for callers that pass an array cloud of a known object)."""
    factorised: bool = True
    """Score with :class:`FactorisedNet` (the same network, its first layer factorised per pose;
    ~1e-6 from ``model.probability``); False: ``model.probability``."""
    _clouds: ResampledClouds = field(init=False, repr=False)

    def __post_init__(self) -> None:
        from rg_planner.learn.prior import PriorCorrection

        self.model.to(self.device).eval()
        self._fast = FactorisedNet(self.model)
        if self.batch_size < 1:
            raise ValueError("batch_size must be positive")
        self.prior = PriorCorrection.from_dict(self.meta.get("prior_correction")) if self.use_prior else None
        self._clouds = ResampledClouds(
            self.n_points, lambda pts: torch.as_tensor(pts, dtype=torch.float32, device=self.device), self.cloud_provider)

    @property
    def n_points(self) -> int:
        return self.model.config.n_points

    def prepare(self, cloud: Any) -> torch.Tensor:
        """The cloud resampled to ``n_points`` as a float32 tensor on the device (cached)."""
        return self._clouds.get(cloud)

    def score(self, cloud: Any, starts: np.ndarray, goals: np.ndarray, prior_object: str | None = None) -> np.ndarray:
        """Probabilities; with a prior correction, that of ``prior_object`` (default: the cloud's
        name when it is one, else the correction for clouds of no known object)."""
        starts, goals = checked_pairs(starts, goals)
        pts = self.prepare(cloud)
        n = starts.shape[0]
        z = np.empty(n, dtype=float)
        if n == 0:
            return z
        s_all = torch.as_tensor(starts, dtype=torch.float32, device=self.device)
        g_all = torch.as_tensor(goals, dtype=torch.float32, device=self.device)
        net = self._fast.logits if self.factorised else self.model
        with torch.inference_mode():
            for i in range(0, n, self.batch_size):
                z[i:i + self.batch_size] = net(pts, s_all[i:i + self.batch_size], g_all[i:i + self.batch_size]).cpu().numpy()
        return scores_from_logits(z, self.prior, cloud, prior_object)
