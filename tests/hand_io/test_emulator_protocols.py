"""The hand emulator against the real clients, over real pseudo-terminals: the unmodified
dynamixel-sdk (PortHandler, PacketHandler, GroupSyncRead/Write) on the servo bus and pyserial
with rg_common.teensy_protocol on the roller board. No mocks: the bytes are the protocols'."""

from __future__ import annotations

import sys
import time

import dynamixel_sdk as sdk
import dynamixel_sdk.port_handler as sdk_port
import numpy as np
import pytest
import serial

from rg_common import hand, hardware as hw
from rg_common import teensy_protocol as tp
from rg_common.hardware import Reg

from rg_hand_io.devices import DynamixelBus, TeensyBoard
from rg_sim.emulator.dxl_protocol import PacketParser, instruction_packet, status_packet
from rg_sim.emulator.hand import EmulatedHand

LATENCY_MS = 16
"""Generous SDK timeouts (the SDK waits latency + 2 ms + the bytes' time for a reply): the emulator
shares this process, and a loaded machine, with the client. At 4 ms replies came late often enough
on CI that the next request read the previous one's answer (a torque write's 0 for an EEPROM
write's access error)."""


@pytest.fixture(scope="module")
def emu():
    old = sys.getswitchinterval()
    sys.setswitchinterval(2e-4)
    before = sdk_port.LATENCY_TIMER
    sdk_port.LATENCY_TIMER = LATENCY_MS
    e = EmulatedHand().start()
    try:
        yield e
    finally:
        e.close()
        sdk_port.LATENCY_TIMER = before
        sys.setswitchinterval(old)


@pytest.fixture
def bus(emu):
    p = sdk.PortHandler(emu.dxl_pty.path)
    assert p.openPort() and p.setBaudRate(4_000_000)
    p.ser.timeout = 0.0005
    try:
        yield p, sdk.PacketHandler(2.0)
    finally:
        p.closePort()


def _retry(fn, *a, tries=5):
    for _ in range(tries):
        out = fn(*a)
        res = out[-2] if isinstance(out, tuple) and len(out) == 3 else out[0] if isinstance(out, tuple) else out
        if res == sdk.COMM_SUCCESS:
            return out
    return out


def test_parser_and_status_packets_round_trip_with_stuffing():
    p = PacketParser()
    params = bytes([116, 0, 0xFF, 0xFF, 0xFD, 0x00])
    got = p.feed(b"\x00\x11" + instruction_packet(3, 0x03, params) + instruction_packet(4, 0x01)[:-1] + b"\x00")
    assert [(i.id, i.inst, i.params) for i in got] == [(3, 0x03, params)]
    assert p.crc_errors == 1
    assert status_packet(1, 0, b"\xff\xff\xfd").count(b"\xfd\xfd") == 1


def test_ping_model_and_broadcast(emu, bus):
    port, ph = bus
    for s in hw.HardwareConfig().dynamixel.servos:
        model, res, err = _retry(ph.ping, port, s.id)
        assert res == sdk.COMM_SUCCESS and model == hw.XM430_W350_MODEL
    assert ph.ping(port, 42)[1] == sdk.COMM_RX_TIMEOUT
    data, res = ph.broadcastPing(port)
    assert res == sdk.COMM_SUCCESS and sorted(data) == [1, 2, 3, 4]


def test_eeprom_locked_under_torque_and_goal_moves_the_joint(emu, bus):
    port, ph = bus
    res, err = _retry(ph.write1ByteTxRx, port, 1, Reg.TORQUE_ENABLE, 1)
    res, err = _retry(ph.write1ByteTxRx, port, 1, Reg.RETURN_DELAY_TIME, 0)
    assert res == sdk.COMM_SUCCESS and err == 7  # access error: EEPROM with torque on
    cfg = hw.HardwareConfig()
    a = cfg.servo("A_base")
    goal = hw.joint_to_ticks(a, 0.15)
    sw = sdk.GroupSyncWrite(port, ph, Reg.GOAL_POSITION, 4)
    sw.addParam(1, goal.to_bytes(4, "little"))
    assert sw.txPacket() == sdk.COMM_SUCCESS
    sr = sdk.GroupSyncRead(port, ph, hw.SYNC_READ_START, hw.SYNC_READ_LENGTH)
    for i in (1, 2, 3, 4):
        sr.addParam(i)
    deadline = time.monotonic() + 3.0
    while time.monotonic() < deadline:
        if sr.txRxPacket() == sdk.COMM_SUCCESS and abs(sr.getData(1, Reg.PRESENT_POSITION, 4) - goal) <= 3:
            break
        time.sleep(0.01)
    assert sr.getData(1, Reg.GOAL_POSITION, 4) == goal
    assert abs(sr.getData(1, Reg.PRESENT_POSITION, 4) - goal) <= 3
    assert emu.joint_state()[0][hand.JOINT_INDEX["A_base"]] == pytest.approx(0.15, abs=0.01)


def test_bus_watchdog_trips_and_locks_goals_until_cleared(emu, bus):
    port, ph = bus
    _retry(ph.write1ByteTxRx, port, 2, Reg.TORQUE_ENABLE, 1)
    assert _retry(ph.write1ByteTxRx, port, 2, Reg.BUS_WATCHDOG, 2)[0] == sdk.COMM_SUCCESS  # 40 ms
    time.sleep(0.15)
    servo = emu.servos["B_base"]
    assert servo.watchdog_tripped and servo.watchdog_trips
    res, err = _retry(ph.write4ByteTxRx, port, 2, Reg.GOAL_POSITION, 2100)
    assert res == sdk.COMM_SUCCESS and err == 4  # goals refused while tripped
    assert _retry(ph.write1ByteTxRx, port, 2, Reg.BUS_WATCHDOG, 0)[0] == sdk.COMM_SUCCESS
    res, err = _retry(ph.write4ByteTxRx, port, 2, Reg.GOAL_POSITION, 2100)
    assert res == sdk.COMM_SUCCESS and err == 0


def test_hardware_error_alert_and_reboot(emu, bus):
    port, ph = bus
    emu.overload("C_base")
    model, res, err = _retry(ph.ping, port, 3)
    assert res == sdk.COMM_SUCCESS and err & 0x80  # alert bit
    value, res, err = _retry(ph.read1ByteTxRx, port, 3, Reg.HARDWARE_ERROR_STATUS)
    assert value == hw.HwError.OVERLOAD and hw.hw_error_names(value) == ["overload"]
    assert _retry(ph.write1ByteTxRx, port, 3, Reg.TORQUE_ENABLE, 1)[1] == 0x81  # alert + result fail until reboot
    assert _retry(ph.reboot, port, 3)[0] == sdk.COMM_SUCCESS
    # as a client of a real servo would, poll after the reboot (once, on a loaded CI machine, the
    # first read after it returned 81: a reply out of step with its request); a reboot that does
    # not clear the error still fails: the register keeps reading 0x20
    deadline = time.monotonic() + 1.0
    while True:
        value, res, err = _retry(ph.read1ByteTxRx, port, 3, Reg.HARDWARE_ERROR_STATUS)
        if (res == sdk.COMM_SUCCESS and value == 0 and not err & 0x80) or time.monotonic() > deadline:
            break
        time.sleep(0.02)
    assert res == sdk.COMM_SUCCESS and value == 0 and not err & 0x80


def test_hand_io_bus_configures_and_reads(emu):
    cfg = hw.HardwareConfig().with_ports(emu.dxl_pty.path)
    cfg = hw.replace(cfg, dynamixel=hw.replace(cfg.dynamixel, latency_timer_ms=LATENCY_MS))
    b = DynamixelBus(cfg)
    b.open()
    try:
        b.configure()
        for s in emu.servos.values():
            # armed with 80 ms; on a loaded machine more than 80 ms may pass between configure's
            # last packet to a servo and this check, and the armed watchdog then trips (0xFF,
            # which only an armed watchdog does)
            assert s.torque and s.t[Reg.BUS_WATCHDOG] in (cfg.dynamixel.bus_watchdog_ms // 20, 0xFF)
            assert s.t[Reg.RETURN_DELAY_TIME] == 0
        r = None
        for _ in range(5):
            r = b.read()
            if r:
                break
        assert r is not None and set(r) == set(hw.SERVO_JOINTS)
        assert b.read_hw_errors() in ({j: 0 for j in hw.SERVO_JOINTS}, None)
    finally:
        b.torque_off()
        b.close()
    assert not any(s.torque for s in emu.servos.values())


def _frames(ser: serial.Serial, reader: tp.FrameReader, timeout_s: float = 0.5) -> list:
    deadline = time.monotonic() + timeout_s
    out = []
    while time.monotonic() < deadline and not out:
        ser.timeout = 0.02
        out += [tp.parse(f) for f in reader.feed(ser.read(4096)) if isinstance(f, tp.Frame)]
    return out


def test_teensy_link_over_pyserial(emu):
    ser = serial.Serial(emu.teensy_pty.path, 12_000_000, timeout=0.05)
    reader = tp.FrameReader()
    try:
        ser.write(tp.encode(tp.Hello(1, 100), 1))
        (ack,) = _frames(ser, reader)
        assert isinstance(ack, tp.HelloAck) and ack.n_channels == 8
        k = tp.CHANNEL_NAMES.index("B_pivot")
        before = list(emu.teensy.target)
        # a frame with a bad CRC: counted, answered with ERROR, nothing moves
        target = list(before)
        target[k] = 1.0
        raw = tp.HEADER.pack(tp.MsgType.TARGETS, 2) + tp.Targets(tuple(target)).pack()
        raw += tp.CRC.pack(tp.crc16(raw) ^ 0x0101)
        ser.write(tp.cobs_encode(raw) + b"\x00")
        (err,) = _frames(ser, reader)
        assert isinstance(err, tp.Error) and err.code == tp.ErrorCode.BAD_CRC
        assert emu.teensy.target == before
        ser.write(tp.encode(tp.Targets(tuple(target)), 3))
        (st,) = _frames(ser, reader)
        assert isinstance(st, tp.State) and st.ack_seq == 3 and st.target[k] == pytest.approx(1.0)
        ser.write(tp.encode(tp.Targets(tuple(before)), 3))  # out of order
        (err,) = _frames(ser, reader)
        assert isinstance(err, tp.Error) and err.code == tp.ErrorCode.OUT_OF_ORDER
        time.sleep(0.4)
        assert emu.joint_state()[0][hand.JOINT_INDEX["B_pivot"]] == pytest.approx(1.0, abs=0.05)
        time.sleep(0.2)  # silence: the board's watchdog holds
        ser.write(tp.encode(tp.Heartbeat(), 4))
        assert emu.teensy.watchdog_trips
    finally:
        ser.close()


def test_teensy_board_class_handshake(emu):
    cfg = hw.HardwareConfig().with_ports(teensy=emu.teensy_pty.path)
    cfg = hw.replace(cfg, teensy=hw.replace(cfg.teensy, reply_timeout_ms=20.0))
    b = TeensyBoard(cfg)
    try:
        ack = b.open()
        assert ack.version == tp.PROTOCOL_VERSION
        states = [b.exchange(None, False) for _ in range(20)]
        assert sum(s is not None for s in states) >= 18
        s = next(s for s in states if s is not None)
        assert np.all(np.isfinite(s.position)) and not s.status & tp.Status.NOT_CONFIGURED
        held = b.exchange(None, True)
        assert held is None or held.status & tp.Status.HOLD
    finally:
        b.close()
