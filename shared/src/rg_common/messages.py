"""Typed messages of the contract (DESIGN.md section 3) and the project's event payloads.

Every message is a frozen :class:`msgspec.Struct` (see :mod:`rg_common.wire`): ``to_wire()``
gives the plain map of str keys, ``from_wire(map)`` validates types, shapes, finiteness,
quaternion norms and ranges and raises :class:`~rg_common.errors.MessageError` with a message
naming the offending field. Encoding to and decoding from bytes is :mod:`rg_common.codec`'s job.

Each map carries ``"schema": SCHEMA_VERSION``; a map without it is accepted (plain clients),
a map with another version is rejected.
"""

from __future__ import annotations

from itertools import chain
from typing import Annotated, ClassVar

import msgspec
import numpy as np

from . import hand
from .errors import MessageError
from .geometry import Pose
from .objects import OBJECT_NAMES
from .wire import (
    DETAIL_VALUE_MAX_CHARS,
    POSE_ABS_MAX_M,
    SCHEMA_FIELD,
    SCHEMA_VERSION,
    Message,
    OneOf,
    Range,
    check_length,
    check_number,
    check_vector,
    pose_from_wire,
    short,
)

__all__ = [
    "DETAIL_VALUE_MAX_CHARS", "POSE_ABS_MAX_M", "SCHEMA_FIELD", "SCHEMA_VERSION", "PLAN_POINTS_MIN", "PLAN_POINTS_MAX",
    "PLAN_MAX_ITERATIONS_MAX", "TIMEOUT_MAX_S", "POINT_ABS_MAX_M", "Message", "pose_from_wire",
    "RollerState", "JointCommand", "ObjectPose", "PlanRequest", "PlanReply", "ManipulateRequest", "ManipulateReply",
    "ResetRequest", "ResetReply", "ErrorReply", "ProgressEvent", "PlanEvent", "LogEvent", "StopCommand",
    "FaultRequest", "EmulatorStatus", "StatusRequest", "SwapRequest", "SwapReply", "CancelRequest", "CancelReply", "ALL_MESSAGES",
    "PoseQuality", "CameraImage", "ImuSample", "TagDetections", "IMAGE_MAX_BYTES", "IMAGE_MAX_SIDE_PX", "GYRO_MAX_RAD_S",
]

PLAN_POINTS_MIN = 64
PLAN_POINTS_MAX = 20000
PLAN_MAX_ITERATIONS_MAX = 100_000
TIMEOUT_MAX_S = 3600.0
POINT_ABS_MAX_M = 1.0
"""Object-frame point coordinates beyond a metre are not a hand-sized object."""

# field types: msgspec checks the type, rg_common.wire.validate the annotations
Vector = tuple[float, ...]
Stamp = Annotated[float, Range(0.0)]
NonNegative = Annotated[float, Range(0.0)]
Count = Annotated[int, Range(0, 2**31)]
Seed = Annotated[int, Range(0, 2**63 - 1)]
Timeout = Annotated[float, Range(1e-3, TIMEOUT_MAX_S)]
ObjectName = Annotated[str, OneOf(OBJECT_NAMES)]
Cloud = list[tuple[float, float, float]]

_LIMITS = {n: (hand.joint(n).lower, hand.joint(n).upper) for n in hand.JOINT_NAMES}


def _joint_names(kind: str, names: tuple[str, ...], exact: bool) -> None:
    if names == hand.JOINT_NAMES:  # the usual case: all 12, in spec order
        return
    where = f"{kind}.names"
    if exact:
        raise MessageError(f"{where}: expected the 12 joint names {list(hand.JOINT_NAMES)}, got {short(list(names))}", "bad_shape")
    unknown = [n for n in names if n not in hand.JOINT_INDEX]
    if unknown:
        raise MessageError(f"{where}: unknown joint names {short(unknown)}", "unknown_value")
    if len(set(names)) != len(names) or not names:
        raise MessageError(f"{where}: names must be non-empty and unique", "bad_shape")


def _per_joint(msg: Message, *fields: str) -> None:
    """Each named vector has one value per name."""
    for f in fields:
        check_length(getattr(msg, f), f"{msg.KIND}.{f}", len(msg.names))


# ------------------------------------------------------------------ contract messages
class RollerState(Message, frozen=True):
    """Joint state of the whole hand; ``names`` are always the 12 joints in spec order."""

    KIND: ClassVar[str] = "RollerState"
    WIRE_ORDER: ClassVar[tuple[str, ...]] = ("stamp_s", "names", "position", "velocity", "effort", "target")
    stamp_s: Stamp
    position: Vector
    velocity: Vector
    effort: Vector | None = None
    names: tuple[str, ...] = hand.JOINT_NAMES
    target: Vector | None = None
    """Optional: the position targets the joints are servoing to right now (e.g. a grasp's
    squeeze), so a controller can continue from them instead of from the measurement."""

    def _check(self) -> None:
        _joint_names(self.KIND, self.names, exact=True)
        _per_joint(self, "position", "velocity", "effort", "target")

    def as_array(self) -> np.ndarray:
        return np.asarray(self.position, dtype=float)


class JointCommand(Message, frozen=True):
    """Position targets for a subset of joints; decode rejects targets outside the joint limits."""

    KIND: ClassVar[str] = "JointCommand"
    stamp_s: Stamp
    names: tuple[str, ...]
    position: Vector
    velocity: Vector | None = None

    def _check(self) -> None:
        _joint_names(self.KIND, self.names, exact=False)
        _per_joint(self, "position", "velocity")
        for name, p in zip(self.names, self.position):
            lo, hi = _LIMITS[name]
            if not lo <= p <= hi:
                spec = hand.joint(name)
                raise MessageError(
                    f"JointCommand.position[{name}]: {p} {spec.unit} outside the joint limits [{spec.lower}, {spec.upper}]",
                    "out_of_range",
                )

    @staticmethod
    def full(stamp_s: float, position) -> "JointCommand":
        return JointCommand(stamp_s, hand.JOINT_NAMES, tuple(float(x) for x in position))


class PoseQuality(msgspec.Struct, frozen=True):
    """How much to trust a fused pose (``ObjectPose.quality``, optional; the tracker sets it).

    ``stale``: no tag has been seen for longer than the tracker's stated time; the orientation
    then continues from the IMU but the position is old, and the controller holds."""

    pos_sigma_m: float
    """1-sigma position uncertainty (largest axis)."""
    rot_sigma_rad: float
    """1-sigma orientation uncertainty (largest axis)."""
    stale: bool = False
    tag_age_s: float = 0.0
    """Time since the last tag measurement."""
    tags: int = 0
    """Tags used in the last measurement."""

    def check(self, where: str) -> None:
        for name in ("pos_sigma_m", "rot_sigma_rad", "tag_age_s"):
            check_number(getattr(self, name), f"{where}.{name}", 0.0)
        if not 0 <= self.tags <= 1000:
            raise MessageError(f"{where}.tags: {self.tags} outside [0, 1000]", "out_of_range")


class ObjectPose(Message, frozen=True):
    KIND: ClassVar[str] = "ObjectPose"
    stamp_s: Stamp
    pose: Pose
    source: str = "unknown"
    quality: PoseQuality | None = None
    """Optional (absent in older payloads and from sources that do not know it)."""
    object: str | None = None
    """Optional: the name of the posed object (drawn by its shape in recordings)."""

    @property
    def stale(self) -> bool:
        return self.quality is not None and self.quality.stale

    def _check(self) -> None:
        if self.quality is not None:
            self.quality.check("ObjectPose.quality")


class PlanRequest(Message, frozen=True):
    """``object`` (a known name) or ``points`` (object-frame cloud, metres), exactly one."""

    KIND: ClassVar[str] = "PlanRequest"
    WIRE_ORDER: ClassVar[tuple[str, ...]] = ("start", "goal", "seed", "max_iterations", "timeout_s", "object", "points")
    start: Pose
    goal: Pose
    object: ObjectName | None = None
    points: Cloud | None = None
    """Decoded as ``[[x, y, z], ...]`` (msgspec checks each row's type and length), then held
    as an (n, 3) float ndarray; an ndarray is also what callers pass. Not compared by ``==``."""
    seed: Seed = 0
    max_iterations: Annotated[int, Range(1, PLAN_MAX_ITERATIONS_MAX)] = 500
    timeout_s: Timeout = 5.0

    def _compared(self) -> tuple:
        return tuple(getattr(self, f) for f in self.__struct_fields__ if f != "points")

    def __eq__(self, other: object) -> bool:
        return self._compared() == other._compared() if type(other) is type(self) else NotImplemented

    def __hash__(self) -> int:
        return hash(self._compared())

    def _check(self) -> None:
        if (self.object is None) == (self.points is None):
            raise MessageError("PlanRequest: give exactly one of 'object' (a known name) or 'points'", "missing_field")
        if self.points is not None:
            rows = self.points
            arr = np.fromiter(chain.from_iterable(rows), float, 3 * len(rows)).reshape(-1, 3) if isinstance(rows, list) else np.asarray(rows, dtype=float)
            _check_points(arr, "PlanRequest.points")
            msgspec.structs.force_setattr(self, "points", arr)  # a freshly decoded message


def _check_points(arr: np.ndarray, where: str) -> None:
    if arr.ndim == 0:
        raise MessageError(f"{where}: expected a list of [x, y, z] points")
    n = len(arr)
    if not PLAN_POINTS_MIN <= n <= PLAN_POINTS_MAX:
        raise MessageError(f"{where}: {n} points, expected {PLAN_POINTS_MIN}..{PLAN_POINTS_MAX}", "bad_shape")
    if arr.shape != (n, 3):
        raise MessageError(f"{where}: expected shape ({n}, 3), got {arr.shape}", "bad_shape")
    if not np.all(np.isfinite(arr)):
        raise MessageError(f"{where}: non-finite coordinates", "non_finite")
    if np.max(np.abs(arr)) > POINT_ABS_MAX_M:
        raise MessageError(f"{where}: coordinates beyond {POINT_ABS_MAX_M} m; points are in metres", "out_of_range")


class PlanReply(Message, frozen=True):
    KIND: ClassVar[str] = "PlanReply"
    found: bool
    waypoints: tuple[Pose, ...]
    scores: Vector
    iterations: Count
    nodes: Count
    planning_time_s: NonNegative

    def _check(self) -> None:
        check_length(self.scores, "PlanReply.scores", max(len(self.waypoints) - 1, 0))


class ManipulateRequest(Message, frozen=True):
    KIND: ClassVar[str] = "ManipulateRequest"
    object: ObjectName
    goal: Pose
    use_planner: bool = True
    timeout_s: Timeout = 60.0


class ManipulateReply(Message, frozen=True):
    KIND: ClassVar[str] = "ManipulateReply"
    success: bool
    reason: str
    final: Pose
    pos_error_m: NonNegative
    orientation_error: Annotated[float, Range(0.0, 1.0 + 1e-9)]
    steps: Count
    waypoints: tuple[Pose, ...] = ()


class CancelRequest(Message, frozen=True):
    """``srv/manipulate/cancel``: end the running manipulation within one control period; the
    hand holds where it is (no further joint command)."""

    KIND: ClassVar[str] = "CancelRequest"
    reason: str = ""


class CancelReply(Message, frozen=True):
    KIND: ClassVar[str] = "CancelReply"
    cancelled: bool
    """True when a manipulation was running (it then answers with reason ``cancelled``)."""
    detail: str = ""


class ResetRequest(Message, frozen=True):
    KIND: ClassVar[str] = "ResetRequest"
    object: ObjectName
    pose: Pose
    seed: Seed = 0


class ResetReply(Message, frozen=True):
    KIND: ClassVar[str] = "ResetReply"
    ok: bool
    pose: Pose


class ErrorReply(Message, frozen=True):
    """Payload of every ``reply_err``: ``{"error": code, "detail": text}``."""

    KIND: ClassVar[str] = "ErrorReply"
    error: str
    detail: str = ""

    @staticmethod
    def of(exc: MessageError) -> "ErrorReply":
        return ErrorReply(exc.code, exc.detail)


# ------------------------------------------------------------------ raw sensor streams (tracker issue)
IMAGE_MAX_BYTES = 8 * 1024 * 1024
IMAGE_MAX_SIDE_PX = 8192
GYRO_MAX_RAD_S = 100.0


class CameraImage(Message, frozen=True):
    """One camera frame (``state/camera/image``): the encoded image and the intrinsics it was
    taken with. ``stamp_s`` is the exposure time (mid-exposure), not the publication time."""

    KIND: ClassVar[str] = "CameraImage"
    stamp_s: Stamp
    frame: Count
    width: Annotated[int, Range(1, IMAGE_MAX_SIDE_PX)]
    height: Annotated[int, Range(1, IMAGE_MAX_SIDE_PX)]
    fx: Annotated[float, Range(1e-3)]
    fy: Annotated[float, Range(1e-3)]
    cx: float
    cy: float
    data: bytes
    encoding: Annotated[str, OneOf(("jpeg", "png"))] = "jpeg"
    dist: Vector = (0.0, 0.0, 0.0, 0.0, 0.0)
    """OpenCV distortion coefficients (k1, k2, p1, p2, k3)."""
    camera: str = "camera"

    def _check(self) -> None:
        if not 0 < len(self.data) <= IMAGE_MAX_BYTES:
            raise MessageError(f"CameraImage.data: {len(self.data)} bytes, expected 1..{IMAGE_MAX_BYTES}", "bad_shape")
        if len(self.dist) not in (4, 5, 8):
            raise MessageError(f"CameraImage.dist: {len(self.dist)} coefficients, expected 4, 5 or 8", "bad_shape")


class ImuSample(Message, frozen=True):
    """One IMU sample (``state/imu``): the gyro (IMU frame, rad/s, the average rate over the
    interval ending at ``stamp_s``) and, optionally, the device's own orientation estimate in its
    own world frame (heading drifts). ``stamp_s`` is the measurement time."""

    KIND: ClassVar[str] = "ImuSample"
    stamp_s: Stamp
    gyro_rad_s: tuple[float, float, float]
    seq: Count = 0
    quat_wxyz: tuple[float, float, float, float] | None = None
    accel_m_s2: tuple[float, float, float] | None = None

    def _check(self) -> None:
        for i, w in enumerate(self.gyro_rad_s):
            check_number(w, f"ImuSample.gyro_rad_s[{i}]", -GYRO_MAX_RAD_S, GYRO_MAX_RAD_S)
        if self.quat_wxyz is not None:
            q = self.quat_wxyz
            check_vector(q, "ImuSample.quat_wxyz")
            n = sum(x * x for x in q) ** 0.5
            if abs(n - 1.0) > 1e-3:
                raise MessageError(f"ImuSample.quat_wxyz: norm {n:.6g}, expected a unit quaternion", "bad_quaternion")
        if self.accel_m_s2 is not None:
            check_vector(self.accel_m_s2, "ImuSample.accel_m_s2")


class TagDetections(Message, frozen=True):
    """The tags the tracker found in one frame (``state/camera/image/tags``, for the recorder's
    overlay on the image): ids, corners in pixels (x0, y0, ... x3, y3; OpenCV's corner order),
    which ids the pose used, and the pose's reprojection RMS."""

    KIND: ClassVar[str] = "TagDetections"
    stamp_s: Stamp
    """The frame's exposure time."""
    ids: tuple[int, ...]
    corners_px: tuple[tuple[float, float, float, float, float, float, float, float], ...]
    used: tuple[int, ...] = ()
    rms_px: NonNegative = 0.0

    def _check(self) -> None:
        check_length(self.corners_px, "TagDetections.corners_px", len(self.ids))
        for i, c in enumerate(self.corners_px):
            check_vector(c, f"TagDetections.corners_px[{i}]")


# ------------------------------------------------------------------ project events
class ProgressEvent(Message, frozen=True):
    """Controller progress: one per waypoint reached or passed, and one at termination."""

    KIND: ClassVar[str] = "ProgressEvent"
    stamp_s: Stamp
    phase: str
    """"start", "waypoint" (reached), "passed" (not reached, given up on the way to the goal;
    ``detail`` says why), "replanning" (not reached: a new path is asked for from the current
    pose), "done"."""
    waypoint_index: Count
    waypoint_count: Count
    pos_error_m: NonNegative
    orientation_error: NonNegative
    steps: Count
    detail: str = ""
    goal: Pose | None = None
    """Optional: the waypoint (or goal) this event's episode drives to."""


class PlanEvent(Message, frozen=True):
    """Planner telemetry: the path and the tree (node poses and each node's parent index)."""

    KIND: ClassVar[str] = "PlanEvent"
    stamp_s: Stamp
    found: bool
    waypoints: tuple[Pose, ...]
    tree_pos_m: tuple[tuple[float, float, float], ...]
    tree_parent: tuple[int, ...]

    def _check(self) -> None:
        check_length(self.tree_parent, "PlanEvent.tree_parent", len(self.tree_pos_m))


class LogEvent(Message, frozen=True):
    KIND: ClassVar[str] = "LogEvent"
    stamp_s: Stamp
    level: Annotated[str, OneOf(("debug", "info", "warning", "error"))]
    text: str


class StopCommand(Message, frozen=True):
    """``cmd/stop``: ``stop`` holds every motor and refuses motion commands until ``resume``."""

    KIND: ClassVar[str] = "StopCommand"
    stamp_s: Stamp
    action: Annotated[str, OneOf(("stop", "resume"))]
    reason: str = ""


Rate = Annotated[float, Range(0.0, 1.0)]


class FaultRequest(Message, frozen=True):
    """``srv/emulator/faults``: what the hand emulator should get wrong from now on."""

    KIND: ClassVar[str] = "FaultRequest"
    drop_rate: Rate = 0.0
    crc_error_rate: Rate = 0.0
    teensy_unplugged: bool = False
    overload: tuple[str, ...] = ()
    """Servo joints (e.g. ``A_base``) to give an overload hardware error."""
    seed: Seed = 0

    def _check(self) -> None:
        bad = [j for j in self.overload if j not in {f"{f.name}_base" for f in hand.FINGERS}]
        if bad:
            raise MessageError(f"FaultRequest.overload: not servo joints: {short(bad)}", "unknown_value")
        if self.drop_rate + self.crc_error_rate > 1.0:
            raise MessageError("FaultRequest: drop_rate + crc_error_rate > 1", "out_of_range")


class EmulatorStatus(Message, frozen=True):
    """The hand emulator's counters and records (``srv/emulator/status``, the reply of
    ``srv/emulator/faults``); times are wall-clock seconds, -1 for never; per-servo vectors in
    the order A, B, C, D (``*_base``), per-channel vectors in the Teensy channel order."""

    KIND: ClassVar[str] = "EmulatorStatus"
    stamp_s: Stamp
    dynamixel_replies: Count
    teensy_replies: Count
    dropped: Count
    corrupted: Count
    servo_last_rx_s: Vector
    servo_watchdog_trip_s: Vector
    teensy_last_rx_s: float
    teensy_watchdog_trip_s: float
    servo_goal_min: Vector
    """Joint units: the smallest goal ever written to each servo (nan: none)."""
    servo_goal_max: Vector
    channel_target_min: Vector
    channel_target_max: Vector
    position: Vector
    """The 12 joints now (spec order)."""
    velocity: Vector
    hw_error: tuple[int, ...]
    teensy_rx_errors: Count


class StatusRequest(Message, frozen=True):
    """An empty request (``srv/emulator/status``)."""

    KIND: ClassVar[str] = "StatusRequest"


class SwapRequest(Message, frozen=True):
    """``srv/stack/swap``: stop the running hand backend, start ``to``."""

    KIND: ClassVar[str] = "SwapRequest"
    to: Annotated[str, OneOf(("sim", "emulated", "hardware"))]
    timeout_s: Timeout = 60.0


class SwapReply(Message, frozen=True):
    KIND: ClassVar[str] = "SwapReply"
    ok: bool
    backend: str
    """The backend running after the request."""
    detail: str = ""
    stopped: tuple[str, ...] = ()
    started: tuple[str, ...] = ()
    kept: tuple[tuple[str, int], ...] = ()
    """(name, pid) of the processes left running (controller, planner, ...)."""


ALL_MESSAGES: tuple[type[Message], ...] = (
    RollerState, JointCommand, ObjectPose, PlanRequest, PlanReply, ManipulateRequest, ManipulateReply,
    ResetRequest, ResetReply, ErrorReply, ProgressEvent, PlanEvent, LogEvent, StopCommand, FaultRequest,
    EmulatorStatus, StatusRequest, SwapRequest, SwapReply, CancelRequest, CancelReply,
    CameraImage, ImuSample, TagDetections,
)
