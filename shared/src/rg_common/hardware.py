"""The real hand's hardware description: calibration/config file, Dynamixel control table,
unit conversions (pure; shared by ``rg_hand_io`` and the hand emulator).

The config is TOML (``rg-hand-io --write-config FILE`` writes the commented template). Joint
conventions are :mod:`rg_common.hand`'s; the conversions here are the only place where servo
ticks and Teensy channel values become joint values:

* finger base (XM430-W350, position mode): ``q = sign * (ticks - zero_ticks) * TICK_RAD``
  (``zero_ticks``: the reading at joint angle 0);
* palm (the servo drives the linkage's input angle): ``t = t_low + sign * (ticks - zero_ticks)
  * TICK_RAD`` and ``h = linkage.slide(t)`` (``zero_ticks``: the reading folded flat, t_low);
* Teensy channel: ``q = sign * value + offset_rad`` (the firmware reports calibrated radians).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import asdict, dataclass, field, fields, replace
from enum import IntEnum
from pathlib import Path
from typing import Any

from . import hand
from .linkage import PALM_LINKAGE, TICK_RAD, Linkage
from .teensy_protocol import CHANNEL_NAMES

# ------------------------------------------------------------------ Dynamixel XM430-W350
XM430_W350_MODEL = 1020
TICKS_PER_REV = 4096
TICK_CENTRE = 2048
VELOCITY_UNIT_RAD_S = 0.229 * 2.0 * math.pi / 60.0
"""One Present Velocity unit (0.229 rpm) in rad/s."""
CURRENT_UNIT_A = 2.69e-3
TORQUE_PER_AMP_NM = 1.78
"""XM430-W350 at 12 V: 4.1 N m stall at 2.3 A (datasheet), used as a linear estimate."""
WATCHDOG_UNIT_MS = 20
BAUD_REGISTER = {9600: 0, 57600: 1, 115200: 2, 1000000: 3, 2000000: 4, 3000000: 5, 4000000: 6, 4500000: 7}


class Reg(IntEnum):
    """XM430 control table (Protocol 2.0) addresses used here."""

    MODEL_NUMBER = 0
    FIRMWARE_VERSION = 6
    ID = 7
    BAUD_RATE = 8
    RETURN_DELAY_TIME = 9
    """units of 2 us; factory 250 (500 us)."""
    OPERATING_MODE = 11
    TORQUE_ENABLE = 64
    LED = 65
    STATUS_RETURN_LEVEL = 68
    HARDWARE_ERROR_STATUS = 70
    POSITION_D_GAIN = 80
    POSITION_I_GAIN = 82
    POSITION_P_GAIN = 84
    BUS_WATCHDOG = 98
    PROFILE_ACCELERATION = 108
    PROFILE_VELOCITY = 112
    GOAL_POSITION = 116
    MOVING = 122
    PRESENT_CURRENT = 126
    PRESENT_VELOCITY = 128
    PRESENT_POSITION = 132
    PRESENT_TEMPERATURE = 146


CONTROL_TABLE_SIZE = 147
EEPROM_END = 64
"""Addresses below this are EEPROM: writable only with torque off."""
SYNC_READ_START = int(Reg.GOAL_POSITION)
SYNC_READ_LENGTH = int(Reg.PRESENT_POSITION) + 4 - SYNC_READ_START
"""One GroupSyncRead block per cycle: goal position .. present position (20 bytes)."""


class HwError(IntEnum):
    """Hardware Error Status bits (cleared only by a reboot)."""

    VOLTAGE = 0x01
    OVERHEAT = 0x04
    ENCODER = 0x08
    ELECTRICAL_SHOCK = 0x10
    OVERLOAD = 0x20


def hw_error_names(bits: int) -> list[str]:
    return [e.name.lower() for e in HwError if bits & e]


class Mode(IntEnum):
    POSITION = 3
    EXTENDED_POSITION = 4
    CURRENT_BASED_POSITION = 5


SERVO_JOINTS = tuple(f"{f.name}_base" for f in hand.FINGERS)
"""The joints on the Dynamixel bus: three finger bases and the palm (D_base, through the linkage)."""
PALM_JOINT = f"{hand.PALM.name}_base"


class ConfigError(ValueError):
    pass


# ------------------------------------------------------------------ config
@dataclass(frozen=True)
class ServoConfig:
    joint: str
    id: int
    zero_ticks: int = TICK_CENTRE
    sign: int = 1


@dataclass(frozen=True)
class DynamixelConfig:
    port: str = "/dev/ttyUSB0"
    baud: int = 4_000_000
    latency_timer_ms: int = 1
    """The USB adapter's latency timer (FTDI default 16 ms); the SDK's reply timeout follows it."""
    return_delay_us: int = 0
    operating_mode: int = int(Mode.POSITION)
    profile_velocity: int = 0
    """0: no profile (the goal is followed at once); units 0.229 rpm."""
    profile_acceleration: int = 0
    position_p_gain: int = 800
    position_i_gain: int = 0
    position_d_gain: int = 0
    bus_watchdog_ms: int = 80
    """Servos stop when no packet reaches them for this long (multiple of 20 ms, 20..2540)."""
    hw_error_poll_cycles: int = 25
    """Read Hardware Error Status every this many cycles."""
    reboot_on_error: bool = True
    """Policy on a hardware error: reboot that servo once (torque off, reboot, reconfigure,
    hold its present position); a second error within ``reboot_window_s`` is a fault."""
    reboot_window_s: float = 10.0
    servos: tuple[ServoConfig, ...] = tuple(ServoConfig(j, i + 1) for i, j in enumerate(SERVO_JOINTS))


@dataclass(frozen=True)
class ChannelConfig:
    joint: str
    sign: int = 1
    offset_rad: float = 0.0


@dataclass(frozen=True)
class TeensyConfig:
    port: str = "/dev/ttyACM0"
    baud: int = 12_000_000
    """Ignored by the Teensy's USB serial; kept for USB-UART bridges."""
    watchdog_ms: int = 100
    reply_timeout_ms: float = 5.0
    kp: dict[str, float] = field(default_factory=lambda: {"pivot": 2.0, "roller": 1.0})
    kd: dict[str, float] = field(default_factory=lambda: {"pivot": 0.02, "roller": 0.01})
    effort_limit: dict[str, float] = field(default_factory=lambda: {"pivot": 0.8, "roller": 0.8})
    channels: tuple[ChannelConfig, ...] = tuple(ChannelConfig(n) for n in CHANNEL_NAMES)


@dataclass(frozen=True)
class LoopConfig:
    rate_hz: float = 400.0
    """Cycle rate cap (one Teensy exchange + one SyncWrite + one SyncRead per cycle)."""
    command_hold_s: float = 0.1
    """A command older than this is not followed any further: every joint holds."""
    fault_after_s: float = 0.25
    """A device without a good reply for this long is a fault (liveliness dropped)."""
    rate_limit: dict[str, float] = field(default_factory=lambda: {
        "base": 10.0, "palm": 1.0, "pivot": 10.0, "roller": 40.0})
    """Per-kind target speed limits (rad/s; palm m/s)."""


@dataclass(frozen=True)
class HardwareConfig:
    dynamixel: DynamixelConfig = DynamixelConfig()
    teensy: TeensyConfig = TeensyConfig()
    loop: LoopConfig = LoopConfig()

    def servo(self, joint: str) -> ServoConfig:
        return next(s for s in self.dynamixel.servos if s.joint == joint)

    def with_ports(self, dynamixel: str | None = None, teensy: str | None = None) -> "HardwareConfig":
        d = replace(self.dynamixel, port=dynamixel) if dynamixel else self.dynamixel
        t = replace(self.teensy, port=teensy) if teensy else self.teensy
        return replace(self, dynamixel=d, teensy=t)


def _build(cls, data: dict[str, Any], where: str):
    known = {f.name: f for f in fields(cls)}
    unknown = sorted(set(data) - set(known))
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {unknown}; known: {sorted(known)}")
    kw = {}
    for name, value in data.items():
        default = getattr(cls(), name) if cls not in (ServoConfig, ChannelConfig) else None
        if isinstance(default, bool) and not isinstance(value, bool):
            raise ConfigError(f"{where}.{name}: expected true/false, got {value!r}")
        if isinstance(default, (int, float)) and not isinstance(default, bool):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ConfigError(f"{where}.{name}: expected a number, got {value!r}")
            if isinstance(default, int) and not isinstance(default, bool) and value != int(value):
                raise ConfigError(f"{where}.{name}: expected an integer, got {value!r}")
            value = type(default)(value)
        if isinstance(default, str) and not isinstance(value, str):
            raise ConfigError(f"{where}.{name}: expected a string, got {value!r}")
        if isinstance(default, dict):
            if not isinstance(value, dict) or set(value) - set(default):
                raise ConfigError(f"{where}.{name}: expected a table with keys {sorted(default)}, got {value!r}")
            value = {**default, **{k: float(v) for k, v in value.items()}}
        kw[name] = value
    return cls(**kw)


def config_from_dict(data: dict[str, Any]) -> HardwareConfig:
    data = dict(data)
    unknown = sorted(set(data) - {"dynamixel", "teensy", "loop"})
    if unknown:
        raise ConfigError(f"unknown section(s) {unknown}; known: dynamixel, teensy, loop")
    dx = dict(data.get("dynamixel", {}))
    servos = dx.pop("servo", None)
    tx = dict(data.get("teensy", {}))
    channels = tx.pop("channel", None)
    d = _build(DynamixelConfig, dx, "dynamixel")
    if servos is not None:
        d = replace(d, servos=tuple(_servo(s, i) for i, s in enumerate(servos)))
    t = _build(TeensyConfig, tx, "teensy")
    if channels is not None:
        t = replace(t, channels=tuple(_channel(c, i) for i, c in enumerate(channels)))
    cfg = HardwareConfig(d, t, _build(LoopConfig, dict(data.get("loop", {})), "loop"))
    validate(cfg)
    return cfg


def _servo(s: dict, i: int) -> ServoConfig:
    where = f"dynamixel.servo[{i}]"
    if not isinstance(s, dict) or "joint" not in s or "id" not in s:
        raise ConfigError(f"{where}: needs joint and id")
    bad = sorted(set(s) - {"joint", "id", "zero_ticks", "sign"})
    if bad:
        raise ConfigError(f"{where}: unknown key(s) {bad}")
    for k in ("id", "zero_ticks", "sign"):
        if k in s and (isinstance(s[k], bool) or not isinstance(s[k], int)):
            raise ConfigError(f"{where}.{k}: expected an integer, got {s[k]!r}")
    return ServoConfig(str(s["joint"]), s["id"], s.get("zero_ticks", TICK_CENTRE), s.get("sign", 1))


def _channel(c: dict, i: int) -> ChannelConfig:
    where = f"teensy.channel[{i}]"
    if not isinstance(c, dict) or "joint" not in c:
        raise ConfigError(f"{where}: needs joint")
    bad = sorted(set(c) - {"joint", "sign", "offset_rad"})
    if bad:
        raise ConfigError(f"{where}: unknown key(s) {bad}")
    off = c.get("offset_rad", 0.0)
    if isinstance(off, bool) or not isinstance(off, (int, float)) or not math.isfinite(off):
        raise ConfigError(f"{where}.offset_rad: expected a number")
    return ChannelConfig(str(c["joint"]), c.get("sign", 1), float(off))


def validate(cfg: HardwareConfig) -> None:
    d, t, lp = cfg.dynamixel, cfg.teensy, cfg.loop
    if d.baud not in BAUD_REGISTER:
        raise ConfigError(f"dynamixel.baud {d.baud}: use one of {sorted(BAUD_REGISTER)}")
    if not 1 <= d.latency_timer_ms <= 16:
        raise ConfigError("dynamixel.latency_timer_ms: 1..16")
    if not 0 <= d.return_delay_us <= 508 or d.return_delay_us % 2:
        raise ConfigError("dynamixel.return_delay_us: an even number of microseconds, 0..508")
    if d.operating_mode not in [m.value for m in Mode]:
        raise ConfigError(f"dynamixel.operating_mode: one of {[m.value for m in Mode]}")
    if not (WATCHDOG_UNIT_MS <= d.bus_watchdog_ms <= 127 * WATCHDOG_UNIT_MS and d.bus_watchdog_ms % WATCHDOG_UNIT_MS == 0):
        raise ConfigError("dynamixel.bus_watchdog_ms: a multiple of 20 ms, 20..2540")
    if d.hw_error_poll_cycles < 1:
        raise ConfigError("dynamixel.hw_error_poll_cycles: >= 1")
    joints = [s.joint for s in d.servos]
    if sorted(joints) != sorted(SERVO_JOINTS):
        raise ConfigError(f"dynamixel.servo: one entry for each of {list(SERVO_JOINTS)}, got {joints}")
    ids = [s.id for s in d.servos]
    if len(set(ids)) != len(ids) or not all(0 <= i <= 252 for i in ids):
        raise ConfigError(f"dynamixel.servo ids must be unique, 0..252: {ids}")
    for s in d.servos:
        if s.sign not in (1, -1) or not 0 <= s.zero_ticks < TICKS_PER_REV:
            raise ConfigError(f"dynamixel.servo {s.joint}: sign +1/-1, zero_ticks 0..4095")
    chans = [c.joint for c in t.channels]
    if chans != list(CHANNEL_NAMES):
        raise ConfigError(f"teensy.channel: the 8 channels in order {list(CHANNEL_NAMES)}, got {chans}")
    if any(c.sign not in (1, -1) for c in t.channels):
        raise ConfigError("teensy.channel.sign: +1 or -1")
    if not 1 <= t.watchdog_ms <= 60000 or not t.reply_timeout_ms > 0:
        raise ConfigError("teensy.watchdog_ms 1..60000, reply_timeout_ms > 0")
    if any(not 0 <= v <= 1 for v in t.effort_limit.values()) or any(v < 0 for v in (*t.kp.values(), *t.kd.values())):
        raise ConfigError("teensy gains >= 0, effort_limit in [0, 1]")
    if not lp.rate_hz > 0 or not lp.command_hold_s > 0 or not lp.fault_after_s > 0:
        raise ConfigError("loop.rate_hz, command_hold_s, fault_after_s must be positive")
    if any(not v > 0 for v in lp.rate_limit.values()):
        raise ConfigError("loop.rate_limit values must be positive")


def load_config(path: str | Path | None) -> HardwareConfig:
    """The config at ``path`` (validated), or the defaults when ``path`` is None."""
    if path is None:
        return HardwareConfig()
    try:
        data = tomllib.loads(Path(path).read_text())
    except (OSError, tomllib.TOMLDecodeError) as e:
        raise ConfigError(f"{path}: {e}") from None
    return config_from_dict(data)


def template() -> str:
    """A commented TOML config with the defaults (``rg-hand-io --write-config``)."""
    c = HardwareConfig()
    d, t, lp = c.dynamixel, c.teensy, c.loop
    out = ["# Roller Grasper V3 hardware config (rg-hand-io --hw-config FILE). Units: ms, us, rad, m.",
           "", "[dynamixel]",
           f'port = "{d.port}"            # USB2Dynamixel / U2D2 (udev: /dev/ttyUSB*; add yourself to dialout)',
           f"baud = {d.baud}                 # servo Baud Rate register must match: {BAUD_REGISTER}",
           f"latency_timer_ms = {d.latency_timer_ms}             # echo 1 > /sys/bus/usb-serial/devices/ttyUSB0/latency_timer",
           f"return_delay_us = {d.return_delay_us}              # Return Delay Time (factory 500 us)",
           f"operating_mode = {d.operating_mode}               # 3 position, 4 extended position, 5 current-based position",
           f"profile_velocity = {d.profile_velocity}             # 0: none (0.229 rpm units)",
           f"profile_acceleration = {d.profile_acceleration}",
           f"position_p_gain = {d.position_p_gain}",
           f"position_i_gain = {d.position_i_gain}",
           f"position_d_gain = {d.position_d_gain}",
           f"bus_watchdog_ms = {d.bus_watchdog_ms}             # servos stop this long after hand_io's last packet (x20 ms)",
           f"hw_error_poll_cycles = {d.hw_error_poll_cycles}",
           f"reboot_on_error = {str(d.reboot_on_error).lower()}          # reboot a servo once on a hardware error",
           f"reboot_window_s = {d.reboot_window_s}", ""]
    for s in d.servos:
        out += ["[[dynamixel.servo]]", f'joint = "{s.joint}"', f"id = {s.id}",
                f"zero_ticks = {s.zero_ticks}   # reading at joint 0" + (" (palm: folded flat)" if s.joint == PALM_JOINT else ""),
                f"sign = {s.sign}", ""]
    out += ["[teensy]", f'port = "{t.port}"', f"baud = {t.baud}", f"watchdog_ms = {t.watchdog_ms}",
            f"reply_timeout_ms = {t.reply_timeout_ms}",
            "kp = { " + ", ".join(f"{k} = {v}" for k, v in t.kp.items()) + " }   # PWM fraction per rad",
            "kd = { " + ", ".join(f"{k} = {v}" for k, v in t.kd.items()) + " }   # PWM fraction per rad/s",
            "effort_limit = { " + ", ".join(f"{k} = {v}" for k, v in t.effort_limit.items()) + " }", ""]
    for ch in t.channels:
        out += ["[[teensy.channel]]", f'joint = "{ch.joint}"', f"sign = {ch.sign}", f"offset_rad = {ch.offset_rad}", ""]
    out += ["[loop]", f"rate_hz = {lp.rate_hz}", f"command_hold_s = {lp.command_hold_s}",
            f"fault_after_s = {lp.fault_after_s}",
            "rate_limit = { " + ", ".join(f"{k} = {v}" for k, v in lp.rate_limit.items()) + " }   # rad/s, palm m/s", ""]
    return "\n".join(out)


def as_dict(cfg: HardwareConfig) -> dict:
    return asdict(cfg)


# ------------------------------------------------------------------ conversions
def ticks_to_joint(servo: ServoConfig, ticks: int, linkage: Linkage = PALM_LINKAGE) -> float:
    angle = servo.sign * (ticks - servo.zero_ticks) * TICK_RAD
    if servo.joint == PALM_JOINT:
        return float(linkage.slide(linkage.t_low_rad + angle))
    return angle


def joint_to_ticks(servo: ServoConfig, q: float, linkage: Linkage = PALM_LINKAGE) -> int:
    if servo.joint == PALM_JOINT:
        lo, hi = hand.PALM_LIMIT_M
        angle = float(linkage.input_angle(min(max(q, lo), hi))) - linkage.t_low_rad
    else:
        angle = q
    return int(round(servo.zero_ticks + servo.sign * angle / TICK_RAD))


def velocity_to_joint(servo: ServoConfig, raw: int, ticks: int, linkage: Linkage = PALM_LINKAGE) -> float:
    w = servo.sign * raw * VELOCITY_UNIT_RAD_S
    if servo.joint == PALM_JOINT:
        t = linkage.t_low_rad + servo.sign * (ticks - servo.zero_ticks) * TICK_RAD
        return float(linkage.jacobian(t)) * w
    return w


def joint_velocity_to_raw(servo: ServoConfig, qd: float, q: float, linkage: Linkage = PALM_LINKAGE) -> int:
    if servo.joint == PALM_JOINT:
        t = float(linkage.input_angle(min(max(q, hand.PALM_LIMIT_M[0]), hand.PALM_LIMIT_M[1])))
        w = qd / max(float(linkage.jacobian(t)), 1e-6)
    else:
        w = qd
    return int(round(servo.sign * w / VELOCITY_UNIT_RAD_S))


def current_to_effort(servo: ServoConfig, raw: int) -> float:
    """Estimated joint torque (N m; palm: servo torque) from Present Current."""
    return servo.sign * raw * CURRENT_UNIT_A * TORQUE_PER_AMP_NM


def effort_to_current(servo: ServoConfig, effort: float) -> int:
    return int(round(servo.sign * effort / (CURRENT_UNIT_A * TORQUE_PER_AMP_NM)))


def channel_to_joint(ch: ChannelConfig, value: float) -> float:
    return ch.sign * value + ch.offset_rad


def joint_to_channel(ch: ChannelConfig, q: float) -> float:
    return ch.sign * (q - ch.offset_rad)


def signed(value: int, bits: int) -> int:
    """Two's complement of a register read as unsigned."""
    return value - (1 << bits) if value & (1 << (bits - 1)) else value
