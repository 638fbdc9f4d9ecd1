"""The hardware behind two small Protocols: :class:`MotorBus` (the Dynamixel servos, through
the ROBOTIS dynamixel-sdk) and :class:`RollerBoard` (the Teensy, through pyserial and
rg_common.teensy_protocol). No packet is built by hand here: the SDK does Protocol 2.0."""

from __future__ import annotations

import logging
import os
import time
from pathlib import Path
from typing import Callable, Protocol

import dynamixel_sdk as sdk
import dynamixel_sdk.port_handler as sdk_port
import serial

from rg_common import hardware as hw
from rg_common import teensy_protocol as tp
from rg_common.hardware import HardwareConfig, Reg

from .core import ServoReading

log = logging.getLogger("rg.hand_io")

PING_TRIES = 3
HANDSHAKE_TIMEOUT_MS = 100.0
"""The connect handshake (HELLO, then the gains) waits longer than a control-loop request (the config's ``reply_timeout_ms``, 5 ms):
it happens once per (re)connect, when a board may still be starting (and, in the tests, while
an emulator shares a loaded machine: three 5 ms tries once went unanswered in CI)."""
SERIAL_READ_BLOCK_S = 0.0005
REBOOT_WAIT_S = 0.5


class DeviceError(RuntimeError):
    pass


class MotorBus(Protocol):
    def open(self) -> None: ...
    def configure(self, on_hw_error: Callable[[str, int], None] | None = None) -> None: ...
    def write_goals(self, goals: dict[str, int]) -> bool: ...
    def read(self) -> dict[str, ServoReading] | None: ...
    def read_hw_errors(self) -> dict[str, int] | None: ...
    def reboot(self, joint: str) -> None: ...
    def rearm_watchdog(self, joint: str) -> bool: ...
    def hold(self, joint: str) -> None: ...
    def torque_off(self) -> None: ...
    def close(self) -> None: ...


class RollerBoard(Protocol):
    def open(self) -> tp.HelloAck: ...
    def exchange(self, targets: tuple[float, ...] | None, hold: bool) -> tp.State | None: ...
    def close(self) -> None: ...


def set_adapter_latency(port: str, ms: int) -> str:
    """Try the FTDI latency timer in sysfs; returns what happened (for the log)."""
    try:
        dev = Path(os.path.realpath(port)).name
    except OSError:
        return "no such port"
    f = Path(f"/sys/bus/usb-serial/devices/{dev}/latency_timer")
    if not f.exists():
        return f"{dev}: no latency_timer in sysfs (not a USB-serial adapter)"
    try:
        f.write_text(str(ms))
        return f"{dev}: latency timer set to {ms} ms"
    except OSError as e:
        return f"{dev}: cannot set the latency timer ({e}); see services/hand_io/README.md (udev rule)"


class DynamixelBus:
    """:class:`MotorBus` over dynamixel-sdk (Protocol 2.0): one GroupSyncWrite of the goals and
    one GroupSyncRead of goal..present position per cycle."""

    def __init__(self, cfg: HardwareConfig):
        self.cfg = cfg
        self.d = cfg.dynamixel
        self.ids = {s.joint: s.id for s in self.d.servos}
        self.port: sdk.PortHandler | None = None
        self.ph = sdk.PacketHandler(2.0)
        self.sync_read: sdk.GroupSyncRead | None = None
        self.sync_write: sdk.GroupSyncWrite | None = None
        self.err_read: sdk.GroupSyncRead | None = None
        self.read_failures = 0
        self.reads = 0

    # ------------------------------------------------------------ helpers
    def _check(self, what: str, result: int, error: int = 0) -> None:
        if result != sdk.COMM_SUCCESS:
            raise DeviceError(f"{what}: {self.ph.getTxRxResult(result)}")
        if error & 0x7F:
            raise DeviceError(f"{what}: {self.ph.getRxPacketError(error)}")

    def _w1(self, joint: str, reg: int, v: int) -> None:
        self._check(f"{joint} write {reg}", *self.ph.write1ByteTxRx(self.port, self.ids[joint], reg, v))

    def _w2(self, joint: str, reg: int, v: int) -> None:
        self._check(f"{joint} write {reg}", *self.ph.write2ByteTxRx(self.port, self.ids[joint], reg, v))

    def _w4(self, joint: str, reg: int, v: int) -> None:
        self._check(f"{joint} write {reg}", *self.ph.write4ByteTxRx(self.port, self.ids[joint], reg, v & 0xFFFFFFFF))

    def _r(self, joint: str, reg: int, n: int) -> int:
        fn = {1: self.ph.read1ByteTxRx, 2: self.ph.read2ByteTxRx, 4: self.ph.read4ByteTxRx}[n]
        try:
            value, result, error = fn(self.port, self.ids[joint], reg)
        except IndexError:  # the SDK indexes a reply shorter than asked (a late or cut packet) before checking it
            raise DeviceError(f"{joint} read {reg}: short reply") from None
        self._check(f"{joint} read {reg}", result, error)
        return value

    def _retry(self, fn, *args, tries: int = PING_TRIES):
        for k in range(tries):
            try:
                return fn(*args)
            except DeviceError:
                if k == tries - 1:
                    raise
                time.sleep(0.01)

    # ------------------------------------------------------------ lifecycle
    def open(self) -> None:
        sdk_port.LATENCY_TIMER = self.d.latency_timer_ms  # the SDK's reply timeout follows the adapter's timer
        log.info("%s", set_adapter_latency(self.d.port, self.d.latency_timer_ms))
        self.port = sdk.PortHandler(self.d.port)
        try:
            if not self.port.openPort() or not self.port.setBaudRate(self.d.baud):
                raise DeviceError(f"cannot open {self.d.port} at {self.d.baud} baud")
            # the SDK polls with a zero timeout (a busy loop that takes a core); a short blocking
            # read waits for the reply's bytes instead, without changing the SDK's own timeouts
            self.port.ser.timeout = SERIAL_READ_BLOCK_S
        except serial.SerialException as e:
            raise DeviceError(f"cannot open {self.d.port}: {e}") from None
        self.sync_read = sdk.GroupSyncRead(self.port, self.ph, hw.SYNC_READ_START, hw.SYNC_READ_LENGTH)
        self.err_read = sdk.GroupSyncRead(self.port, self.ph, Reg.HARDWARE_ERROR_STATUS, 1)
        self.sync_write = sdk.GroupSyncWrite(self.port, self.ph, Reg.GOAL_POSITION, 4)
        for i in self.ids.values():
            self.sync_read.addParam(i)
            self.err_read.addParam(i)

    def ping_all(self) -> dict[str, tuple[int, int]]:
        """joint -> (model, firmware); raises DeviceError naming the missing or wrong servos."""
        out, missing = {}, []
        for joint, i in self.ids.items():
            for _ in range(PING_TRIES):
                model, result, error = self.ph.ping(self.port, i)
                if result == sdk.COMM_SUCCESS:
                    break
            else:
                missing.append(f"{joint} (id {i})")
                continue
            out[joint] = (model, self._retry(self._r, joint, Reg.FIRMWARE_VERSION, 1))
        if missing:
            raise DeviceError(f"no answer from {', '.join(missing)} on {self.d.port} at {self.d.baud} baud "
                              f"(rg hand scan lists what is there)")
        wrong = [f"{j} model {m}" for j, (m, _) in out.items() if m != hw.XM430_W350_MODEL]
        if wrong:
            raise DeviceError(f"expected XM430-W350 (model {hw.XM430_W350_MODEL}): {', '.join(wrong)}")
        return out

    def _configure_servo(self, joint: str, warm: bool) -> None:
        d = self.d
        self._retry(self._w1, joint, Reg.BUS_WATCHDOG, 0)  # clears a tripped watchdog too
        if not warm:
            if self._retry(self._r, joint, Reg.TORQUE_ENABLE, 1):
                self._retry(self._w1, joint, Reg.TORQUE_ENABLE, 0)
            # EEPROM (torque off): only written when different, to spare the flash
            for reg, v in ((Reg.RETURN_DELAY_TIME, d.return_delay_us // 2), (Reg.OPERATING_MODE, d.operating_mode)):
                if self._retry(self._r, joint, reg, 1) != v:
                    self._retry(self._w1, joint, reg, v)
            present = hw.signed(self._retry(self._r, joint, Reg.PRESENT_POSITION, 4), 32)
            self._retry(self._w4, joint, Reg.GOAL_POSITION, present)  # torque comes on where the joint is
        for reg, v in ((Reg.POSITION_P_GAIN, d.position_p_gain), (Reg.POSITION_I_GAIN, d.position_i_gain),
                       (Reg.POSITION_D_GAIN, d.position_d_gain)):
            self._retry(self._w2, joint, reg, v)
        self._retry(self._w4, joint, Reg.PROFILE_ACCELERATION, d.profile_acceleration)
        self._retry(self._w4, joint, Reg.PROFILE_VELOCITY, d.profile_velocity)
        if not warm:
            self._retry(self._w1, joint, Reg.TORQUE_ENABLE, 1)
        self._retry(self._w1, joint, Reg.BUS_WATCHDOG, d.bus_watchdog_ms // hw.WATCHDOG_UNIT_MS)

    def configure(self, on_hw_error: Callable[[str, int], None] | None = None) -> None:
        """Ping and check the models; return delay, operating mode, profile, gains; torque on
        (warm start: a servo already under torque with the configured mode and return delay
        keeps its goal); Bus Watchdog armed. A servo with a hardware error is rebooted first;
        ``on_hw_error(joint, bits)`` is told before (it may raise DeviceError to refuse)."""
        self.ping_all()
        for joint in self.ids:
            err = self._retry(self._r, joint, Reg.HARDWARE_ERROR_STATUS, 1)
            if err:
                if on_hw_error is not None:
                    on_hw_error(joint, err)
                log.warning("%s: hardware error %s at start: rebooting it", joint, hw.hw_error_names(err))
                self.reboot(joint)
            warm = bool(self._retry(self._r, joint, Reg.TORQUE_ENABLE, 1)
                        and self._retry(self._r, joint, Reg.OPERATING_MODE, 1) == self.d.operating_mode
                        and self._retry(self._r, joint, Reg.RETURN_DELAY_TIME, 1) == self.d.return_delay_us // 2)
            self._configure_servo(joint, warm)
            log.info("%s (id %d): %s start, watchdog %d ms", joint, self.ids[joint], "warm" if warm else "cold",
                     self.d.bus_watchdog_ms)

    def write_goals(self, goals: dict[str, int]) -> bool:
        assert self.sync_write is not None
        self.sync_write.clearParam()
        for joint, ticks in goals.items():
            self.sync_write.addParam(self.ids[joint], (ticks & 0xFFFFFFFF).to_bytes(4, "little"))
        return self.sync_write.txPacket() == sdk.COMM_SUCCESS

    def read(self) -> dict[str, ServoReading] | None:
        assert self.sync_read is not None
        self.reads += 1
        if self.sync_read.txRxPacket() != sdk.COMM_SUCCESS:
            return self._failed()
        out = {}
        g = self.sync_read.getData
        for joint, i in self.ids.items():
            # a late status packet of an earlier instruction can pass for this servo's answer
            if len(self.sync_read.data_dict.get(i) or ()) != hw.SYNC_READ_LENGTH:
                return self._failed()
            out[joint] = ServoReading(hw.signed(g(i, Reg.GOAL_POSITION, 4), 32), hw.signed(g(i, Reg.PRESENT_POSITION, 4), 32),
                                      hw.signed(g(i, Reg.PRESENT_VELOCITY, 4), 32), hw.signed(g(i, Reg.PRESENT_CURRENT, 2), 16))
        return out

    def _failed(self) -> None:
        self.read_failures += 1
        self.port.clearPort()  # whatever arrives late belongs to this failed exchange
        return None

    def read_hw_errors(self) -> dict[str, int] | None:
        assert self.err_read is not None
        if self.err_read.txRxPacket() != sdk.COMM_SUCCESS or any(
                len(self.err_read.data_dict.get(i) or ()) != 1 for i in self.ids.values()):
            self.port.clearPort()
            return None
        return {j: self.err_read.getData(i, Reg.HARDWARE_ERROR_STATUS, 1) for j, i in self.ids.items()}

    def reboot(self, joint: str) -> None:
        self.ph.reboot(self.port, self.ids[joint])
        deadline = time.monotonic() + REBOOT_WAIT_S
        while time.monotonic() < deadline:
            if self.ph.ping(self.port, self.ids[joint])[1] == sdk.COMM_SUCCESS:
                break
            time.sleep(0.02)
        else:
            raise DeviceError(f"{joint} did not come back after a reboot")

    def rearm_watchdog(self, joint: str) -> bool:
        """True when the servo's Bus Watchdog had tripped (it then refuses goals) and is re-armed."""
        value, result, error = self.ph.read1ByteTxRx(self.port, self.ids[joint], Reg.BUS_WATCHDOG)
        if result != sdk.COMM_SUCCESS or value != 0xFF:
            return False
        self._retry(self._w1, joint, Reg.BUS_WATCHDOG, 0)
        self._retry(self._w1, joint, Reg.BUS_WATCHDOG, self.d.bus_watchdog_ms // hw.WATCHDOG_UNIT_MS)
        return True

    def hold(self, joint: str) -> None:
        """After a reboot: goal := present, torque on, watchdog armed."""
        self._configure_servo(joint, warm=False)

    def torque_off(self) -> None:
        if self.port is None:
            return
        for joint, i in self.ids.items():
            self.ph.write1ByteTxRx(self.port, i, Reg.BUS_WATCHDOG, 0)
            self.ph.write1ByteTxRx(self.port, i, Reg.TORQUE_ENABLE, 0)

    def close(self) -> None:
        if self.port is not None and self.port.is_open:
            self.port.closePort()
        self.port = None


def scan_dynamixel(port: str, bauds: list[int], latency_timer_ms: int = 1) -> list[tuple[int, int, int, int]]:
    """(baud, id, model, firmware) of every servo answering a broadcast ping at each baud."""
    sdk_port.LATENCY_TIMER = latency_timer_ms
    p = sdk.PortHandler(port)
    ph = sdk.PacketHandler(2.0)
    found = []
    try:
        if not p.openPort():
            raise DeviceError(f"cannot open {port}")
        for baud in bauds:
            p.setBaudRate(baud)
            data, result = ph.broadcastPing(p)
            if result == sdk.COMM_SUCCESS:
                found += [(baud, i, m, fw) for i, (m, fw) in sorted(data.items())]
    except serial.SerialException as e:
        raise DeviceError(f"cannot open {port}: {e}") from None
    finally:
        if p.is_open:
            p.closePort()
    return found


class TeensyBoard:
    """:class:`RollerBoard` over pyserial: one request, one STATE per cycle."""

    def __init__(self, cfg: HardwareConfig):
        self.t = cfg.teensy
        self.ser: serial.Serial | None = None
        self.reader = tp.FrameReader()
        self.seq = 0
        self.timeouts = 0
        self.bad_frames = 0
        self.stale_replies = 0
        self.exchanges = 0

    def _next_seq(self) -> int:
        self.seq = (self.seq + 1) % tp.SEQ_MODULUS
        return self.seq

    def _request(self, msg: tp.Message, want: type, timeout_ms: float | None = None) -> object | None:
        """Send one frame, wait for the answer to it (``want``, acking our seq) for
        ``timeout_ms`` (default: the config's reply timeout)."""
        assert self.ser is not None
        seq = self._next_seq()
        self.ser.write(tp.encode(msg, seq))
        deadline = time.monotonic() + (self.t.reply_timeout_ms if timeout_ms is None else timeout_ms) * 1e-3
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                self.timeouts += 1
                return None
            self.ser.timeout = left
            data = self.ser.read(max(1, self.ser.in_waiting))
            for item in self.reader.feed(data):
                if isinstance(item, tp.FrameError):
                    self.bad_frames += 1
                    continue
                try:
                    reply = tp.parse(item)
                except tp.FrameError:
                    self.bad_frames += 1
                    continue
                if isinstance(reply, tp.Error):
                    log.debug("board dropped a frame: %s", tp.ErrorCode(reply.code).name)
                    if reply.code == tp.ErrorCode.VERSION:
                        raise DeviceError("the Teensy speaks another protocol version")
                    continue
                if isinstance(reply, want):
                    if isinstance(reply, tp.State) and reply.ack_seq != seq:
                        self.stale_replies += 1  # an answer to an older request
                        continue
                    return reply

    def open(self) -> tp.HelloAck:
        try:
            self.ser = serial.Serial(self.t.port, self.t.baud, timeout=0.01)
        except (serial.SerialException, OSError) as e:
            raise DeviceError(f"cannot open {self.t.port}: {e}") from None
        self.ser.reset_input_buffer()
        return self.hello()

    @property
    def _handshake_ms(self) -> float:
        return max(self.t.reply_timeout_ms, HANDSHAKE_TIMEOUT_MS)

    def hello(self) -> tp.HelloAck:
        for _ in range(PING_TRIES):
            ack = self._request(tp.Hello(tp.PROTOCOL_VERSION, self.t.watchdog_ms), tp.HelloAck, self._handshake_ms)
            if ack is not None:
                break
        else:
            raise DeviceError(f"no HELLO_ACK from the Teensy on {self.t.port}")
        if ack.version != tp.PROTOCOL_VERSION or ack.n_channels != tp.N_CHANNELS:
            raise DeviceError(f"Teensy protocol {ack.version} with {ack.n_channels} channels; expected "
                              f"{tp.PROTOCOL_VERSION} and {tp.N_CHANNELS}")
        kinds = ["pivot" if n.endswith("pivot") else "roller" for n in tp.CHANNEL_NAMES]
        gains = tp.Gains(tuple(self.t.kp[k] for k in kinds), tuple(self.t.kd[k] for k in kinds),
                         tuple(self.t.effort_limit[k] for k in kinds))
        if not any(self._request(gains, tp.State, self._handshake_ms) is not None for _ in range(PING_TRIES)):
            raise DeviceError("the Teensy did not acknowledge the gains")
        return ack

    def exchange(self, targets: tuple[float, ...] | None, hold: bool) -> tp.State | None:
        """TARGETS (or HEARTBEAT when ``targets`` is None; HOLD flag when ``hold``) -> STATE."""
        self.exchanges += 1
        if hold:
            msg: tp.Message = tp.Targets((0.0,) * tp.N_CHANNELS, tp.TARGETS_FLAG_HOLD)
        elif targets is None:
            msg = tp.Heartbeat()
        else:
            msg = tp.Targets(tuple(float(x) for x in targets))
        try:
            return self._request(msg, tp.State)  # type: ignore[return-value]
        except (serial.SerialException, OSError) as e:
            raise DeviceError(f"Teensy link: {e}") from None

    def close(self) -> None:
        if self.ser is not None:
            try:
                self.ser.close()
            except OSError:
                pass
        self.ser = None


def probe_teensy(cfg: HardwareConfig) -> tp.HelloAck:
    b = TeensyBoard(cfg)
    try:
        return b.open()
    finally:
        b.close()
