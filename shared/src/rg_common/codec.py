"""Wire codec: MessagePack for every payload, JSON accepted (and optionally answered) for
the request/reply services. msgspec encodes and decodes in C straight from and into the typed
messages; :func:`rg_common.wire.validate` then applies the domain checks.

``decode`` raises only :class:`MessageError`, whatever the bytes.
"""

from __future__ import annotations

import json
from typing import TypeVar

import msgspec

from . import keys
from .errors import MessageError
from .messages import (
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
from .wire import JSON_ENCODER, MSGPACK_ENCODER, decoders, validate, wire_map

MSGPACK_ENCODING = "application/msgpack"
JSON_ENCODING = "application/json"
MAX_PAYLOAD_BYTES = 16 * 1024 * 1024
"""Payloads above this size are rejected before parsing."""

M = TypeVar("M", bound=Message)


def encode(msg: Message) -> bytes:
    return MSGPACK_ENCODER.encode(wire_map(msg))


def encode_json(msg: Message) -> bytes:
    return JSON_ENCODER.encode(wire_map(msg))


def encode_as(msg: Message, want_json: bool) -> tuple[bytes, str]:
    """Encoded bytes and the encoding string to declare."""
    return (encode_json(msg), JSON_ENCODING) if want_json else (encode(msg), MSGPACK_ENCODING)


def is_json(payload: bytes) -> bool:
    """The contract's rule: a payload whose first non-blank byte is ``{`` is JSON."""
    return payload.lstrip()[:1] == b"{"


def _checked_size(payload: bytes | bytearray | memoryview) -> bytes:
    data = bytes(payload)
    if len(data) > MAX_PAYLOAD_BYTES:
        raise MessageError(f"payload of {len(data)} bytes exceeds {MAX_PAYLOAD_BYTES}", "too_large")
    if not data:
        raise MessageError("empty payload", "malformed")
    return data


def loads(payload: bytes | bytearray | memoryview) -> object:
    """Parse bytes into a plain object (MessagePack, or JSON by the first-byte rule)."""
    data = _checked_size(payload)
    if is_json(data):
        try:
            return json.loads(data)  # not msgspec: a client's NaN must reach the finiteness check
        except RecursionError:
            raise MessageError("malformed JSON: nested too deeply", "malformed") from None
        except (ValueError, UnicodeDecodeError) as e:
            raise MessageError(f"malformed JSON: {e}", "malformed") from None
    try:
        return msgspec.msgpack.decode(data)
    except Exception as e:  # DecodeError, RecursionError, ...
        raise MessageError(f"malformed MessagePack: {type(e).__name__}: {e}", "malformed") from None


def decode(cls: type[M], payload: bytes | bytearray | memoryview) -> M:
    """Bytes -> validated message of type ``cls``; raises MessageError on anything wrong.

    The fast path decodes straight into ``cls``; a payload it refuses is parsed again into
    plain objects and converted, which says exactly what is wrong (malformed bytes, a field's
    type, NaN in JSON) and lets a plain client's null stand for an absent optional field."""
    data = _checked_size(payload)
    msgpack_decoder, json_decoder = decoders(cls)
    try:
        try:
            msg = (json_decoder if is_json(data) else msgpack_decoder).decode(data)
        except (msgspec.MsgspecError, RecursionError):
            return cls.from_wire(loads(data))
        return validate(msg)
    except MessageError:
        raise
    except Exception as e:  # a validator bug must still surface as the one error type
        raise MessageError(f"{cls.KIND}: {type(e).__name__}: {e}") from None


def stream_types(hand: str = keys.DEFAULT_HAND) -> dict[str, type[Message]]:
    """The message type published on each streaming (put) key of one hand."""
    return {
        keys.cmd_joints(hand): JointCommand,
        keys.state_rollers(hand): RollerState,
        keys.state_object_pose(hand): ObjectPose,
        keys.state_object_pose_truth(hand): ObjectPose,
        keys.event_manipulate(hand): ProgressEvent,
        keys.event_plan(hand): PlanEvent,
        keys.state_camera_image(hand): CameraImage,
        keys.state_camera_tags(hand): TagDetections,
        keys.state_imu(hand): ImuSample,
    }


def stream_type_for(key: str, hand: str = keys.DEFAULT_HAND) -> type[Message] | None:
    """Message type of a put key, including the per-service ``event/<service>/log`` keys."""
    t = stream_types(hand).get(key)
    if t is not None:
        return t
    parts = key.split("/")
    if len(parts) == 5 and parts[:3] == [keys.PREFIX, hand, "event"] and parts[4] == "log":
        return LogEvent
    return None
