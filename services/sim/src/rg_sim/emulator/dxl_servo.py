"""Emulated XM430-W350 servos on one Protocol 2.0 bus (pure: the clock comes in as ``now_s``).

Each servo has a control table; the bus answers ping (also broadcast), read, write, reboot,
sync read and sync write, with the Protocol 2.0 error codes (EEPROM writes with torque on:
access error; goals beyond the position limits: data limit error; a tripped Bus Watchdog:
goal writes fail until it is written 0). Hardware errors set Hardware Error Status, switch
torque off and raise the alert bit of every status packet until a reboot. The physics side
reads goals and torque and writes the present values (:class:`rg_sim.emulator.hand.EmulatedHand`).
"""

from __future__ import annotations

import struct

from rg_common import hardware as hw
from rg_common.hardware import Reg

from .dxl_protocol import BROADCAST_ID, Err, Inst, Instruction, status_packet

FIRMWARE_VERSION = 48
GOAL_AREA = (100, 120)
"""Goal PWM, current, velocity, profile?, position: the registers a tripped watchdog locks."""


class Servo:
    def __init__(self, dxl_id: int, baud: int = 4_000_000, boot_torque: bool = False):
        self.t = bytearray(hw.CONTROL_TABLE_SIZE)
        self.boot_baud = baud
        self._factory(dxl_id)
        self.last_rx_s: float | None = None
        self.watchdog_trips: list[float] = []
        """Times at which the Bus Watchdog tripped."""
        self.goal_writes: list[int] = []
        self.reboots = 0
        if boot_torque:
            self.t[Reg.TORQUE_ENABLE] = 1

    def _factory(self, dxl_id: int) -> None:
        t = self.t
        t[:] = bytes(len(t))
        self.put(Reg.MODEL_NUMBER, 2, hw.XM430_W350_MODEL)
        t[Reg.FIRMWARE_VERSION] = FIRMWARE_VERSION
        t[Reg.ID] = dxl_id
        t[Reg.BAUD_RATE] = hw.BAUD_REGISTER[self.boot_baud]
        t[Reg.RETURN_DELAY_TIME] = 250
        t[Reg.OPERATING_MODE] = hw.Mode.POSITION
        t[13] = 2  # protocol type
        self.put(48, 4, 4095)  # max position limit
        self.put(52, 4, 0)  # min position limit
        self.put(44, 4, 200)  # velocity limit
        t[Reg.STATUS_RETURN_LEVEL] = 2
        self.put(Reg.POSITION_P_GAIN, 2, 800)
        self.put(Reg.GOAL_POSITION, 4, hw.TICK_CENTRE)
        self.put(Reg.PRESENT_POSITION, 4, hw.TICK_CENTRE)

    # ------------------------------------------------------------ registers
    def get(self, addr: int, n: int, signed: bool = False) -> int:
        return int.from_bytes(self.t[addr:addr + n], "little", signed=signed)

    def put(self, addr: int, n: int, value: int) -> None:
        self.t[addr:addr + n] = int(value).to_bytes(n, "little", signed=value < 0)

    @property
    def id(self) -> int:
        return self.t[Reg.ID]

    @property
    def torque(self) -> bool:
        return bool(self.t[Reg.TORQUE_ENABLE])

    @property
    def watchdog_tripped(self) -> bool:
        return self.t[Reg.BUS_WATCHDOG] == 0xFF

    @property
    def hw_error(self) -> int:
        return self.t[Reg.HARDWARE_ERROR_STATUS]

    @property
    def return_delay_s(self) -> float:
        return self.t[Reg.RETURN_DELAY_TIME] * 2e-6

    def goal_ticks(self) -> int:
        return self.get(Reg.GOAL_POSITION, 4, signed=True)

    def set_present(self, ticks: int, velocity_raw: int, current_raw: int) -> None:
        self.put(Reg.PRESENT_POSITION, 4, ticks)
        self.put(Reg.PRESENT_VELOCITY, 4, velocity_raw)
        self.put(Reg.PRESENT_CURRENT, 2, max(-32768, min(32767, current_raw)))
        self.t[Reg.MOVING] = 1 if abs(velocity_raw) > 1 else 0

    def inject_error(self, bits: int) -> None:
        self.t[Reg.HARDWARE_ERROR_STATUS] |= bits
        self.t[Reg.TORQUE_ENABLE] = 0

    # ------------------------------------------------------------ time
    def touch(self, now_s: float) -> None:
        self.last_rx_s = now_s

    def tick(self, now_s: float) -> bool:
        """Check the Bus Watchdog; True when it trips now (the servo then holds where it is)."""
        w = self.t[Reg.BUS_WATCHDOG]
        if 0 < w < 0xFF and self.last_rx_s is not None and now_s - self.last_rx_s > w * hw.WATCHDOG_UNIT_MS * 1e-3:
            self.t[Reg.BUS_WATCHDOG] = 0xFF
            self.put(Reg.GOAL_POSITION, 4, self.get(Reg.PRESENT_POSITION, 4, signed=True))
            # the moment the servo's timer expired (the emulator's loop may check it late)
            self.watchdog_trips.append(self.last_rx_s + w * hw.WATCHDOG_UNIT_MS * 1e-3)
            return True
        return False

    # ------------------------------------------------------------ instructions
    def error_byte(self, err: int = 0) -> int:
        return err | (Err.ALERT if self.hw_error else 0)

    def write(self, addr: int, data: bytes) -> int:
        """Apply a write; returns the Protocol 2.0 error (0: done)."""
        n = len(data)
        if addr + n > len(self.t) or n == 0:
            return Err.DATA_LENGTH
        if addr < hw.EEPROM_END and self.torque:
            return Err.ACCESS
        if addr <= Reg.BUS_WATCHDOG < addr + n:
            v = data[Reg.BUS_WATCHDOG - addr]
            if v > 127:
                return Err.DATA_RANGE
        touches_goal = addr < GOAL_AREA[1] and addr + n > GOAL_AREA[0]
        if touches_goal and self.watchdog_tripped and not (addr <= Reg.BUS_WATCHDOG < addr + n):
            return Err.DATA_RANGE
        if addr <= Reg.GOAL_POSITION < addr + n and addr + n >= Reg.GOAL_POSITION + 4:
            off = Reg.GOAL_POSITION - addr
            goal = int.from_bytes(data[off:off + 4], "little", signed=True)
            if self.t[Reg.OPERATING_MODE] == hw.Mode.POSITION and not self.get(52, 4) <= goal <= self.get(48, 4):
                return Err.DATA_LIMIT
            self.goal_writes.append(goal)
        if addr <= Reg.TORQUE_ENABLE < addr + n and data[Reg.TORQUE_ENABLE - addr] and self.hw_error:
            return Err.RESULT_FAIL  # torque cannot come back before a reboot
        self.t[addr:addr + n] = data
        return 0

    def reboot(self) -> None:
        keep = bytes(self.t[:hw.EEPROM_END])
        present = self.get(Reg.PRESENT_POSITION, 4, signed=True)
        self.t[hw.EEPROM_END:] = bytes(len(self.t) - hw.EEPROM_END)
        self.t[:hw.EEPROM_END] = keep
        self.t[Reg.STATUS_RETURN_LEVEL] = 2
        self.put(Reg.POSITION_P_GAIN, 2, 800)
        self.put(Reg.GOAL_POSITION, 4, present)
        self.put(Reg.PRESENT_POSITION, 4, present)
        self.reboots += 1


class DynamixelBus:
    """The servos on one bus; ``handle`` returns the bytes the bus sends back (possibly none)."""

    def __init__(self, servos: list[Servo]):
        self.servos = {s.id: s for s in servos}
        self.instructions = 0
        self.bad_instructions = 0

    def _by_id(self) -> dict[int, Servo]:
        return {s.id: s for s in self.servos.values()}

    def handle(self, ins: Instruction, now_s: float) -> list[tuple[Servo, bytes]]:
        self.instructions += 1
        servos = self._by_id()
        p = ins.params
        if ins.inst in (Inst.SYNC_READ, Inst.SYNC_WRITE):
            if len(p) < 4:
                self.bad_instructions += 1
                return []
            addr, n = struct.unpack_from("<HH", p)
            if ins.inst == Inst.SYNC_READ:
                out = []
                for dxl_id in p[4:]:
                    s = servos.get(dxl_id)
                    if s is None:
                        continue  # a missing servo: the host times out on it
                    s.touch(now_s)
                    if addr + n > len(s.t):
                        out.append((s, status_packet(s.id, s.error_byte(Err.DATA_LENGTH))))
                    else:
                        out.append((s, status_packet(s.id, s.error_byte(), bytes(s.t[addr:addr + n]))))
                return out
            step = 1 + n
            body = p[4:]
            if n == 0 or len(body) % step:
                self.bad_instructions += 1
                return []
            for k in range(0, len(body), step):
                s = servos.get(body[k])
                if s is not None:
                    s.touch(now_s)
                    s.write(addr, body[k + 1:k + step])
            return []
        if ins.id == BROADCAST_ID:
            if ins.inst == Inst.PING:
                out = []
                for s in sorted(servos.values(), key=lambda s: s.id):
                    s.touch(now_s)
                    out.append((s, status_packet(s.id, s.error_byte(), _ping_params(s))))
                return out
            return []  # broadcast writes etc.: not used by hand_io
        s = servos.get(ins.id)
        if s is None:
            return []
        s.touch(now_s)
        if ins.inst == Inst.PING:
            return [(s, status_packet(s.id, s.error_byte(), _ping_params(s)))]
        if ins.inst == Inst.READ:
            if len(p) != 4:
                return [(s, status_packet(s.id, s.error_byte(Err.DATA_LENGTH)))]
            addr, n = struct.unpack("<HH", p)
            if addr + n > len(s.t):
                return [(s, status_packet(s.id, s.error_byte(Err.DATA_LENGTH)))]
            return [(s, status_packet(s.id, s.error_byte(), bytes(s.t[addr:addr + n])))]
        if ins.inst == Inst.WRITE:
            if len(p) < 3:
                return [(s, status_packet(s.id, s.error_byte(Err.DATA_LENGTH)))]
            (addr,) = struct.unpack_from("<H", p)
            old_id = s.id
            err = s.write(addr, p[2:])
            return [(s, status_packet(old_id, s.error_byte(err)))]
        if ins.inst == Inst.REBOOT:
            reply = status_packet(s.id, s.error_byte())
            s.reboot()
            return [(s, reply)]
        return [(s, status_packet(s.id, s.error_byte(Err.INSTRUCTION)))]


def _ping_params(s: Servo) -> bytes:
    return struct.pack("<HB", s.get(Reg.MODEL_NUMBER, 2), s.t[Reg.FIRMWARE_VERSION])
