"""The machinery under :mod:`rg_common.messages`: msgspec Structs, their wire maps, validation.

Every message is a frozen :class:`msgspec.Struct` subclass of :class:`Message`. msgspec (in C)
decodes MessagePack or JSON straight into the Struct and checks the types and the fixed
shapes; :func:`validate` then checks what a type cannot say, from the fields' annotations:
floats are finite, ``Annotated[..., Range(lo, hi)]`` values lie in range,
``Annotated[str, OneOf(...)]`` names are known, poses lie within a metre and carry unit
quaternions (normalised in place), and each message's own ``_check`` adds cross-field rules.
Every failure is a :class:`MessageError` whose detail names the field path (``Kind.a.b[i]``).

The wire map starts with ``"schema": SCHEMA_VERSION`` (msgspec's tag field: absent is
accepted, another version rejected), then the fields in ``WIRE_ORDER`` (default: declaration
order); a field whose default is ``None`` is left off while it is ``None``.
"""

from __future__ import annotations

import functools
import math
import re
import typing
from dataclasses import dataclass
from typing import Annotated, Any, Callable, ClassVar

import msgspec
import numpy as np

from .errors import MessageError
from .geometry import QUAT_NORM_TOLERANCE, Pose

SCHEMA_VERSION = 1
SCHEMA_FIELD = "schema"
POSE_ABS_MAX_M = 1.0
"""Positions in any message must lie within a metre of the grasp frame origin."""
DETAIL_VALUE_MAX_CHARS = 60
"""Values quoted in error details are cut to this length (a 5 MB name makes no 5 MB reply)."""


@dataclass(frozen=True)
class Range:
    """Annotation: the number must lie in ``[lo, hi]`` (code ``out_of_range``)."""

    lo: float = -math.inf
    hi: float = math.inf


@dataclass(frozen=True)
class OneOf:
    """Annotation: the string must be one of ``choices`` (code ``unknown_value``)."""

    choices: tuple[str, ...]


class Message(msgspec.Struct, frozen=True, tag_field=SCHEMA_FIELD, tag=SCHEMA_VERSION):
    """Base of all messages: versioned wire maps."""

    KIND: ClassVar[str]
    WIRE_ORDER: ClassVar[tuple[str, ...]] = ()
    """The fields in wire order, where it differs from the declaration order."""

    def _check(self) -> None:
        """Cross-field rules of one message type (raise MessageError); none by default."""

    def to_wire(self) -> dict:
        """The plain map sent on the wire (str keys, lists, numbers, strings, bools)."""
        return msgspec.msgpack.decode(MSGPACK_ENCODER.encode(wire_map(self)))

    @classmethod
    def from_wire(cls, data: Any):
        """A parsed map (MessagePack or JSON) -> validated message; raises MessageError."""
        return convert(data, cls)


# ------------------------------------------------------------------ value checks
def short(v: Any) -> str:
    text = repr(v)
    return text if len(text) <= DETAIL_VALUE_MAX_CHARS else text[:DETAIL_VALUE_MAX_CHARS] + f"... ({len(text)} chars)"


def check_number(v: float, where: str, lo: float = -math.inf, hi: float = math.inf) -> None:
    if not math.isfinite(v):
        raise MessageError(f"{where}: value {v} is not finite", "non_finite")
    if not lo <= v <= hi:
        raise MessageError(f"{where}: {v} outside [{lo}, {hi}]", "out_of_range")


def check_integer(v: int, where: str, lo: float, hi: float) -> None:
    if not lo <= v <= hi:
        raise MessageError(f"{where}: {v} outside [{lo}, {hi}]", "out_of_range")


def check_choice(v: str, where: str, choices: tuple[str, ...]) -> None:
    if v not in choices:
        raise MessageError(f"{where}: unknown value {short(v)}; known: {', '.join(choices)}", "unknown_value")


def check_vector(v: tuple[float, ...], where: str) -> None:
    if not math.isfinite(sum(v)):  # one C loop; a non-finite sum points at the culprit below
        for i, x in enumerate(v):
            check_number(x, f"{where}[{i}]")


def check_length(v: tuple | None, where: str, length: int) -> None:
    if v is not None and len(v) != length:
        raise MessageError(f"{where}: expected {length} values, got {len(v)}", "bad_shape")


def check_pose(p: Pose, where: str) -> None:
    """Finite, within POSE_ABS_MAX_M, a unit quaternion; normalises a decoded pose in place."""
    check_vector(p.pos_m, f"{where}.pos_m")
    for i, x in enumerate(p.pos_m):
        if abs(x) > POSE_ABS_MAX_M:
            raise MessageError(f"{where}.pos_m[{i}]: {x} m is further than {POSE_ABS_MAX_M} m from the grasp frame", "out_of_range")
    q = p.quat_wxyz
    check_vector(q, f"{where}.quat_wxyz")
    norm = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if abs(norm - 1.0) > QUAT_NORM_TOLERANCE:
        raise MessageError(
            f"{where}.quat_wxyz: norm {norm:.6g}, expected a unit quaternion [w, x, y, z] (tolerance {QUAT_NORM_TOLERANCE})",
            "bad_quaternion",
        )
    a = np.array(q)
    norm = math.sqrt(a.dot(a))  # divided as geometry.quat_normalize does, to the last bit
    if norm != 1.0:
        object.__setattr__(p, "quat_wxyz", tuple(x / norm for x in q))


# ------------------------------------------------------------------ per-class plans
Check = Callable[[Any, str], None]


def _each(check: Check) -> Check:
    def run(v: Any, where: str) -> None:
        for i, x in enumerate(v):
            check(x, f"{where}[{i}]")
    return run


def _check_of(tp: Any) -> Check | None:
    """The check a field's annotation asks for, or None."""
    extras: tuple = ()
    if typing.get_origin(tp) is Annotated:
        tp, *rest = typing.get_args(tp)
        extras = tuple(rest)
    args = typing.get_args(tp)
    if type(None) in args:  # Optional[X]: None is skipped before the check runs
        (tp,) = [a for a in args if a is not type(None)]
        return _check_of(tp)
    rng = next((e for e in extras if isinstance(e, Range)), None)
    one_of = next((e for e in extras if isinstance(e, OneOf)), None)
    if tp is float:
        r = rng or Range()
        return lambda v, w: check_number(v, w, r.lo, r.hi)
    if tp is int and rng is not None:
        return lambda v, w: check_integer(v, w, rng.lo, rng.hi)
    if tp is str and one_of is not None:
        return lambda v, w: check_choice(v, w, one_of.choices)
    if tp is Pose:
        return check_pose
    if typing.get_origin(tp) is tuple:
        if all(a is float for a in args if a is not Ellipsis):
            return check_vector
        if len(args) == 2 and args[1] is Ellipsis and (inner := _check_of(args[0])) is not None:
            return _each(inner)
    return None


@functools.cache
def _plan(cls: type[Message]) -> tuple[tuple[str, str, Check], ...]:
    hints = typing.get_type_hints(cls, include_extras=True)
    plan = ((name, f"{cls.KIND}.{name}", _check_of(hints[name])) for name in cls.__struct_fields__)
    return tuple((name, where, check) for name, where, check in plan if check is not None)


@functools.cache
def _layout(cls: type[Message]) -> tuple[tuple[str, bool], ...]:
    """(field, left off when None) in wire order."""
    fields = {f.name: f for f in msgspec.structs.fields(cls)}
    order = cls.WIRE_ORDER + tuple(n for n in cls.__struct_fields__ if n not in cls.WIRE_ORDER)
    return tuple((n, fields[n].default is None) for n in order)


@functools.cache
def _defaulted(cls: type[Message]) -> frozenset[str]:
    """Keys a plain client may send as null to mean "absent" (fields with defaults, schema)."""
    fields = msgspec.structs.fields(cls)
    return frozenset([SCHEMA_FIELD] + [f.name for f in fields if not f.required])


def validate(msg: Message) -> Message:
    for name, where, check in _plan(type(msg)):
        v = getattr(msg, name)
        if v is not None:
            check(v, where)
    msg._check()
    return msg


def wire_map(msg: Message) -> dict:
    d: dict = {SCHEMA_FIELD: SCHEMA_VERSION}
    for name, omit_none in _layout(type(msg)):
        v = getattr(msg, name)
        if v is not None or not omit_none:
            d[name] = v
    return d


# ------------------------------------------------------------------ msgspec glue
def _enc_hook(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    raise NotImplementedError(f"cannot encode {type(obj).__name__}")


MSGPACK_ENCODER = msgspec.msgpack.Encoder(enc_hook=_enc_hook)
JSON_ENCODER = msgspec.json.Encoder(enc_hook=_enc_hook)


@functools.cache
def decoders(cls: type[Message]) -> tuple[msgspec.msgpack.Decoder, msgspec.json.Decoder]:
    return msgspec.msgpack.Decoder(cls), msgspec.json.Decoder(cls)


_AT = re.compile(r"^(?P<text>.*?)(?: - at `\$(?P<path>[^`]*)`)?$", re.S)
_MISSING = re.compile(r"^object missing required field `(?P<field>[^`]*)`")


def translate(e: msgspec.ValidationError, prefix: str) -> MessageError:
    """msgspec's "Expected `float`, got `str` - at `$.position[0]`" as the project's error,
    the path starting with ``prefix`` (the message kind) instead of ``$``."""
    m = _AT.match(str(e))
    text, path = (m["text"], m["path"] or "") if m else (str(e), "")
    where = prefix + path
    text = text[:1].lower() + text[1:]
    if path == f".{SCHEMA_FIELD}":
        what = f"version {text.removeprefix('invalid value ')} not supported" if text.startswith("invalid value") else text
        return MessageError(f"{where}: {what} (this build speaks {SCHEMA_VERSION})", "bad_schema")
    if text.startswith("expected `str` - at `key`"):
        return MessageError(f"{prefix}: map keys must be strings", "malformed")
    if missing := _MISSING.match(text):
        return MessageError(f"{where}.{missing['field']}: missing required field", "missing_field")
    if text.startswith("expected `array` of length"):
        return MessageError(f"{where}: {text}", "bad_shape")
    if text.startswith("expected `object`"):
        return MessageError(f"{where}: expected a map, {text.split(', ', 1)[-1]}")
    return MessageError(f"{where}: {text}")


def convert(data: Any, cls: type[Message]):
    """A parsed map -> validated message. A null under a key with a default means absent."""
    if isinstance(data, dict) and None in data.values():
        data = {k: v for k, v in data.items() if v is not None or k not in _defaulted(cls)}
    try:
        msg = msgspec.convert(data, cls)
    except msgspec.ValidationError as e:
        raise translate(e, cls.KIND) from None
    return validate(msg)


def pose_from_wire(data: Any, where: str = "pose") -> Pose:
    """A wire pose map -> validated, normalised :class:`Pose`; errors name ``where``."""
    try:
        pose = msgspec.convert(data, Pose)
    except msgspec.ValidationError as e:
        raise translate(e, where) from None
    check_pose(pose, where)
    return pose
