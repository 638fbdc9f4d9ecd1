"""Dynamixel Protocol 2.0 from the servo's side (pure): parse instruction packets from a byte
stream, build status packets. CRC-16 (poly 0x8005, init 0) and byte stuffing exactly as the
ROBOTIS SDK computes them (``dynamixel_sdk.protocol2_packet_handler``).

    instruction: FF FF FD 00 ID LEN_L LEN_H INST PARAMS... CRC_L CRC_H     LEN = len(PARAMS) + 3
    status:      FF FF FD 00 ID LEN_L LEN_H 55 ERR PARAMS... CRC_L CRC_H
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

HEADER = b"\xff\xff\xfd\x00"
BROADCAST_ID = 0xFE
STATUS = 0x55
MAX_PACKET = 1024


class Inst(IntEnum):
    PING = 0x01
    READ = 0x02
    WRITE = 0x03
    REG_WRITE = 0x04
    ACTION = 0x05
    FACTORY_RESET = 0x06
    REBOOT = 0x08
    CLEAR = 0x10
    SYNC_READ = 0x82
    SYNC_WRITE = 0x83
    FAST_SYNC_READ = 0x8A
    BULK_READ = 0x92
    BULK_WRITE = 0x93


class Err(IntEnum):
    """Status packet error field (bit 7: hardware alert)."""

    NONE = 0
    RESULT_FAIL = 0x01
    INSTRUCTION = 0x02
    CRC = 0x03
    DATA_RANGE = 0x04
    DATA_LENGTH = 0x05
    DATA_LIMIT = 0x06
    ACCESS = 0x07
    ALERT = 0x80


def _crc_table() -> tuple[int, ...]:
    out = []
    for i in range(256):
        c = i << 8
        for _ in range(8):
            c = ((c << 1) ^ 0x8005) if c & 0x8000 else (c << 1)
        out.append(c & 0xFFFF)
    return tuple(out)


_TABLE = _crc_table()


def crc16(data: bytes | bytearray) -> int:
    crc = 0
    for b in data:
        crc = ((crc << 8) & 0xFFFF) ^ _TABLE[((crc >> 8) ^ b) & 0xFF]
    return crc


def _stuff(prefix2: bytes, body: bytes) -> bytes:
    """Insert 0xFD after every FF FF FD in ``body`` (inst..params); the two bytes before body count."""
    out = bytearray()
    hist = bytearray(prefix2)
    for b in body:
        out.append(b)
        if b == 0xFD and hist[-1] == 0xFF and hist[-2] == 0xFF:
            out.append(0xFD)
        hist.append(b)
    return bytes(out)


def _unstuff(body: bytes) -> bytes:
    return body.replace(b"\xff\xff\xfd\xfd", b"\xff\xff\xfd")


def status_packet(dxl_id: int, error: int = 0, params: bytes = b"") -> bytes:
    body = bytes([STATUS, error]) + params
    n = len(body) + 2
    length = bytes([n & 0xFF, n >> 8])
    stuffed = _stuff(length, body)
    n2 = len(stuffed) + 2
    pkt = HEADER + bytes([dxl_id, n2 & 0xFF, n2 >> 8]) + stuffed
    c = crc16(pkt)
    return pkt + bytes([c & 0xFF, c >> 8])


def instruction_packet(dxl_id: int, inst: int, params: bytes = b"") -> bytes:
    """The host side (for tests of this module only; hand_io uses the SDK)."""
    body = bytes([inst]) + params
    n = len(body) + 2
    stuffed = _stuff(bytes([n & 0xFF, n >> 8]), body)
    n2 = len(stuffed) + 2
    pkt = HEADER + bytes([dxl_id, n2 & 0xFF, n2 >> 8]) + stuffed
    c = crc16(pkt)
    return pkt + bytes([c & 0xFF, c >> 8])


@dataclass(frozen=True)
class Instruction:
    id: int
    inst: int
    params: bytes


class PacketParser:
    """Feed bytes, get complete instruction packets; garbage and bad CRCs are counted and skipped."""

    def __init__(self):
        self.buf = bytearray()
        self.crc_errors = 0
        self.garbage_bytes = 0

    def feed(self, data: bytes) -> list[Instruction]:
        self.buf += data
        out = []
        while True:
            i = self.buf.find(HEADER)
            if i < 0:
                keep = 3 if len(self.buf) >= 3 else len(self.buf)
                self.garbage_bytes += len(self.buf) - keep
                del self.buf[:len(self.buf) - keep]
                return out
            if i:
                self.garbage_bytes += i
                del self.buf[:i]
            if len(self.buf) < 7:
                return out
            n = self.buf[5] | (self.buf[6] << 8)
            if n < 3 or n > MAX_PACKET:
                self.garbage_bytes += 1
                del self.buf[:1]
                continue
            total = 7 + n
            if len(self.buf) < total:
                return out
            pkt = bytes(self.buf[:total])
            del self.buf[:total]
            if crc16(pkt[:-2]) != (pkt[-2] | (pkt[-1] << 8)):
                self.crc_errors += 1
                continue
            body = _unstuff(pkt[7:-2])
            out.append(Instruction(pkt[4], body[0], body[1:]))
