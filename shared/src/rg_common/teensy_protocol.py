"""The Teensy roller-board link: binary frames, COBS framing, CRC-16 (pure; no I/O).

Spoken by ``rg_hand_io`` (host side, over pyserial) and by the hand emulator (device side,
over a pseudo-terminal); the firmware (``firmware/teensy/frame_codec.{h,cpp}``) implements the
same bytes and a test cross-checks both with golden frames. The specification is
``services/hand_io/PROTOCOL.md``; in short::

    wire   = COBS(frame) 0x00
    frame  = type:u8  seq:u16le  body  crc:u16le       crc = CRC-16/CCITT-FALSE over type..body

All numbers little-endian; floats are IEEE-754 float32. Channels are the 8 Teensy motors in
:data:`CHANNEL_NAMES` order (finger-major: A_pivot, A_roller, B_pivot, ...), in joint units
(rad, rad/s) after the firmware's own encoder calibration.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from enum import IntEnum

from . import hand

PROTOCOL_VERSION = 1
N_CHANNELS = 8
CHANNEL_NAMES: tuple[str, ...] = tuple(f"{f.name}_{k}" for f in hand.FINGERS for k in ("pivot", "roller"))
MAX_FRAME_BYTES = 250
"""Longest decoded frame accepted (type + seq + body + crc); longer input is dropped."""
MAX_WIRE_BYTES = MAX_FRAME_BYTES + MAX_FRAME_BYTES // 254 + 2
"""Longest COBS block (without its 0x00) a reader buffers; the firmware's buffer size."""
HEADER = struct.Struct("<BH")
CRC = struct.Struct("<H")
SEQ_MODULUS = 1 << 16


class MsgType(IntEnum):
    HELLO = 0x01
    TARGETS = 0x02
    GAINS = 0x03
    HEARTBEAT = 0x04
    HELLO_ACK = 0x81
    STATE = 0x82
    ERROR = 0x83


class Status(IntEnum):
    """Bits of ``State.status``."""

    WATCHDOG = 0x0001
    """No host frame within the watchdog period: every motor holds where it is."""
    HOLD = 0x0002
    """The host asked to hold (e-stop): targets ignored."""
    NOT_CONFIGURED = 0x0004
    """No HELLO since power-up: targets are refused."""
    FAULT = 0x0008
    """A motor driver reported overcurrent / a motor saturated for too long."""
    LIMIT = 0x0010
    """A target was clipped to a joint limit."""
    BAD_FRAME = 0x0020
    """A bad frame was dropped since the previous STATE."""


class ErrorCode(IntEnum):
    BAD_CRC = 1
    BAD_COBS = 2
    UNKNOWN_TYPE = 3
    BAD_LENGTH = 4
    OUT_OF_ORDER = 5
    VERSION = 6


TARGETS_FLAG_HOLD = 0x01


class FrameError(ValueError):
    """A frame that cannot be used; ``kind`` is an :class:`ErrorCode`."""

    def __init__(self, kind: ErrorCode, detail: str):
        super().__init__(f"{kind.name}: {detail}")
        self.kind = kind


# ------------------------------------------------------------------ CRC and COBS
def _crc_table() -> tuple[int, ...]:
    out = []
    for i in range(256):
        c = i << 8
        for _ in range(8):
            c = ((c << 1) ^ 0x1021) if c & 0x8000 else (c << 1)
        out.append(c & 0xFFFF)
    return tuple(out)


_CRC_TABLE = _crc_table()


def crc16(data: bytes, crc: int = 0xFFFF) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no xor-out)."""
    for b in data:
        crc = ((crc << 8) & 0xFFFF) ^ _CRC_TABLE[((crc >> 8) ^ b) & 0xFF]
    return crc


def cobs_encode(data: bytes) -> bytes:
    out = bytearray([0])
    code_at, code = 0, 1
    for b in data:
        if b == 0:
            out[code_at] = code
            code_at, code = len(out), 1
            out.append(0)
        else:
            out.append(b)
            code += 1
            if code == 0xFF:
                out[code_at] = code
                code_at, code = len(out), 1
                out.append(0)
    out[code_at] = code
    return bytes(out)


def cobs_decode(data: bytes) -> bytes:
    out = bytearray()
    i, n = 0, len(data)
    while i < n:
        code = data[i]
        if code == 0:
            raise FrameError(ErrorCode.BAD_COBS, "zero byte inside a frame")
        i += 1
        if i + code - 1 > n:
            raise FrameError(ErrorCode.BAD_COBS, "truncated block")
        block = data[i:i + code - 1]
        if 0 in block:
            raise FrameError(ErrorCode.BAD_COBS, "zero byte inside a block")
        out += block
        i += code - 1
        if code != 0xFF and i < n:
            out.append(0)
    return bytes(out)


# ------------------------------------------------------------------ frames
@dataclass(frozen=True)
class Frame:
    type: int
    seq: int
    body: bytes


def encode_frame(msg_type: int, seq: int, body: bytes = b"") -> bytes:
    """type, seq, body -> the bytes on the wire (COBS, trailing 0x00)."""
    raw = HEADER.pack(int(msg_type), seq % SEQ_MODULUS) + body
    raw += CRC.pack(crc16(raw))
    return cobs_encode(raw) + b"\x00"


def decode_frame(wire: bytes) -> Frame:
    """One COBS block (without the 0x00 delimiter) -> Frame; raises FrameError."""
    raw = cobs_decode(wire)
    if len(raw) < HEADER.size + CRC.size:
        raise FrameError(ErrorCode.BAD_LENGTH, f"{len(raw)} bytes, shorter than header + crc")
    if len(raw) > MAX_FRAME_BYTES:
        raise FrameError(ErrorCode.BAD_LENGTH, f"{len(raw)} bytes > {MAX_FRAME_BYTES}")
    (crc,) = CRC.unpack_from(raw, len(raw) - CRC.size)
    if crc16(raw[:-CRC.size]) != crc:
        raise FrameError(ErrorCode.BAD_CRC, "checksum mismatch")
    t, seq = HEADER.unpack_from(raw)
    return Frame(t, seq, raw[HEADER.size:-CRC.size])


def seq_newer(seq: int, last: int | None) -> bool:
    """Serial-number arithmetic on 16 bits: ``seq`` comes after ``last`` (None: anything does)."""
    if last is None:
        return True
    d = (seq - last) % SEQ_MODULUS
    return 0 < d < SEQ_MODULUS // 2


class FrameReader:
    """Splits a byte stream at 0x00 into frames; bad ones are counted and reported, never raised."""

    def __init__(self, max_bytes: int = MAX_WIRE_BYTES):
        self._buf = bytearray()
        self.max_bytes = max_bytes
        self.errors: dict[ErrorCode, int] = {k: 0 for k in ErrorCode}
        self._overflow = False

    def feed(self, data: bytes) -> list[Frame | FrameError]:
        out: list[Frame | FrameError] = []
        start = 0
        while True:
            z = data.find(b"\x00", start)
            if z < 0:
                self._buf += data[start:]
                if len(self._buf) > self.max_bytes:  # runaway input without a delimiter
                    self._buf.clear()
                    self._overflow = True
                break
            block = bytes(self._buf) + data[start:z]
            self._buf.clear()
            start = z + 1
            if self._overflow or len(block) > self.max_bytes:
                self._overflow = False
                out.append(self._count(FrameError(ErrorCode.BAD_LENGTH, "frame longer than the buffer")))
                continue
            if not block:
                continue  # idle delimiters
            try:
                out.append(decode_frame(block))
            except FrameError as e:
                out.append(self._count(e))
        return out

    def _count(self, e: FrameError) -> FrameError:
        self.errors[e.kind] += 1
        return e


# ------------------------------------------------------------------ messages
_F8 = struct.Struct("<8f")


def _floats(body: bytes, offset: int) -> tuple[float, ...]:
    return _F8.unpack_from(body, offset)


@dataclass(frozen=True)
class Hello:
    """host -> device: open a session, arm the device's command watchdog."""

    TYPE = MsgType.HELLO
    version: int = PROTOCOL_VERSION
    watchdog_ms: int = 100
    _S = struct.Struct("<BH")

    def pack(self) -> bytes:
        return self._S.pack(self.version, self.watchdog_ms)

    @classmethod
    def unpack(cls, body: bytes) -> "Hello":
        _need(body, cls._S.size, cls)
        return cls(*cls._S.unpack(body))


@dataclass(frozen=True)
class HelloAck:
    TYPE = MsgType.HELLO_ACK
    version: int
    fw_major: int
    fw_minor: int
    n_channels: int
    watchdog_ms: int
    _S = struct.Struct("<BBBBH")

    def pack(self) -> bytes:
        return self._S.pack(self.version, self.fw_major, self.fw_minor, self.n_channels, self.watchdog_ms)

    @classmethod
    def unpack(cls, body: bytes) -> "HelloAck":
        _need(body, cls._S.size, cls)
        return cls(*cls._S.unpack(body))


@dataclass(frozen=True)
class Targets:
    """host -> device: position targets (rad); ``flags & TARGETS_FLAG_HOLD``: hold instead."""

    TYPE = MsgType.TARGETS
    position: tuple[float, ...]
    flags: int = 0

    def pack(self) -> bytes:
        return bytes([self.flags]) + _F8.pack(*self.position)

    @classmethod
    def unpack(cls, body: bytes) -> "Targets":
        _need(body, 1 + _F8.size, cls)
        return cls(_floats(body, 1), body[0])


@dataclass(frozen=True)
class Gains:
    TYPE = MsgType.GAINS
    kp: tuple[float, ...]
    """Motor effort (PWM fraction) per rad of error."""
    kd: tuple[float, ...]
    """Motor effort per rad/s."""
    effort_limit: tuple[float, ...]
    """|effort| <= this, in [0, 1]."""

    def pack(self) -> bytes:
        return _F8.pack(*self.kp) + _F8.pack(*self.kd) + _F8.pack(*self.effort_limit)

    @classmethod
    def unpack(cls, body: bytes) -> "Gains":
        _need(body, 3 * _F8.size, cls)
        return cls(_floats(body, 0), _floats(body, 32), _floats(body, 64))


@dataclass(frozen=True)
class Heartbeat:
    TYPE = MsgType.HEARTBEAT

    def pack(self) -> bytes:
        return b""

    @classmethod
    def unpack(cls, body: bytes) -> "Heartbeat":
        _need(body, 0, cls)
        return cls()


@dataclass(frozen=True)
class State:
    """device -> host, the answer to TARGETS, GAINS and HEARTBEAT."""

    TYPE = MsgType.STATE
    ack_seq: int
    """Sequence number of the host frame this answers."""
    device_time_us: int
    status: int
    rx_errors: int
    """Bad frames dropped since power-up (wraps at 2^16)."""
    position: tuple[float, ...]
    velocity: tuple[float, ...]
    effort: tuple[float, ...]
    """Motor effort as a signed PWM fraction in [-1, 1]."""
    target: tuple[float, ...]
    _S = struct.Struct("<HIHH")

    def pack(self) -> bytes:
        return (self._S.pack(self.ack_seq, self.device_time_us & 0xFFFFFFFF, self.status, self.rx_errors & 0xFFFF)
                + _F8.pack(*self.position) + _F8.pack(*self.velocity) + _F8.pack(*self.effort) + _F8.pack(*self.target))

    @classmethod
    def unpack(cls, body: bytes) -> "State":
        _need(body, cls._S.size + 4 * _F8.size, cls)
        a, t, s, e = cls._S.unpack_from(body)
        o = cls._S.size
        return cls(a, t, s, e, _floats(body, o), _floats(body, o + 32), _floats(body, o + 64), _floats(body, o + 96))


@dataclass(frozen=True)
class Error:
    """device -> host: a dropped frame (rate-limited by the device) and its counters."""

    TYPE = MsgType.ERROR
    code: int
    bad_crc: int = 0
    bad_cobs: int = 0
    unknown_type: int = 0
    bad_length: int = 0
    out_of_order: int = 0
    _S = struct.Struct("<BHHHHH")

    def pack(self) -> bytes:
        return self._S.pack(self.code, *(x & 0xFFFF for x in (self.bad_crc, self.bad_cobs, self.unknown_type,
                                                                self.bad_length, self.out_of_order)))

    @classmethod
    def unpack(cls, body: bytes) -> "Error":
        _need(body, cls._S.size, cls)
        return cls(*cls._S.unpack(body))


MESSAGES = {m.TYPE: m for m in (Hello, HelloAck, Targets, Gains, Heartbeat, State, Error)}
Message = Hello | HelloAck | Targets | Gains | Heartbeat | State | Error


def _need(body: bytes, n: int, cls) -> None:
    if len(body) != n:
        raise FrameError(ErrorCode.BAD_LENGTH, f"{cls.__name__} body of {len(body)} bytes, expected {n}")


def encode(msg: Message, seq: int) -> bytes:
    return encode_frame(msg.TYPE, seq, msg.pack())


def parse(frame: Frame) -> Message:
    """Frame -> typed message; raises FrameError (UNKNOWN_TYPE, BAD_LENGTH)."""
    cls = MESSAGES.get(frame.type)
    if cls is None:
        raise FrameError(ErrorCode.UNKNOWN_TYPE, f"type 0x{frame.type:02x}")
    return cls.unpack(frame.body)

