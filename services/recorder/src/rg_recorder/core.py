"""Pure mapping from Zenoh samples of ``rg/<hand>/**`` to Rerun log operations.

No Zenoh, no I/O, no wall clock: every time comes in as an argument. The imperative shell
(:mod:`rg_recorder.writer`) turns the operations into calls on a ``RecordingStream``.

Mapping (entity path = ``"/" + key``, each key chunk escaped for Rerun):

* ``RollerState``  -> ``/<key>/position``, ``/<key>/velocity`` (and ``/<key>/effort``): one
  ``Scalars`` row of 12 values per message, i.e. one scalar series per joint, named by a
  static ``SeriesLines(names=JOINT_NAMES)``. (One entity per field instead of one per joint:
  12x fewer log calls, ~15x faster and ~11x smaller files; see the README.)
* ``JointCommand`` -> ``/<key>/position`` (and ``velocity``): 12 values in spec order, NaN
  for the joints a command does not name.
* ``ObjectPose``   -> ``Transform3D`` at ``/<key>`` (quaternion converted to Rerun's xyzw by
  :func:`rg_common.geometry.wxyz_to_xyzw`) with static axes, series ``/<key>/pos_m`` (x, y,
  z), and a ``Boxes3D`` of the object's size at ``/<key>/box`` (logged when the size changes).
* ``ProgressEvent`` -> ``TextLog`` at ``/<key>`` plus scalars ``pos_error_m``,
  ``orientation_error``, ``waypoint_index`` below it.
* ``LogEvent``     -> ``TextLog`` with the event's level at ``/<key>``.
* ``PlanEvent``    -> ``Points3D`` of the tree nodes (``/<key>/tree/nodes``), ``LineStrips3D``
  of the tree edges (``/<key>/tree/edges``) and of the path (``/<key>/path``), the waypoints
  as points (``/<key>/waypoints``) and a ``TextLog`` summary at ``/<key>``.
* ``CameraImage``  -> ``EncodedImage`` (the JPEG as sent) at ``/<key>``; ``TagDetections``
  (``state/camera/image/tags``, below the image's entity, so the viewer overlays them) ->
  ``LineStrips2D`` of the tag outlines labelled by id (green: used by the pose, red: not);
  ``ImuSample`` -> series ``/<key>/gyro_rad_s``; an ``ObjectPose``'s ``quality`` -> scalars
  ``/<key>/quality/...`` (the fused pose and the sim's true pose are both transforms).
* unknown keys, undecodable payloads, deletes, liveliness -> ``TextLog`` at ``/<key>``,
  counted by :class:`Mapper`. Nothing is dropped silently.

Timelines: ``stamp`` (the message's ``stamp_s``; arrival time for payloads without one) and
``arrival`` (receive time on the recorder's clock).
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field
from enum import Enum
from typing import Any

import numpy as np
import rerun as rr
from rg_common import codec, keys
from rg_common.errors import MessageError
from rg_common.geometry import wxyz_to_xyzw
from rg_common.hand import JOINT_INDEX, JOINT_NAMES
from rg_common.messages import (
    CameraImage,
    ImuSample,
    JointCommand,
    LogEvent,
    Message,
    ObjectPose,
    PlanEvent,
    ProgressEvent,
    RollerState,
    TagDetections,
)
from rg_common.objects import OBJECTS

STAMP_TIMELINE = "stamp"
ARRIVAL_TIMELINE = "arrival"

DEFAULT_OBJECT = "cube"
DEFAULT_BOX_SIZE_M: tuple[float, float, float] = OBJECTS[DEFAULT_OBJECT].size_m
"""Box drawn for a pose whose object is not known (the cube's 68 mm)."""
POSE_AXIS_LENGTH_M = 0.03
"""Length of the axes drawn at every object pose."""
TREE_NODE_RADIUS_M = 0.0004
WAYPOINT_RADIUS_M = 0.001
PREVIEW_BYTES = 48
"""Bytes shown (hex) of a payload that is not MessagePack/JSON."""
PREVIEW_CHARS = 240
"""Characters shown of the repr of an unknown but parseable payload."""

LEVELS = {"debug": "DEBUG", "info": "INFO", "warning": "WARN", "error": "ERROR"}
"""LogEvent level -> Rerun TextLog level."""
LEVEL_INFO, LEVEL_WARN, LEVEL_ERROR = "INFO", "WARN", "ERROR"

POSITION, VELOCITY, EFFORT = "position", "velocity", "effort"
POS_M = "pos_m"
AXES = ("x", "y", "z")
BOX = "box"
TAG_USED_RGB = (40, 220, 60)
TAG_OTHER_RGB = (230, 60, 40)


class Status(str, Enum):
    OK = "ok"
    UNKNOWN_KEY = "unknown_key"
    INVALID = "invalid"
    DELETE = "delete"
    LIVELINESS = "liveliness"
    NOTE = "note"


@dataclass(frozen=True)
class LogOp:
    """One ``rec.log(path, *archetypes, static=static)``."""

    path: str
    archetypes: tuple[Any, ...]
    static: bool = False


Op = LogOp


@dataclass(frozen=True)
class Mapped:
    """Everything logged for one received sample, with its two timeline values."""

    key: str
    stamp_s: float
    arrival_s: float
    ops: tuple[Op, ...]
    status: Status = Status.OK
    detail: str = ""


# ------------------------------------------------------------------ helpers
def entity_path(key: str, *children: str) -> str:
    """``rg/rg3/state/rollers`` -> ``/rg/rg3/state/rollers`` (chunks escaped for Rerun)."""
    parts = [p for p in key.split("/") if p] + [c for c in children if c]
    return "/" + "/".join(rr.escape_entity_path_part(p) for p in parts)


def _series(key: str, field_name: str, names, values) -> list[Op]:
    """One row of len(values) scalars at ``/<key>/<field>`` and the series' names (static)."""
    path = entity_path(key, field_name)
    return [LogOp(path, (rr.Scalars(np.asarray(values, dtype=np.float64)),)),
            LogOp(path, (rr.SeriesLines(names=list(names)),), static=True)]


def _scalar(key: str, field_name: str, value: float) -> LogOp:
    return LogOp(entity_path(key, field_name), (rr.Scalars(float(value)),))


def _full_vector(names, values) -> np.ndarray:
    """Values of named joints spread over the 12 joints in spec order, NaN elsewhere."""
    out = np.full(len(JOINT_NAMES), np.nan)
    for n, v in zip(names, values):
        out[JOINT_INDEX[n]] = v
    return out


def _text(path: str, text: str, level: str) -> LogOp:
    return LogOp(path, (rr.TextLog(text, level=level),))


def preview(payload: bytes) -> str:
    """A short, printable description of a payload: a repr if it parses, else hex."""
    try:
        obj = codec.loads(payload)
    except MessageError:
        head = payload[:PREVIEW_BYTES].hex(" ")
        more = " ..." if len(payload) > PREVIEW_BYTES else ""
        return f"{len(payload)} bytes: {head}{more}"
    text = repr(obj)
    if len(text) > PREVIEW_CHARS:
        text = text[:PREVIEW_CHARS] + " ..."
    return f"{len(payload)} bytes: {text}"


def object_size_m(raw: Any, msg: ObjectPose, default_object: str | None = None) -> tuple[float, float, float]:
    """Size of the posed object: a known name in the map's ``object`` field or in ``source``,
    else ``default_object``, else the cube."""
    candidates = []
    if isinstance(raw, dict) and isinstance(raw.get("object"), str):
        candidates.append(raw["object"])
    candidates.append(msg.source)
    candidates.extend(msg.source.replace(":", "/").split("/"))
    if default_object:
        candidates.append(default_object)
    for name in candidates:
        if name in OBJECTS:
            return OBJECTS[name].size_m
    return DEFAULT_BOX_SIZE_M


# ------------------------------------------------------------------ per message type
def _roller_state(key: str, msg: RollerState) -> list[Op]:
    ops: list[Op] = _series(key, POSITION, msg.names, msg.position)
    ops += _series(key, VELOCITY, msg.names, msg.velocity)
    if msg.effort is not None:
        ops += _series(key, EFFORT, msg.names, msg.effort)
    return ops


def _joint_command(key: str, msg: JointCommand) -> list[Op]:
    ops: list[Op] = _series(key, POSITION, JOINT_NAMES, _full_vector(msg.names, msg.position))
    if msg.velocity is not None:
        ops += _series(key, VELOCITY, JOINT_NAMES, _full_vector(msg.names, msg.velocity))
    return ops


def _object_pose(key: str, msg: ObjectPose, box_size_m: tuple[float, float, float] | None) -> list[Op]:
    path = entity_path(key)
    q_xyzw = wxyz_to_xyzw(msg.pose.quat_wxyz)
    ops: list[Op] = [
        LogOp(path, (rr.Transform3D(translation=list(msg.pose.pos_m), quaternion=rr.Quaternion(xyzw=q_xyzw)),)),
    ]
    ops.append(LogOp(path, (rr.TransformAxes3D(POSE_AXIS_LENGTH_M),), static=True))
    ops += _series(key, POS_M, AXES, msg.pose.pos_m)
    if msg.quality is not None:
        q = msg.quality
        ops += [LogOp(entity_path(key, "quality", name), (rr.Scalars(float(v)),))
                for name, v in (("pos_sigma_m", q.pos_sigma_m), ("rot_sigma_rad", q.rot_sigma_rad), ("stale", q.stale),
                                ("tag_age_s", q.tag_age_s))]
    if box_size_m is not None:
        half = [0.5 * s for s in box_size_m]
        ops.append(LogOp(entity_path(key, BOX), (rr.Boxes3D(half_sizes=[half], centers=[[0.0, 0.0, 0.0]]),)))
    return ops


def _progress(key: str, msg: ProgressEvent) -> list[Op]:
    path = entity_path(key)
    text = (f"{msg.phase}: waypoint {msg.waypoint_index}/{msg.waypoint_count}, pos_error {msg.pos_error_m:.4g} m, "
            f"orientation_error {msg.orientation_error:.4g}, steps {msg.steps}")
    if msg.detail:
        text += f" ({msg.detail})"
    return [
        _text(path, text, LEVEL_INFO),
        _scalar(key, "pos_error_m", msg.pos_error_m),
        _scalar(key, "orientation_error", msg.orientation_error),
        _scalar(key, "waypoint_index", msg.waypoint_index),
    ]


def _log_event(key: str, msg: LogEvent) -> list[Op]:
    return [_text(entity_path(key), msg.text, LEVELS.get(msg.level, LEVEL_INFO))]


def _plan_event(key: str, msg: PlanEvent) -> list[Op]:
    nodes = np.asarray(msg.tree_pos_m, dtype=float).reshape(-1, 3)
    n = len(nodes)
    edges = [[nodes[p], nodes[i]] for i, p in enumerate(msg.tree_parent) if 0 <= p < n and p != i]
    path_pts = np.asarray([w.pos_m for w in msg.waypoints], dtype=float).reshape(-1, 3)
    ops: list[Op] = [
        _text(entity_path(key), f"plan {'found' if msg.found else 'not found'}: {n} tree nodes, {len(path_pts)} waypoints",
              LEVEL_INFO if msg.found else LEVEL_WARN),
        LogOp(entity_path(key, "tree", "nodes"), (rr.Points3D(nodes, radii=TREE_NODE_RADIUS_M),)),
        LogOp(entity_path(key, "tree", "edges"), (rr.LineStrips3D(np.asarray(edges, dtype=float).reshape(-1, 2, 3)),)),
        LogOp(entity_path(key, "waypoints"), (rr.Points3D(path_pts, radii=WAYPOINT_RADIUS_M),)),
        LogOp(entity_path(key, "path"), (rr.LineStrips3D([path_pts] if len(path_pts) >= 2 else []),)),
    ]
    return ops


def _camera_image(key: str, msg: CameraImage) -> list[Op]:
    media = "image/jpeg" if msg.encoding == "jpeg" else "image/png"
    return [LogOp(entity_path(key), (rr.EncodedImage(contents=msg.data, media_type=media),))]


def _tag_detections(key: str, msg: TagDetections) -> list[Op]:
    quads = [np.asarray(c, dtype=float).reshape(4, 2)[[0, 1, 2, 3, 0]] for c in msg.corners_px]
    used = set(msg.used)
    colors = [TAG_USED_RGB if i in used else TAG_OTHER_RGB for i in msg.ids]
    return [LogOp(entity_path(key), (rr.LineStrips2D(quads, labels=[str(i) for i in msg.ids], colors=colors),)),
            _scalar(key, "rms_px", msg.rms_px), _scalar(key, "count", len(msg.used))]


def _imu_sample(key: str, msg: ImuSample) -> list[Op]:
    return _series(key, "gyro_rad_s", AXES, msg.gyro_rad_s)


def message_ops(key: str, msg: Message, box_size_m: tuple[float, float, float] | None = DEFAULT_BOX_SIZE_M) -> list[Op]:
    """The Rerun operations for one decoded message on ``key`` (stateless).

    ``box_size_m`` applies to :class:`ObjectPose` only: the box to draw, or None for none.
    """
    if isinstance(msg, RollerState):
        return _roller_state(key, msg)
    if isinstance(msg, JointCommand):
        return _joint_command(key, msg)
    if isinstance(msg, ObjectPose):
        return _object_pose(key, msg, box_size_m)
    if isinstance(msg, ProgressEvent):
        return _progress(key, msg)
    if isinstance(msg, LogEvent):
        return _log_event(key, msg)
    if isinstance(msg, PlanEvent):
        return _plan_event(key, msg)
    if isinstance(msg, CameraImage):
        return _camera_image(key, msg)
    if isinstance(msg, TagDetections):
        return _tag_detections(key, msg)
    if isinstance(msg, ImuSample):
        return _imu_sample(key, msg)
    return [_text(entity_path(key), f"{type(msg).__name__}: {msg!r}"[:PREVIEW_CHARS], LEVEL_INFO)]


def _stamp(msg: Message, arrival_s: float) -> float:
    s = getattr(msg, "stamp_s", None)
    return float(s) if isinstance(s, (int, float)) and math.isfinite(s) else arrival_s


# ------------------------------------------------------------------ stateful mapper
@dataclass
class Mapper:
    """Decodes samples of one hand and maps them to :class:`Mapped` records.

    Its only state: the box size last drawn per pose key (a box is logged when it changes),
    the static parts already logged (series names, axes: once per entity), and counters per
    :class:`Status`.
    """

    hand: str = keys.DEFAULT_HAND
    default_object: str | None = None
    counts: Counter = field(default_factory=Counter)
    _box_sizes: dict[str, tuple[float, float, float]] = field(default_factory=dict)
    _statics: set[tuple[str, str]] = field(default_factory=set)

    def _done(self, m: Mapped) -> Mapped:
        self.counts[m.status] += 1
        return m

    def map_sample(self, key: str, payload: bytes, arrival_s: float, delete: bool = False) -> Mapped:
        path = entity_path(key)
        if delete:
            return self._done(Mapped(key, arrival_s, arrival_s, (_text(path, "deleted", LEVEL_INFO),), Status.DELETE))
        cls = codec.stream_type_for(key, self.hand)
        if cls is None:
            text = f"unknown key {key}: {preview(payload)}"
            return self._done(Mapped(key, arrival_s, arrival_s, (_text(path, text, LEVEL_WARN),), Status.UNKNOWN_KEY, text))
        try:
            raw = codec.loads(payload)
            try:
                msg = cls.from_wire(raw)
            except MessageError:
                raise
            except Exception as e:  # a validator bug is still just an invalid payload here
                raise MessageError(f"{cls.KIND}: {type(e).__name__}: {e}") from None
        except MessageError as e:
            text = f"invalid {cls.KIND} on {key}: {e} [{preview(payload)}]"
            return self._done(Mapped(key, arrival_s, arrival_s, (_text(path, text, LEVEL_ERROR),), Status.INVALID, text))
        return self._done(Mapped(key, _stamp(msg, arrival_s), arrival_s, tuple(self.message_ops(key, msg, raw))))

    def message_ops(self, key: str, msg: Message, raw: Any = None) -> list[Op]:
        """:func:`message_ops` with static parts only the first time and boxes on change."""
        if isinstance(msg, ObjectPose):
            size = object_size_m(raw, msg, self.default_object)
            changed = self._box_sizes.get(key) != size
            self._box_sizes[key] = size
            ops = message_ops(key, msg, size if changed else None)
        else:
            ops = message_ops(key, msg)
        out = []
        for op in ops:
            if op.static:
                sig = (op.path, ",".join(type(a).__name__ for a in op.archetypes))
                if sig in self._statics:
                    continue
                self._statics.add(sig)
            out.append(op)
        return out

    def map_liveliness(self, key: str, alive: bool, arrival_s: float) -> Mapped:
        service = keys.service_of_alive_key(key)
        text = f"{service} {'appeared' if alive else 'vanished'} ({key})"
        op = _text(entity_path(key), text, LEVEL_INFO if alive else LEVEL_WARN)
        return self._done(Mapped(key, arrival_s, arrival_s, (op,), Status.LIVELINESS, text))

    def note(self, level: str, text: str, at_s: float, service: str = "recorder") -> Mapped:
        """The recorder's own status line, logged where a LogEvent of it would go."""
        key = keys.event_log(service, self.hand)
        return self._done(Mapped(key, at_s, at_s, (_text(entity_path(key), text, LEVELS.get(level, LEVEL_INFO)),), Status.NOTE, text))

    def summary(self) -> str:
        parts = [f"{self.counts[s]} {s.value}" for s in Status if self.counts[s]]
        return ", ".join(parts) if parts else "nothing"
