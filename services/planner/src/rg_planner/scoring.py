"""Where the planner service gets its reachability classifier and object cloud for a request.

A :class:`ScorerProvider` maps a request's object (a known name, or an object-frame point
cloud) to a :class:`Scoring`: the scorer the RRT core calls and the ``cloud`` argument it
passes through to it. Two sources:

``learned`` (the default)
    The PointNet classifier, loaded through ``rg_planner.learn.registry`` (``load_scorer(name)``,
    ``available_models()``), imported lazily so the service and its tests run without torch
    models. The default model is the unified one (``"unified"``, trained on all training
    objects); ``per_object=True`` uses an object's own model when the registry has one (model
    name = object name) and the unified model otherwise (unseen objects, point clouds). A
    missing registry module or model is a :class:`ProviderError` at service start, whose
    message tells the user to pass ``--scorer synthetic``.

``synthetic``
    The core's :class:`~rg_planner.core.ThresholdScorer`: an edge is reachable (score 1) iff
    its rotation is below ``max_rot_rad`` (default 40 deg) and its translation below
    ``max_pos_m`` (default 10 mm), whatever the object. It knows nothing about the hand or the
    object: paths it accepts are geometrically plausible, not checked against the controller.
    For tests, benchmarks and running the stack without a trained model. The service logs a
    warning at start and names it in every reply (``"scorer": "synthetic"``).

Object clouds. Known objects are sampled once (seed 0, cached) with
``cloud_for_object(name, n, seed)``: by default the shared object geometry's surface sampler
``rg_common.object_geometry.sample_surface`` (the surfaces the sim collides with). Inject your
own callable to use e.g. the authors' clouds; :func:`box_cloud` (points on the surface of the
object's bounding box from ``rg_common.objects``) is a coarse alternative.

A request's own cloud (``PlanRequest.points``, 64..20000 points, already checked finite and
within a metre by the codec) is checked here (:func:`check_cloud`: centroid near the origin,
sensible extent) and resampled, seeded by the request's seed (:func:`resample`).

Point counts. A scorer that resamples clouds itself (it has a ``prepare`` method, as the
learned ``LearnedScorer`` has: farthest-point sampling to its ``n_points``, cached by content)
gets what its training saw: a known object's ``KNOWN_CLOUD_POINTS``-point sampler cloud
(training's inference cloud is that cloud, farthest-point sampled), and a request cloud reduced
to at most ``OVERSAMPLE`` x ``n_points`` points (which bounds the sampling cost). Any other
scorer gets exactly its ``n_points`` (default 1024).

Learned scorers are called under a per-model lock: ``LearnedScorer`` keeps an unsynchronised
cloud cache, and the service's workers share one instance (torch already spreads one call over
the cores). ``OnnxScorer`` (``--runtime onnx``, no torch: ``learn/onnx_scorer.py``) has the same
interface and cache and is wrapped the same way.
"""

from __future__ import annotations

import importlib
import logging
import math
import threading
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from rg_common.errors import MessageError
from rg_common.object_geometry import sample_surface
from rg_common.objects import OBJECT_NAMES, OBJECTS

from rg_planner.core import Scorer, ThresholdScorer

log = logging.getLogger("rg.planner.scoring")

SOURCE_LEARNED = "learned"
SOURCE_SYNTHETIC = "synthetic"
SOURCES = (SOURCE_LEARNED, SOURCE_SYNTHETIC)
UNIFIED_MODEL = "unified"
REGISTRY_MODULE = "rg_planner.learn.registry"

DEFAULT_POINTS = 1024
"""Cloud size when the scorer does not say (the authors' training clouds have 1024 points)."""
POINT_COUNT_ATTRS = ("n_points", "num_points", "points_per_cloud")
"""Attributes a learned scorer may use to announce the point count it was trained on."""
OBJECT_CLOUD_SEED = 0
"""Seed of the cached clouds of known objects (one fixed cloud per object)."""
KNOWN_CLOUD_POINTS = 1024
"""Known-object cloud handed to a self-resampling scorer: training's size (``sample_surface(name,
1024, 0)``, then farthest-point sampled by the scorer)."""
OVERSAMPLE = 4
"""A self-resampling scorer gets request clouds of at most this many times its point count
(farthest-point sampling 20000 points costs ~0.8 s here, 4 x 256 ~ 15 ms)."""
CLOUD_CENTRE_TOLERANCE_M = 0.02
"""A request cloud's centroid must lie within this of its frame origin. Poses are those of the
object frame, and the grasp frame's origin is the nominal centre of a grasped object, so a cloud
far from its origin describes an object the hand does not hold (or one in another frame, e.g.
world coordinates). Centroid, not bounding-box centre: a handle moves the box centre (mug:
11 mm) much more than the centroid (2 mm)."""
CLOUD_MIN_EXTENT_M = 0.005
CLOUD_MAX_EXTENT_M = 0.25
"""The cloud's largest bounding-box side must lie in this range: below, it is degenerate (all
points in one spot); above, no hand of this size holds it (the known objects are 6..14 cm)."""
SYNTHETIC_MAX_ROT_RAD = math.radians(40.0)
SYNTHETIC_MAX_POS_M = 0.010

CloudForObject = Callable[[str, int, int], np.ndarray]
"""``(name, n_points, seed) -> (n_points, 3)`` object-frame cloud in metres."""


class ProviderError(RuntimeError):
    """The scorer source cannot be set up (missing module or model): raised at service start."""


@dataclass(frozen=True)
class Scoring:
    """What one request plans with: ``plan(..., scorer, cloud, ...)``; ``model`` names it."""

    scorer: Scorer
    cloud: np.ndarray
    model: str
    """``"synthetic"``, or ``"learned:<model name>"``."""


# ------------------------------------------------------------------ clouds
def box_cloud(size_m, n: int, seed: int) -> np.ndarray:
    """``n`` points uniform by area on the surface of a box of ``size_m`` centred on the origin."""
    size = np.asarray(size_m, dtype=float)
    half = size / 2.0
    rng = np.random.default_rng(seed)
    # faces: axis a at +-half[a]; area of a face normal to a is the product of the other sides
    areas = np.array([size[1] * size[2], size[0] * size[2], size[0] * size[1]])
    axis = rng.choice(3, size=n, p=areas / areas.sum())
    pts = rng.uniform(-half, half, size=(n, 3))
    sign = np.where(rng.random(n) < 0.5, -1.0, 1.0)
    pts[np.arange(n), axis] = sign * half[axis]
    return pts


def box_cloud_for_object(name: str, n: int, seed: int) -> np.ndarray:
    return box_cloud(OBJECTS[name].size_m, n, seed)


def default_cloud_for_object() -> tuple[CloudForObject, str]:
    """The shared geometry's seeded surface sampler (the surfaces the sim collides with)."""
    return sample_surface, "geometry"


def check_cloud(points: np.ndarray) -> None:
    """Reject clouds that cannot be an object held in the hand (MessageError with a code)."""
    extent = float(np.max(points.max(axis=0) - points.min(axis=0)))
    if not CLOUD_MIN_EXTENT_M <= extent <= CLOUD_MAX_EXTENT_M:
        raise MessageError(
            f"PlanRequest.points: largest extent {extent:.4g} m outside [{CLOUD_MIN_EXTENT_M}, {CLOUD_MAX_EXTENT_M}] m "
            "(points are in metres)", "bad_cloud")
    centroid = points.mean(axis=0)
    off = float(np.linalg.norm(centroid))
    if off > CLOUD_CENTRE_TOLERANCE_M:
        raise MessageError(
            f"PlanRequest.points: centroid {np.round(centroid, 4).tolist()} m is {off:.3f} m from the object-frame origin "
            f"(at most {CLOUD_CENTRE_TOLERANCE_M} m): give the cloud in the object frame, centred on the object",
            "off_centre")


def resample(points: np.ndarray, n: int, seed: int) -> np.ndarray:
    """Exactly ``n`` points of ``points``, seeded: a subset without replacement when there are
    enough, else all of them plus repeats drawn with replacement."""
    m = points.shape[0]
    rng = np.random.default_rng(seed)
    if m >= n:
        idx = rng.choice(m, size=n, replace=False)
    else:
        idx = np.concatenate([rng.permutation(m), rng.choice(m, size=n - m, replace=True)])
    return np.ascontiguousarray(points[idx], dtype=float)


def resamples_itself(scorer: Any) -> bool:
    return callable(getattr(scorer, "prepare", None))


class SerializedScorer:
    """``scorer.score`` under a lock (for scorers that are not thread-safe); same interface."""

    def __init__(self, inner: Any):
        self.inner = inner
        self._lock = threading.Lock()

    def score(self, cloud: Any, starts: np.ndarray, goals: np.ndarray, **kw: Any) -> np.ndarray:
        with self._lock:
            return self.inner.score(cloud, starts, goals, **kw)

    def __getattr__(self, name: str) -> Any:  # n_points, prepare, name, meta ...
        return getattr(self.inner, name)


class ForObject:
    """A scorer that scores an array cloud as the known object ``name`` (a learned model's prior
    correction is per object: ``learn/prior.py``); same interface."""

    def __init__(self, inner: Any, name: str):
        self.inner = inner
        self.object_name = name

    def score(self, cloud: Any, starts: np.ndarray, goals: np.ndarray) -> np.ndarray:
        return self.inner.score(cloud, starts, goals, prior_object=self.object_name)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)


def point_count(scorer: Any) -> int:
    for attr in POINT_COUNT_ATTRS:
        v = getattr(scorer, attr, None)
        if isinstance(v, int) and not isinstance(v, bool) and v > 0:
            return v
    return DEFAULT_POINTS


# ------------------------------------------------------------------ provider
class ScorerProvider:
    """Maps a request's object to a :class:`Scoring`. Thread-safe (clouds are cached under a lock).

    ``models``: model name -> scorer. ``default_model``: used for point clouds and for known
    objects without a model of their own (None: those requests are refused with ``no_model``).
    ``per_object``: a known object uses the model named like it when there is one.
    """

    def __init__(self, source: str, models: Mapping[str, Scorer], default_model: str | None,
                 per_object: bool = False, cloud_for_object: CloudForObject | None = None,
                 cloud_source: str = "custom", n_points: int | None = None):
        if source not in SOURCES:
            raise ValueError(f"unknown scorer source {source!r}; use one of {SOURCES}")
        if not models:
            raise ProviderError("no scorer models")
        if default_model is not None and default_model not in models:
            raise ValueError(f"default model {default_model!r} not among {sorted(models)}")
        self.source = source
        self.models = dict(models)
        self.default_model = default_model
        self.per_object = per_object
        if cloud_for_object is None:
            cloud_for_object, cloud_source = default_cloud_for_object()
        self.cloud_for_object = cloud_for_object
        self.cloud_source = cloud_source
        self._n_points = n_points
        self._clouds: dict[tuple[str, int], np.ndarray] = {}
        self._lock = threading.Lock()

    # -------------------------------------------------------------- construction
    @classmethod
    def synthetic(cls, max_rot_rad: float = SYNTHETIC_MAX_ROT_RAD, max_pos_m: float = SYNTHETIC_MAX_POS_M,
                  n_points: int = DEFAULT_POINTS, cloud_for_object: CloudForObject | None = None) -> ScorerProvider:
        if not (math.isfinite(max_rot_rad) and max_rot_rad > 0 and math.isfinite(max_pos_m) and max_pos_m > 0):
            raise ValueError("synthetic scorer limits must be finite and > 0")
        scorer = ThresholdScorer(max_rot_rad=max_rot_rad, max_pos_m=max_pos_m)
        return cls(SOURCE_SYNTHETIC, {SOURCE_SYNTHETIC: scorer}, SOURCE_SYNTHETIC, cloud_for_object=cloud_for_object,
                   n_points=n_points)

    @classmethod
    def learned(cls, model: str = UNIFIED_MODEL, per_object: bool = False, registry: Any = None,
                cloud_for_object: CloudForObject | None = None, balanced_scores: bool = False,
                runtime: str | None = None, threads: int | None = None) -> ScorerProvider:
        """Load the learned classifier(s); ``registry`` defaults to ``rg_planner.learn.registry``.
        ``balanced_scores``: the network's class-balanced output, without the models' prior
        correction (as the authors' planner used it). ``runtime``: ``"torch"`` (``.pt``) or
        ``"onnx"`` (``.onnx``, no torch needed), None: the registry's default (torch when
        installed); ``threads``: the onnx runtime's intra-op threads. Both are passed to the
        registry only when given (a registry without runtimes keeps working)."""
        hint = "pass --scorer synthetic to run with the synthetic threshold scorer instead"
        if registry is None:
            try:
                registry = importlib.import_module(REGISTRY_MODULE)
            except Exception as e:  # noqa: BLE001 - ImportError usually; a broken torch install raises others
                raise ProviderError(f"the learned classifier is not available ({REGISTRY_MODULE}: {type(e).__name__}: {e}); "
                                    f"{hint}") from None
        rt_kw = {"runtime": runtime} if runtime is not None else {}
        try:
            available = list(registry.available_models(**rt_kw))
        except Exception as e:  # noqa: BLE001 - any failure is a start-up error with a hint
            raise ProviderError(f"cannot list the trained models: {type(e).__name__}: {e}; {hint}") from None
        wanted = [model] if model in available else []
        if per_object:
            wanted += [n for n in OBJECT_NAMES if n in available and n != model]
        if not wanted:
            shipped = ", ".join(available) if available else "none"
            raise ProviderError(f"no trained model {model!r} (available: {shipped})"
                                + ("" if not per_object else " and no per-object models") + f"; {hint}")
        models: dict[str, Scorer] = {}
        for name in wanted:
            try:
                kw = dict(rt_kw, **({"use_prior": False} if balanced_scores else {}))
                if threads is not None:
                    kw["threads"] = threads
                models[name] = SerializedScorer(registry.load_scorer(name, **kw))
            except Exception as e:  # noqa: BLE001 - any load failure is a start-up error with a hint
                raise ProviderError(f"cannot load model {name!r}: {type(e).__name__}: {e}; {hint}") from None
        default = model if model in models else None
        if per_object:
            missing = [n for n in OBJECT_NAMES if n not in models]
            if missing:
                log.info("per-object models: %s; %s use %s", ", ".join(n for n in OBJECT_NAMES if n in models),
                         ", ".join(missing), repr(default) if default else "nothing (refused with no_model)")
        return cls(SOURCE_LEARNED, models, default, per_object=per_object, cloud_for_object=cloud_for_object)

    # -------------------------------------------------------------- queries
    def describe(self) -> str:
        models = ", ".join(sorted(self.models))
        return (f"scorer source {self.source} (models: {models}; default: {self.default_model}; "
                f"per object: {self.per_object}; known-object clouds: {self.cloud_source})")

    def label(self, model: str) -> str:
        return SOURCE_SYNTHETIC if self.source == SOURCE_SYNTHETIC else f"{SOURCE_LEARNED}:{model}"

    def n_points(self, model: str) -> int:
        return self._n_points if self._n_points is not None else point_count(self.models[model])

    def known_cloud_points(self, model: str) -> int:
        """Points of a known object's cloud for ``model`` (see the module docstring)."""
        if resamples_itself(self.models[model]):
            return max(KNOWN_CLOUD_POINTS, self.n_points(model))
        return self.n_points(model)

    def request_cloud_points(self, model: str, given: int) -> int:
        if resamples_itself(self.models[model]):
            return min(given, OVERSAMPLE * self.n_points(model))
        return self.n_points(model)

    def model_for_object(self, name: str) -> str:
        if self.per_object and name in self.models:
            return name
        if self.default_model is None:
            raise MessageError(f"no model for object {name!r} (loaded: {', '.join(sorted(self.models))})", "no_model")
        return self.default_model

    def object_cloud(self, name: str, n: int) -> np.ndarray:
        key = (name, n)
        with self._lock:
            cloud = self._clouds.get(key)
            if cloud is None:
                cloud = np.asarray(self.cloud_for_object(name, n, OBJECT_CLOUD_SEED), dtype=float)
                if cloud.shape != (n, 3) or not np.all(np.isfinite(cloud)):
                    raise RuntimeError(f"cloud_for_object({name!r}) gave {cloud.shape}, expected ({n}, 3) finite")
                cloud.setflags(write=False)
                self._clouds[key] = cloud
        return cloud

    def for_object(self, name: str) -> Scoring:
        if name not in OBJECTS:
            raise MessageError(f"unknown object {name!r}; known: {', '.join(OBJECT_NAMES)}", "unknown_value")
        model = self.model_for_object(name)
        scorer = self.models[model]
        if getattr(scorer, "accepts_prior_object", False):
            scorer = ForObject(scorer, name)
        return Scoring(scorer, self.object_cloud(name, self.known_cloud_points(model)), self.label(model))

    def for_points(self, points: np.ndarray, seed: int) -> Scoring:
        if self.default_model is None:
            raise MessageError("no model for point clouds: start the planner with the unified model", "no_model")
        check_cloud(points)
        model = self.default_model
        n = self.request_cloud_points(model, points.shape[0])
        return Scoring(self.models[model], resample(points, n, seed), self.label(model))

    def for_request(self, req) -> Scoring:
        """``req``: a decoded PlanRequest (exactly one of ``object`` and ``points`` is set)."""
        if req.points is not None:
            return self.for_points(np.asarray(req.points, dtype=float), req.seed)
        return self.for_object(req.object)

    def warm_up(self) -> None:
        """Build the clouds of all known objects now (first queries answer at full speed)."""
        for name in OBJECT_NAMES:
            try:
                self.for_object(name)
            except MessageError:
                pass
