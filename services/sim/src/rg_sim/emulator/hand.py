"""The emulated hand: a MuJoCo :class:`~rg_sim.sim.HandSim` behind two pseudo-terminals that
speak the real byte protocols (Dynamixel Protocol 2.0 for the finger bases and the palm
servo, the Teensy frame protocol for the pivots and rollers).

Threads: one physics thread steps the sim in real time in chunks of ``chunk_s`` (applying the
servos' goals and the board's targets before each chunk, writing the present values after
it, checking both watchdogs); one I/O thread per pseudo-terminal parses requests and answers
them after the modelled wire time (bytes x 10 / baud, plus the servo's Return Delay Time).

The calibration is the hand_io config's (:mod:`rg_common.hardware`): the emulated hand *is*
a hand whose servo zeros, signs and channel offsets are the ones in that file.

Faults on request (:class:`Faults`): a share of replies dropped, a share sent with a broken
CRC, a servo overloaded (Hardware Error Status 0x20: torque off until a reboot), the Teensy
unplugged (no answers).

Torque off cannot make a MuJoCo position actuator limp; an emulated joint with torque off
holds where it is (its target follows its position).
"""

from __future__ import annotations

import logging
import os
import random
import select
import termios
import threading
import time
import tty
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rg_common import hand, hardware as hw
from rg_common import teensy_protocol as tp
from rg_common.geometry import Pose

from ..sim import GraspResult, HandSim
from .dxl_protocol import PacketParser
from .dxl_servo import DynamixelBus, Servo
from .teensy_device import TeensyDevice

log = logging.getLogger("rg.emulator")

CHUNK_S = 0.002
"""Physics chunk between two updates of the registers (10 steps of 0.2 ms)."""
USB_FULL_SPEED_BPS = 12_000_000
TEENSY_TURNAROUND_S = 50e-6
"""The board answers from its main loop: a few tens of microseconds."""
SPIN_BELOW_S = 0.0003
"""Shorter waits are not slept (the scheduler's granularity is coarser)."""
SERVO_INDEX = {j: hand.JOINT_INDEX[j] for j in hw.SERVO_JOINTS}
CHANNEL_INDEX = [hand.JOINT_INDEX[n] for n in tp.CHANNEL_NAMES]


@dataclass
class Faults:
    drop_rate: float = 0.0
    """Share of replies (both links) not sent."""
    crc_error_rate: float = 0.0
    """Share of replies sent with a corrupted checksum."""
    teensy_unplugged: bool = False
    seed: int = 0
    rng: random.Random = field(default_factory=random.Random, repr=False)

    def __post_init__(self):
        self.rng.seed(self.seed)

    def mangle(self, reply: bytes) -> bytes | None:
        r = self.rng.random()
        if r < self.drop_rate:
            return None
        if r < self.drop_rate + self.crc_error_rate and len(reply) > 3:
            b = bytearray(reply)
            i = len(b) - 2 if b[-1] != 0 else len(b) - 3  # Teensy frames end in 0x00: keep the delimiter
            b[i] ^= 0x5A
            if b[i] == 0 and b[-1] == 0:
                b[i] = 0x01
            return bytes(b)
        return reply


class Pty:
    """A pseudo-terminal pair; ``path`` is what a client opens (a symlink when ``link`` is given)."""

    def __init__(self, link: str | None = None):
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        attrs = termios.tcgetattr(self.slave)
        attrs[3] &= ~termios.ECHO
        termios.tcsetattr(self.slave, termios.TCSANOW, attrs)
        self.device = os.ttyname(self.slave)
        self.link = link
        if link:
            p = Path(link)
            p.parent.mkdir(parents=True, exist_ok=True)
            if p.is_symlink() or p.exists():
                p.unlink()
            p.symlink_to(self.device)
        self.path = link or self.device

    def close(self) -> None:
        if self.link:
            try:
                if Path(self.link).is_symlink():
                    Path(self.link).unlink()
            except OSError:
                pass
        for fd in (self.master, self.slave):
            try:
                os.close(fd)
            except OSError:
                pass


class EmulatedHand:
    def __init__(self, object_name: str = "cube", config: hw.HardwareConfig = hw.HardwareConfig(),
                 dynamixel_link: str | None = None, teensy_link: str | None = None, faults: Faults | None = None,
                 boot_torque: bool = True, initial_pose: Pose | None = None, seed: int = 0,
                 on_chunk: Callable[["EmulatedHand"], None] | None = None):
        self.cfg = config
        self.faults = faults or Faults()
        self.lock = threading.Lock()
        """Guards the devices' registers (the I/O threads answer under it, never waiting for physics)."""
        self.sim_lock = threading.Lock()
        """Guards the MuJoCo model (physics chunks, resets)."""
        self.sim = HandSim(object_name)
        self.baud = config.dynamixel.baud
        self.servos = {s.joint: Servo(s.id, self.baud, boot_torque) for s in config.dynamixel.servos}
        self.bus = DynamixelBus(list(self.servos.values()))
        limits = [(hand.joint(n).lower, hand.joint(n).upper) for n in tp.CHANNEL_NAMES]
        self.teensy = TeensyDevice([tuple(sorted((hw.joint_to_channel(c, lo), hw.joint_to_channel(c, hi))))
                                    for c, (lo, hi) in zip(config.teensy.channels, limits)])
        self.on_chunk = on_chunk
        self.stop_event = threading.Event()
        self.threads: list[threading.Thread] = []
        self.dxl_pty = Pty(dynamixel_link)
        self.teensy_pty = Pty(teensy_link)
        self.parser = PacketParser()
        self.chunks = 0
        self.replies = {"dynamixel": 0, "teensy": 0, "dropped": 0, "corrupted": 0}
        self.last_reset: GraspResult = self.sim.reset(object_name, initial_pose or Pose.identity(), seed)
        self._sync_registers_from_sim(now_s=time.monotonic())

    # ------------------------------------------------------------ mapping
    def _sync_registers_from_sim(self, now_s: float) -> None:
        """Goals and targets := the sim's targets (after a reset); presents := the sim's state."""
        q_target = self.sim.targets()
        for joint, s in self.servos.items():
            sc = self.cfg.servo(joint)
            s.put(hw.Reg.GOAL_POSITION, 4, hw.joint_to_ticks(sc, float(q_target[SERVO_INDEX[joint]])))
        self.teensy.target = [hw.joint_to_channel(c, float(q_target[i]))
                              for c, i in zip(self.cfg.teensy.channels, CHANNEL_INDEX)]
        self._write_presents(now_s)

    def _write_presents(self, now_s: float, q=None, qd=None, eff=None) -> None:
        if q is None:
            q, qd, eff = self.sim.joint_positions(), self.sim.joint_velocities(), self.sim.joint_efforts()
        for joint, s in self.servos.items():
            sc = self.cfg.servo(joint)
            i = SERVO_INDEX[joint]
            s.set_present(hw.joint_to_ticks(sc, float(q[i])), hw.joint_velocity_to_raw(sc, float(qd[i]), float(q[i])),
                          hw.effort_to_current(sc, float(eff[i])))
        chans = self.cfg.teensy.channels
        self.teensy.control([hw.joint_to_channel(c, float(q[i])) for c, i in zip(chans, CHANNEL_INDEX)],
                            [c.sign * float(qd[i]) for c, i in zip(chans, CHANNEL_INDEX)], now_s)

    def _goal_targets(self, q: np.ndarray, pos: np.ndarray) -> np.ndarray:
        """The joint targets the devices' registers ask for (under ``lock``)."""
        for joint, s in self.servos.items():
            i = SERVO_INDEX[joint]
            if s.torque:
                q[i] = hw.ticks_to_joint(self.cfg.servo(joint), s.goal_ticks())
            else:
                q[i] = pos[i]
        for c, i, v in zip(self.cfg.teensy.channels, CHANNEL_INDEX, self.teensy.target):
            q[i] = hw.channel_to_joint(c, v)
        return q

    # ------------------------------------------------------------ physics
    def physics_step(self, now_s: float) -> None:
        """One chunk: goals in, physics, presents out, watchdogs."""
        with self.sim_lock:
            q, pos = self.sim.targets(), self.sim.joint_positions()
            with self.lock:
                for s in self.servos.values():
                    s.tick(now_s)
                q = self._goal_targets(q, pos)
            self.sim.set_targets(q)
            self.sim.step(max(1, int(round(CHUNK_S / self.sim.timestep_s))))
            state = self.sim.joint_positions(), self.sim.joint_velocities(), self.sim.joint_efforts()
            with self.lock:
                self._write_presents(now_s, *state)
            self.chunks += 1
        if self.on_chunk is not None:
            self.on_chunk(self)

    def _physics_loop(self) -> None:
        anchor = time.monotonic()
        n = 0
        while not self.stop_event.is_set():
            self.physics_step(time.monotonic())
            n += 1
            wait = anchor + n * CHUNK_S - time.monotonic()
            if wait > 0:
                time.sleep(wait)
            elif wait < -0.25:  # fell far behind: stop trying to catch up
                anchor, n = time.monotonic(), 0

    def reset(self, object_name: str, pose: Pose, seed: int = 0) -> GraspResult:
        """Place and grasp (physics paused; the devices keep answering with their last values)."""
        with self.sim_lock:
            res = self.sim.reset(object_name, pose, seed)
            self.last_reset = res
            with self.lock:
                self._sync_registers_from_sim(time.monotonic())
        return res

    def object_pose(self) -> Pose:
        with self.sim_lock:
            return self.sim.object_pose()

    # ------------------------------------------------------------ wire
    def _wire_s(self, n_bytes: int, bps: float) -> float:
        return n_bytes * 10.0 / bps

    def _send(self, fd: int, reply: bytes, due: float, link: str) -> None:
        out = self.faults.mangle(reply)
        if out is None:
            self.replies["dropped"] += 1
            return
        if out != reply:
            self.replies["corrupted"] += 1
        wait = due - time.monotonic()
        if wait > SPIN_BELOW_S:
            time.sleep(wait)
        try:
            os.write(fd, out)
        except OSError:
            return
        self.replies[link] += 1

    def _reads(self, fd: int):
        """The bytes arriving on a pseudo-terminal's master, chunk by chunk, until stopped."""
        while not self.stop_event.is_set():
            r, _, _ = select.select([fd], [], [], 0.05)
            if not r:
                continue
            try:
                yield os.read(fd, 4096)
            except OSError:
                time.sleep(0.01)

    def _dxl_loop(self) -> None:
        fd = self.dxl_pty.master
        for data in self._reads(fd):
            arrived = time.monotonic()
            due = arrived + self._wire_s(len(data), self.baud)
            for ins in self.parser.feed(data):
                with self.lock:
                    replies = self.bus.handle(ins, arrived)
                for servo, pkt in replies:
                    due += servo.return_delay_s + self._wire_s(len(pkt), self.baud)
                    self._send(fd, pkt, due, "dynamixel")

    def _teensy_loop(self) -> None:
        fd = self.teensy_pty.master
        for data in self._reads(fd):
            if self.faults.teensy_unplugged:
                continue
            now = time.monotonic()
            with self.lock:
                reply = self.teensy.receive(data, now)
            if reply:
                # one reply frame per request frame: mangle each separately
                for frame in reply.split(b"\x00")[:-1]:
                    pkt = frame + b"\x00"
                    self._send(fd, pkt, now + TEENSY_TURNAROUND_S + self._wire_s(len(pkt), USB_FULL_SPEED_BPS), "teensy")

    # ------------------------------------------------------------ lifecycle
    def start(self) -> "EmulatedHand":
        for target, name in ((self._physics_loop, "physics"), (self._dxl_loop, "dynamixel"), (self._teensy_loop, "teensy")):
            t = threading.Thread(target=target, name=f"emulator-{name}", daemon=True)
            t.start()
            self.threads.append(t)
        return self

    def close(self) -> None:
        self.stop_event.set()
        for t in self.threads:
            t.join(timeout=1.0)
        self.dxl_pty.close()
        self.teensy_pty.close()

    def __enter__(self) -> "EmulatedHand":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------ faults
    def overload(self, joint: str) -> None:
        with self.lock:
            self.servos[joint].inject_error(hw.HwError.OVERLOAD)

    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        with self.sim_lock:
            return self.sim.joint_positions(), self.sim.joint_velocities()
