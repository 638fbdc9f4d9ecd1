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
* ``RollerState`` on ``state/rollers`` also poses the hand in 3-D (``/scene/hand``, see
  :mod:`rg_recorder.scene`), at most every ``scene.HAND_PERIOD_S`` of stamp time.
* ``ObjectPose``   -> ``Transform3D`` at ``/<key>`` (quaternion converted to Rerun's xyzw by
  :func:`rg_common.geometry.wxyz_to_xyzw`) with static axes, series ``/<key>/pos_m`` (x, y,
  z), and the object's shape as a ``Mesh3D`` at ``/<key>/shape`` (logged when the object
  changes; tracked and true poses in different colours).
* ``ProgressEvent`` -> ``TextLog`` at ``/<key>`` plus scalars ``pos_error_m``,
  ``orientation_error``, ``waypoint_index`` below it, and a ghost of the object at the goal
  being driven to (``/<key>/goal``) when the event carries it.
* ``LogEvent``     -> ``TextLog`` with the event's level at ``/<key>``.
* ``PlanEvent``    -> ``Points3D`` of the tree nodes (``/<key>/tree/nodes``), ``LineStrips3D``
  of the tree edges (``/<key>/tree/edges``) and of the path (``/<key>/path``), the waypoints
  as points (``/<key>/waypoints``) and as oriented ghosts of the object
  (``/<key>/ghosts/<i>``), and a ``TextLog`` summary at ``/<key>``.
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

from . import scene
from .ops import LogOp

STAMP_TIMELINE = "stamp"
ARRIVAL_TIMELINE = "arrival"

DEFAULT_OBJECT = "cube"
"""Shape drawn for a pose whose object is not known."""
POSE_AXIS_LENGTH_M = 0.03
"""Length of the axes drawn at every object pose."""
TREE_NODE_RADIUS_M = 0.0004
WAYPOINT_RADIUS_M = 0.0025
PATH_RADIUS_M = 0.001
PATH_COLOR = (60, 200, 90, 255)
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
SHAPE = "shape"
TAG_USED_RGB = (40, 220, 60)
TAG_OTHER_RGB = (230, 60, 40)


class Status(str, Enum):
    OK = "ok"
    UNKNOWN_KEY = "unknown_key"
    INVALID = "invalid"
    DELETE = "delete"
    LIVELINESS = "liveliness"
    NOTE = "note"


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


def object_name(raw: Any, msg: ObjectPose, fallback: str | None = None) -> str:
    """The posed object: the pose's ``object`` field, a known name in ``source``, else
    ``fallback`` (the last object seen, or the recorder's default), else the cube."""
    candidates = [getattr(msg, "object", None)]
    if isinstance(raw, dict):
        candidates.append(raw.get("object"))
    candidates.append(msg.source)
    candidates.extend(msg.source.replace(":", "/").split("/"))
    candidates.append(fallback)
    return scene.known_object(*candidates) or DEFAULT_OBJECT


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


def _object_pose(key: str, msg: ObjectPose, shape: str | None, color=scene.COLORS["tracked"]) -> list[Op]:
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
    if shape is not None:
        ops.append(scene.shape_op(entity_path(key, SHAPE), shape, color))
    return ops


def _progress(key: str, msg: ProgressEvent, shape: str = DEFAULT_OBJECT) -> list[Op]:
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
    ] + (scene.ghost_ops(entity_path(key, "goal"), [msg.goal], shape, scene.COLORS["goal"]) if msg.goal is not None else [])


def _log_event(key: str, msg: LogEvent) -> list[Op]:
    return [_text(entity_path(key), msg.text, LEVELS.get(msg.level, LEVEL_INFO))]


def _plan_event(key: str, msg: PlanEvent, shape: str = DEFAULT_OBJECT) -> list[Op]:
    nodes = np.asarray(msg.tree_pos_m, dtype=float).reshape(-1, 3)
    n = len(nodes)
    edges = [[nodes[p], nodes[i]] for i, p in enumerate(msg.tree_parent) if 0 <= p < n and p != i]
    path_pts = np.asarray([w.pos_m for w in msg.waypoints], dtype=float).reshape(-1, 3)
    ops: list[Op] = [
        _text(entity_path(key), f"plan {'found' if msg.found else 'not found'}: {n} tree nodes, {len(path_pts)} waypoints",
              LEVEL_INFO if msg.found else LEVEL_WARN),
        LogOp(entity_path(key, "tree", "nodes"), (rr.Points3D(nodes, radii=TREE_NODE_RADIUS_M),)),
        LogOp(entity_path(key, "tree", "edges"), (rr.LineStrips3D(np.asarray(edges, dtype=float).reshape(-1, 2, 3)),)),
        LogOp(entity_path(key, "waypoints"), (rr.Points3D(path_pts, radii=WAYPOINT_RADIUS_M, colors=[PATH_COLOR]),)),
        LogOp(entity_path(key, "path"), (rr.LineStrips3D([path_pts] if len(path_pts) >= 2 else [], radii=PATH_RADIUS_M,
                                                         colors=[PATH_COLOR]),)),
    ]
    ops += scene.ghost_ops(entity_path(key, "ghosts"), msg.waypoints, shape, scene.COLORS["ghost"])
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


def message_ops(key: str, msg: Message, shape: str | None = DEFAULT_OBJECT, color=scene.COLORS["tracked"]) -> list[Op]:
    """The Rerun operations for one decoded message on ``key`` (stateless).

    ``shape``: the object drawn with an :class:`ObjectPose` (None: none), at the ghosts of a
    :class:`PlanEvent` and at a :class:`ProgressEvent`'s goal.
    """
    if isinstance(msg, RollerState):
        return _roller_state(key, msg)
    if isinstance(msg, JointCommand):
        return _joint_command(key, msg)
    if isinstance(msg, ObjectPose):
        return _object_pose(key, msg, shape, color)
    if isinstance(msg, ProgressEvent):
        return _progress(key, msg, shape or DEFAULT_OBJECT)
    if isinstance(msg, LogEvent):
        return _log_event(key, msg)
    if isinstance(msg, PlanEvent):
        return _plan_event(key, msg, shape or DEFAULT_OBJECT)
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

    Its only state: the object last drawn per pose key (a shape is logged when it changes),
    the last object seen on any stream (for ghosts), the stamp of the last hand drawing, the
    static parts already logged (series names, axes: once per entity), and counters per
    :class:`Status`.
    """

    hand: str = keys.DEFAULT_HAND
    default_object: str | None = None
    counts: Counter = field(default_factory=Counter)
    _shapes: dict[str, str] = field(default_factory=dict)
    _object: str | None = None
    _hand_stamp_s: float = -math.inf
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
        """:func:`message_ops` with static parts only the first time, shapes on change, the hand
        at most every ``scene.HAND_PERIOD_S``."""
        current = self._object or self.default_object or DEFAULT_OBJECT
        if isinstance(msg, ObjectPose):
            name = object_name(raw, msg, self._object or self.default_object)
            changed = self._shapes.get(key) != name
            self._shapes[key] = name
            if getattr(msg, "object", None) or (isinstance(raw, dict) and raw.get("object")):
                self._object = name
            ops = message_ops(key, msg, name if changed else None, scene.pose_color(self.hand, key))
        else:
            ops = message_ops(key, msg, current)
        if isinstance(msg, RollerState) and key == keys.state_rollers(self.hand):
            if msg.stamp_s - self._hand_stamp_s >= scene.HAND_PERIOD_S or msg.stamp_s < self._hand_stamp_s:
                self._hand_stamp_s = msg.stamp_s
                ops += scene.hand_ops(self.hand, msg.position)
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
