"""Golden Teensy frames: the messages, and their canonical text (the same format the g++
harness ``firmware/teensy/host_test/codec_cli.cpp`` prints).

``python -m tests.firmware.teensy_golden`` rewrites ``tests/golden/teensy_frames.txt``.
"""

from __future__ import annotations

import math
from pathlib import Path

from rg_common import teensy_protocol as tp

GOLDEN = Path(__file__).resolve().parents[1] / "golden" / "teensy_frames.txt"


def _f8(*v: float) -> tuple[float, ...]:
    return tuple(float(x) for x in v)


MESSAGES: list[tuple[tp.Message, int]] = [
    (tp.Hello(1, 100), 0),
    (tp.HelloAck(1, 1, 0, 8, 100), 1),
    (tp.Targets(_f8(0.0, 1.5, -0.25, 3.0, math.pi, -math.pi, 100.125, -2e-3), 0), 2),
    (tp.Targets(_f8(*[0.0] * 8), tp.TARGETS_FLAG_HOLD), 65535),
    (tp.Gains(_f8(*[2.0] * 8), _f8(*[0.02] * 8), _f8(*[0.8] * 8)), 3),
    (tp.Heartbeat(), 0x00FF),
    (tp.State(2, 123456789, int(tp.Status.WATCHDOG | tp.Status.LIMIT), 7, _f8(*range(8)), _f8(*[-0.5] * 8),
              _f8(0.1, -0.1, 0.2, -0.2, 0.3, -0.3, 0.4, -1.0), _f8(*[1e-7] * 8)), 4),
    (tp.Error(int(tp.ErrorCode.BAD_CRC), 1, 2, 3, 4, 5), 5),
]


def _floats(v) -> str:
    return ",".join("%.9g" % x for x in v)


def describe(msg: tp.Message, seq: int) -> str:
    """The harness's canonical line for one decoded message."""
    if isinstance(msg, tp.Hello):
        return f"HELLO seq={seq} version={msg.version} watchdog_ms={msg.watchdog_ms}"
    if isinstance(msg, tp.HelloAck):
        return (f"HELLO_ACK seq={seq} version={msg.version} fw_major={msg.fw_major} fw_minor={msg.fw_minor} "
                f"n_channels={msg.n_channels} watchdog_ms={msg.watchdog_ms}")
    if isinstance(msg, tp.Targets):
        return f"TARGETS seq={seq} flags={msg.flags} position={_floats(msg.position)}"
    if isinstance(msg, tp.Gains):
        return f"GAINS seq={seq} kp={_floats(msg.kp)} kd={_floats(msg.kd)} effort_limit={_floats(msg.effort_limit)}"
    if isinstance(msg, tp.Heartbeat):
        return f"HEARTBEAT seq={seq}"
    if isinstance(msg, tp.State):
        return (f"STATE seq={seq} ack_seq={msg.ack_seq} device_time_us={msg.device_time_us} status={msg.status} "
                f"rx_errors={msg.rx_errors} position={_floats(msg.position)} velocity={_floats(msg.velocity)} "
                f"effort={_floats(msg.effort)} target={_floats(msg.target)}")
    if isinstance(msg, tp.Error):
        return (f"ERROR seq={seq} code={msg.code} bad_crc={msg.bad_crc} bad_cobs={msg.bad_cobs} "
                f"unknown_type={msg.unknown_type} bad_length={msg.bad_length} out_of_order={msg.out_of_order}")
    raise TypeError(msg)


def encode_command(msg: tp.Message, seq: int) -> str:
    """The harness's ``encode`` line for one message."""
    name = tp.MsgType(msg.TYPE).name
    if isinstance(msg, tp.Hello):
        args = [msg.version, msg.watchdog_ms]
    elif isinstance(msg, tp.HelloAck):
        args = [msg.version, msg.fw_major, msg.fw_minor, msg.n_channels, msg.watchdog_ms]
    elif isinstance(msg, tp.Targets):
        args = [msg.flags, *msg.position]
    elif isinstance(msg, tp.Gains):
        args = [*msg.kp, *msg.kd, *msg.effort_limit]
    elif isinstance(msg, tp.Heartbeat):
        args = []
    elif isinstance(msg, tp.State):
        args = [msg.ack_seq, msg.device_time_us, msg.status, msg.rx_errors, *msg.position, *msg.velocity, *msg.effort,
                *msg.target]
    else:
        args = [msg.code, msg.bad_crc, msg.bad_cobs, msg.unknown_type, msg.bad_length, msg.out_of_order]
    return " ".join(["encode", name, str(seq), *("%.17g" % a if isinstance(a, float) else str(a) for a in args)])


def golden_lines() -> list[str]:
    return [f"{tp.encode(m, s).hex()}\t{describe(tp.parse(tp.decode_frame(tp.encode(m, s)[:-1])), s)}"
            for m, s in MESSAGES]


if __name__ == "__main__":
    GOLDEN.write_text("\n".join(golden_lines()) + "\n")
    print(f"wrote {GOLDEN}")
