"""Typed messages of the contract (DESIGN.md section 3) and the project's event payloads.

Every message is a frozen dataclass with ``to_wire()`` (a plain map of str keys) and
``from_wire(map)`` which validates types, shapes, finiteness, quaternion norms and ranges and
raises :class:`~rg_common.errors.MessageError` with a message naming the offending field.
Encoding to bytes is :mod:`rg_common.codec`'s job.

Each map carries ``"schema": SCHEMA_VERSION``; a map without it is accepted (plain clients),
a map with another version is rejected.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from . import hand
from .errors import MessageError
from .geometry import QUAT_NORM_TOLERANCE, Pose
from .objects import OBJECT_NAMES

SCHEMA_VERSION = 1
SCHEMA_FIELD = "schema"

PLAN_POINTS_MIN = 64
PLAN_POINTS_MAX = 20000
PLAN_MAX_ITERATIONS_MAX = 100_000
TIMEOUT_MAX_S = 3600.0
POINT_ABS_MAX_M = 1.0
"""Object-frame point coordinates beyond a metre are not a hand-sized object."""
POSE_ABS_MAX_M = 1.0
"""Positions in any message must lie within a metre of the grasp frame origin."""


# ------------------------------------------------------------------ field reader
class _Reader:
    """Typed, validating access to one wire map; every failure names the field path."""

    def __init__(self, data: Any, where: str):
        if not isinstance(data, dict):
            raise MessageError(f"{where}: expected a map, got {type(data).__name__}")
        self.data = data
        self.where = where

    def _path(self, key: str) -> str:
        return f"{self.where}.{key}"

    def has(self, key: str) -> bool:
        return self.data.get(key) is not None

    def raw(self, key: str) -> Any:
        if key not in self.data:
            raise MessageError(f"{self._path(key)}: missing required field", "missing_field")
        return self.data[key]

    def number(self, key: str, lo: float = -math.inf, hi: float = math.inf, default: Any = ...) -> float:
        if default is not ... and not self.has(key):
            return default
        return _number(self.raw(key), self._path(key), lo, hi)

    def integer(self, key: str, lo: int, hi: int, default: Any = ...) -> int:
        if default is not ... and not self.has(key):
            return default
        v = self.raw(key)
        if isinstance(v, bool) or not isinstance(v, int):
            raise MessageError(f"{self._path(key)}: expected an integer, got {type(v).__name__}")
        if not lo <= v <= hi:
            raise MessageError(f"{self._path(key)}: {v} outside [{lo}, {hi}]", "out_of_range")
        return v

    def boolean(self, key: str, default: Any = ...) -> bool:
        if default is not ... and not self.has(key):
            return default
        v = self.raw(key)
        if not isinstance(v, bool):
            raise MessageError(f"{self._path(key)}: expected a bool, got {type(v).__name__}")
        return v

    def string(self, key: str, default: Any = ..., choices: tuple[str, ...] | None = None) -> str:
        if default is not ... and not self.has(key):
            return default
        v = self.raw(key)
        if not isinstance(v, str):
            raise MessageError(f"{self._path(key)}: expected a string, got {type(v).__name__}")
        if choices is not None and v not in choices:
            raise MessageError(f"{self._path(key)}: unknown value {_short(v)}; known: {', '.join(choices)}", "unknown_value")
        return v

    def vector(self, key: str, length: int | None = None, default: Any = ...) -> tuple[float, ...]:
        if default is not ... and not self.has(key):
            return default
        return _vector(self.raw(key), self._path(key), length)

    def string_list(self, key: str) -> tuple[str, ...]:
        v = self.raw(key)
        if not isinstance(v, (list, tuple)) or not all(isinstance(s, str) for s in v):
            raise MessageError(f"{self._path(key)}: expected a list of strings")
        return tuple(v)

    def pose(self, key: str) -> Pose:
        return pose_from_wire(self.raw(key), self._path(key))

    def pose_list(self, key: str) -> tuple[Pose, ...]:
        v = self.raw(key)
        if not isinstance(v, (list, tuple)):
            raise MessageError(f"{self._path(key)}: expected a list of poses")
        return tuple(pose_from_wire(p, f"{self._path(key)}[{i}]") for i, p in enumerate(v))


DETAIL_VALUE_MAX_CHARS = 60
"""Values quoted in error details are cut to this length (a 5 MB name makes no 5 MB reply)."""


def _short(v: Any) -> str:
    text = repr(v)
    return text if len(text) <= DETAIL_VALUE_MAX_CHARS else text[:DETAIL_VALUE_MAX_CHARS] + f"... ({len(text)} chars)"


def _number(v: Any, where: str, lo: float = -math.inf, hi: float = math.inf) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise MessageError(f"{where}: expected a number, got {type(v).__name__}")
    f = float(v)
    if not math.isfinite(f):
        raise MessageError(f"{where}: value {f} is not finite", "non_finite")
    if not lo <= f <= hi:
        raise MessageError(f"{where}: {f} outside [{lo}, {hi}]", "out_of_range")
    return f


def _vector(v: Any, where: str, length: int | None) -> tuple[float, ...]:
    if not isinstance(v, (list, tuple)):
        raise MessageError(f"{where}: expected a list of numbers, got {type(v).__name__}")
    if length is not None and len(v) != length:
        raise MessageError(f"{where}: expected {length} values, got {len(v)}", "bad_shape")
    return tuple(_number(x, f"{where}[{i}]") for i, x in enumerate(v))


def pose_from_wire(data: Any, where: str = "pose") -> Pose:
    r = _Reader(data, where)
    pos = r.vector("pos_m", 3)
    for i, x in enumerate(pos):
        if abs(x) > POSE_ABS_MAX_M:
            raise MessageError(f"{where}.pos_m[{i}]: {x} m is further than {POSE_ABS_MAX_M} m from the grasp frame", "out_of_range")
    q = r.vector("quat_wxyz", 4)
    norm = math.sqrt(sum(x * x for x in q))
    if abs(norm - 1.0) > QUAT_NORM_TOLERANCE:
        raise MessageError(
            f"{where}.quat_wxyz: norm {norm:.6g}, expected a unit quaternion [w, x, y, z] (tolerance {QUAT_NORM_TOLERANCE})",
            "bad_quaternion",
        )
    return Pose.of(pos, q)


def points_from_wire(data: Any, where: str) -> np.ndarray:
    if not isinstance(data, (list, tuple)):
        raise MessageError(f"{where}: expected a list of [x, y, z] points")
    n = len(data)
    if not PLAN_POINTS_MIN <= n <= PLAN_POINTS_MAX:
        raise MessageError(f"{where}: {n} points, expected {PLAN_POINTS_MIN}..{PLAN_POINTS_MAX}", "bad_shape")
    try:
        arr = np.asarray(data, dtype=float)
    except (TypeError, ValueError) as e:
        raise MessageError(f"{where}: points must be numbers: {e}") from None
    if arr.shape != (n, 3):
        raise MessageError(f"{where}: expected shape ({n}, 3), got {arr.shape}", "bad_shape")
    if not np.all(np.isfinite(arr)):
        raise MessageError(f"{where}: non-finite coordinates", "non_finite")
    if np.max(np.abs(arr)) > POINT_ABS_MAX_M:
        raise MessageError(f"{where}: coordinates beyond {POINT_ABS_MAX_M} m; points are in metres", "out_of_range")
    return arr


# ------------------------------------------------------------------ base class
class Message:
    """Base of all messages: versioned wire maps."""

    KIND: ClassVar[str]

    def to_wire(self) -> dict:
        out = {SCHEMA_FIELD: SCHEMA_VERSION}
        out.update(self._fields_to_wire())
        return out

    def _fields_to_wire(self) -> dict:  # pragma: no cover - abstract
        raise NotImplementedError

    @classmethod
    def from_wire(cls, data: Any):
        r = _Reader(data, cls.KIND)
        if r.has(SCHEMA_FIELD):
            v = r.data[SCHEMA_FIELD]
            if v != SCHEMA_VERSION:
                raise MessageError(f"{cls.KIND}.{SCHEMA_FIELD}: version {_short(v)} not supported (this build speaks {SCHEMA_VERSION})", "bad_schema")
        return cls._from_reader(r)

    @classmethod
    def _from_reader(cls, r: _Reader):  # pragma: no cover - abstract
        raise NotImplementedError


def _joint_names(r: _Reader, key: str, exact: bool) -> tuple[str, ...]:
    names = r.string_list(key)
    if exact and names != hand.JOINT_NAMES:
        raise MessageError(f"{r.where}.{key}: expected the 12 joint names {list(hand.JOINT_NAMES)}, got {_short(list(names))}", "bad_shape")
    unknown = [n for n in names if n not in hand.JOINT_INDEX]
    if unknown:
        raise MessageError(f"{r.where}.{key}: unknown joint names {_short(unknown)}", "unknown_value")
    if len(set(names)) != len(names) or not names:
        raise MessageError(f"{r.where}.{key}: names must be non-empty and unique", "bad_shape")
    return names


# ------------------------------------------------------------------ contract messages
@dataclass(frozen=True)
class RollerState(Message):
    """Joint state of the whole hand; ``names`` are always the 12 joints in spec order."""

    KIND: ClassVar[str] = "RollerState"
    stamp_s: float
    position: tuple[float, ...]
    velocity: tuple[float, ...]
    effort: tuple[float, ...] | None = None
    names: tuple[str, ...] = hand.JOINT_NAMES
    target: tuple[float, ...] | None = None
    """Optional: the position targets the joints are servoing to right now (e.g. a grasp's
    squeeze), so a controller can continue from them instead of from the measurement."""

    def _fields_to_wire(self) -> dict:
        d = {"stamp_s": self.stamp_s, "names": list(self.names), "position": list(self.position), "velocity": list(self.velocity)}
        if self.effort is not None:
            d["effort"] = list(self.effort)
        if self.target is not None:
            d["target"] = list(self.target)
        return d

    @classmethod
    def _from_reader(cls, r: _Reader) -> "RollerState":
        names = _joint_names(r, "names", exact=True)
        n = len(names)
        return cls(
            stamp_s=r.number("stamp_s", 0.0),
            names=names,
            position=r.vector("position", n),
            velocity=r.vector("velocity", n),
            effort=r.vector("effort", n, default=None),
            target=r.vector("target", n, default=None),
        )

    def as_array(self) -> np.ndarray:
        return np.asarray(self.position, dtype=float)


@dataclass(frozen=True)
class JointCommand(Message):
    """Position targets for a subset of joints; decode rejects targets outside the joint limits."""

    KIND: ClassVar[str] = "JointCommand"
    stamp_s: float
    names: tuple[str, ...]
    position: tuple[float, ...]
    velocity: tuple[float, ...] | None = None

    def _fields_to_wire(self) -> dict:
        d = {"stamp_s": self.stamp_s, "names": list(self.names), "position": list(self.position)}
        if self.velocity is not None:
            d["velocity"] = list(self.velocity)
        return d

    @classmethod
    def _from_reader(cls, r: _Reader) -> "JointCommand":
        names = _joint_names(r, "names", exact=False)
        pos = r.vector("position", len(names))
        for name, p in zip(names, pos):
            spec = hand.joint(name)
            if not spec.contains(p):
                raise MessageError(
                    f"JointCommand.position[{name}]: {p} {spec.unit} outside the joint limits [{spec.lower}, {spec.upper}]",
                    "out_of_range",
                )
        return cls(stamp_s=r.number("stamp_s", 0.0), names=names, position=pos, velocity=r.vector("velocity", len(names), default=None))

    @staticmethod
    def full(stamp_s: float, position) -> "JointCommand":
        return JointCommand(stamp_s, hand.JOINT_NAMES, tuple(float(x) for x in position))


@dataclass(frozen=True)
class ObjectPose(Message):
    KIND: ClassVar[str] = "ObjectPose"
    stamp_s: float
    pose: Pose
    source: str = "unknown"

    def _fields_to_wire(self) -> dict:
        return {"stamp_s": self.stamp_s, "pose": self.pose.to_dict(), "source": self.source}

    @classmethod
    def _from_reader(cls, r: _Reader) -> "ObjectPose":
        return cls(stamp_s=r.number("stamp_s", 0.0), pose=r.pose("pose"), source=r.string("source", default="unknown"))


@dataclass(frozen=True)
class PlanRequest(Message):
    """``object`` (a known name) or ``points`` (object-frame cloud, metres), exactly one."""

    KIND: ClassVar[str] = "PlanRequest"
    start: Pose
    goal: Pose
    object: str | None = None
    points: np.ndarray | None = field(default=None, compare=False)
    seed: int = 0
    max_iterations: int = 500
    timeout_s: float = 5.0

    def _fields_to_wire(self) -> dict:
        d: dict = {"start": self.start.to_dict(), "goal": self.goal.to_dict(), "seed": self.seed,
                   "max_iterations": self.max_iterations, "timeout_s": self.timeout_s}
        if self.object is not None:
            d["object"] = self.object
        if self.points is not None:
            d["points"] = np.asarray(self.points, dtype=float).tolist()
        return d

    @classmethod
    def _from_reader(cls, r: _Reader) -> "PlanRequest":
        has_obj, has_pts = r.has("object"), r.has("points")
        if has_obj == has_pts:
            raise MessageError("PlanRequest: give exactly one of 'object' (a known name) or 'points'", "missing_field")
        return cls(
            start=r.pose("start"),
            goal=r.pose("goal"),
            object=r.string("object", choices=OBJECT_NAMES) if has_obj else None,
            points=points_from_wire(r.raw("points"), "PlanRequest.points") if has_pts else None,
            seed=r.integer("seed", 0, 2**63 - 1, default=0),
            max_iterations=r.integer("max_iterations", 1, PLAN_MAX_ITERATIONS_MAX, default=500),
            timeout_s=r.number("timeout_s", 1e-3, TIMEOUT_MAX_S, default=5.0),
        )


@dataclass(frozen=True)
class PlanReply(Message):
    KIND: ClassVar[str] = "PlanReply"
    found: bool
    waypoints: tuple[Pose, ...]
    scores: tuple[float, ...]
    iterations: int
    nodes: int
    planning_time_s: float

    def _fields_to_wire(self) -> dict:
        return {"found": self.found, "waypoints": [p.to_dict() for p in self.waypoints], "scores": list(self.scores),
                "iterations": self.iterations, "nodes": self.nodes, "planning_time_s": self.planning_time_s}

    @classmethod
    def _from_reader(cls, r: _Reader) -> "PlanReply":
        wps = r.pose_list("waypoints")
        scores = r.vector("scores", max(len(wps) - 1, 0))
        return cls(found=r.boolean("found"), waypoints=wps, scores=scores, iterations=r.integer("iterations", 0, 2**31),
                   nodes=r.integer("nodes", 0, 2**31), planning_time_s=r.number("planning_time_s", 0.0))


@dataclass(frozen=True)
class ManipulateRequest(Message):
    KIND: ClassVar[str] = "ManipulateRequest"
    object: str
    goal: Pose
    use_planner: bool = True
    timeout_s: float = 60.0

    def _fields_to_wire(self) -> dict:
        return {"object": self.object, "goal": self.goal.to_dict(), "use_planner": self.use_planner, "timeout_s": self.timeout_s}

    @classmethod
    def _from_reader(cls, r: _Reader) -> "ManipulateRequest":
        return cls(object=r.string("object", choices=OBJECT_NAMES), goal=r.pose("goal"),
                   use_planner=r.boolean("use_planner", default=True), timeout_s=r.number("timeout_s", 1e-3, TIMEOUT_MAX_S, default=60.0))


@dataclass(frozen=True)
class ManipulateReply(Message):
    KIND: ClassVar[str] = "ManipulateReply"
    success: bool
    reason: str
    final: Pose
    pos_error_m: float
    orientation_error: float
    steps: int
    waypoints: tuple[Pose, ...] = ()

    def _fields_to_wire(self) -> dict:
        return {"success": self.success, "reason": self.reason, "final": self.final.to_dict(), "pos_error_m": self.pos_error_m,
                "orientation_error": self.orientation_error, "steps": self.steps, "waypoints": [p.to_dict() for p in self.waypoints]}

    @classmethod
    def _from_reader(cls, r: _Reader) -> "ManipulateReply":
        return cls(success=r.boolean("success"), reason=r.string("reason"), final=r.pose("final"),
                   pos_error_m=r.number("pos_error_m", 0.0), orientation_error=r.number("orientation_error", 0.0, 1.0 + 1e-9),
                   steps=r.integer("steps", 0, 2**31), waypoints=r.pose_list("waypoints") if r.has("waypoints") else ())


@dataclass(frozen=True)
class ResetRequest(Message):
    KIND: ClassVar[str] = "ResetRequest"
    object: str
    pose: Pose
    seed: int = 0

    def _fields_to_wire(self) -> dict:
        return {"object": self.object, "pose": self.pose.to_dict(), "seed": self.seed}

    @classmethod
    def _from_reader(cls, r: _Reader) -> "ResetRequest":
        return cls(object=r.string("object", choices=OBJECT_NAMES), pose=r.pose("pose"), seed=r.integer("seed", 0, 2**63 - 1, default=0))


@dataclass(frozen=True)
class ResetReply(Message):
    KIND: ClassVar[str] = "ResetReply"
    ok: bool
    pose: Pose

    def _fields_to_wire(self) -> dict:
        return {"ok": self.ok, "pose": self.pose.to_dict()}

    @classmethod
    def _from_reader(cls, r: _Reader) -> "ResetReply":
        return cls(ok=r.boolean("ok"), pose=r.pose("pose"))


@dataclass(frozen=True)
class ErrorReply(Message):
    """Payload of every ``reply_err``: ``{"error": code, "detail": text}``."""

    KIND: ClassVar[str] = "ErrorReply"
    error: str
    detail: str

    def _fields_to_wire(self) -> dict:
        return {"error": self.error, "detail": self.detail}

    @classmethod
    def _from_reader(cls, r: _Reader) -> "ErrorReply":
        return cls(error=r.string("error"), detail=r.string("detail", default=""))

    @staticmethod
    def of(exc: MessageError) -> "ErrorReply":
        return ErrorReply(exc.code, exc.detail)


# ------------------------------------------------------------------ project events
@dataclass(frozen=True)
class ProgressEvent(Message):
    """Controller progress: one per waypoint reached or passed, and one at termination."""

    KIND: ClassVar[str] = "ProgressEvent"
    stamp_s: float
    phase: str
    """"start", "waypoint" (reached), "passed" (not reached, given up on the way to the goal;
    ``detail`` says why), "done"."""
    waypoint_index: int
    waypoint_count: int
    pos_error_m: float
    orientation_error: float
    steps: int
    detail: str = ""

    def _fields_to_wire(self) -> dict:
        return {"stamp_s": self.stamp_s, "phase": self.phase, "waypoint_index": self.waypoint_index, "waypoint_count": self.waypoint_count,
                "pos_error_m": self.pos_error_m, "orientation_error": self.orientation_error, "steps": self.steps, "detail": self.detail}

    @classmethod
    def _from_reader(cls, r: _Reader) -> "ProgressEvent":
        return cls(stamp_s=r.number("stamp_s", 0.0), phase=r.string("phase"), waypoint_index=r.integer("waypoint_index", 0, 2**31),
                   waypoint_count=r.integer("waypoint_count", 0, 2**31), pos_error_m=r.number("pos_error_m", 0.0),
                   orientation_error=r.number("orientation_error", 0.0), steps=r.integer("steps", 0, 2**31),
                   detail=r.string("detail", default=""))


@dataclass(frozen=True)
class PlanEvent(Message):
    """Planner telemetry: the path and the tree (node poses and each node's parent index)."""

    KIND: ClassVar[str] = "PlanEvent"
    stamp_s: float
    found: bool
    waypoints: tuple[Pose, ...]
    tree_pos_m: tuple[tuple[float, float, float], ...]
    tree_parent: tuple[int, ...]

    def _fields_to_wire(self) -> dict:
        return {"stamp_s": self.stamp_s, "found": self.found, "waypoints": [p.to_dict() for p in self.waypoints],
                "tree_pos_m": [list(p) for p in self.tree_pos_m], "tree_parent": list(self.tree_parent)}

    @classmethod
    def _from_reader(cls, r: _Reader) -> "PlanEvent":
        raw = r.raw("tree_pos_m")
        if not isinstance(raw, (list, tuple)):
            raise MessageError("PlanEvent.tree_pos_m: expected a list of [x, y, z]")
        pos = tuple(_vector(p, f"PlanEvent.tree_pos_m[{i}]", 3) for i, p in enumerate(raw))
        parents_raw = r.vector("tree_parent", len(pos))
        return cls(stamp_s=r.number("stamp_s", 0.0), found=r.boolean("found"), waypoints=r.pose_list("waypoints"),
                   tree_pos_m=pos, tree_parent=tuple(int(p) for p in parents_raw))


@dataclass(frozen=True)
class LogEvent(Message):
    KIND: ClassVar[str] = "LogEvent"
    stamp_s: float
    level: str
    text: str

    def _fields_to_wire(self) -> dict:
        return {"stamp_s": self.stamp_s, "level": self.level, "text": self.text}

    @classmethod
    def _from_reader(cls, r: _Reader) -> "LogEvent":
        return cls(stamp_s=r.number("stamp_s", 0.0), level=r.string("level", choices=("debug", "info", "warning", "error")), text=r.string("text"))


ALL_MESSAGES: tuple[type[Message], ...] = (
    RollerState, JointCommand, ObjectPose, PlanRequest, PlanReply, ManipulateRequest, ManipulateReply,
    ResetRequest, ResetReply, ErrorReply, ProgressEvent, PlanEvent, LogEvent,
)
