"""hand_io's shell: the device cycle and its Zenoh wiring.

One cycle (at most ``loop.rate_hz``): the follower decides the targets; the Teensy gets them
(TARGETS; HEARTBEAT when no command is being followed; the HOLD flag under e-stop) and answers
STATE; the servos get a GroupSyncWrite of the goals (only when they change) and a
GroupSyncRead of goal/current/velocity/position. When both answered, ``state/rollers`` is
published with the stamp of that read; a cycle with a missing or corrupt answer publishes
nothing (no stale state is ever sent as fresh). Every ``hw_error_poll_cycles`` the Hardware
Error Status is read.

Faults: a device without a good answer for ``loop.fault_after_s``, a servo hardware error
that the reboot policy does not clear, a Teensy FAULT bit: hand_io withdraws its liveliness
token (the controller then sees no hand backend), says why on ``event/hand_io/log``, and
tries to reconnect every ``RECONNECT_S`` (torque is left as it is: the servos' Bus Watchdog
and the board's watchdog stop the motors; torque goes off when hand_io exits).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from rg_common import hardware as hw, keys
from rg_common import teensy_protocol as tp
from rg_common.hardware import HardwareConfig
from rg_common.messages import JointCommand, RollerState, StopCommand
from rg_common.runtime import ServiceNode

from .core import CommandFollower, RebootPolicy, assemble, channel_targets, servo_goals
from .devices import DeviceError, DynamixelBus, MotorBus, RollerBoard, TeensyBoard

log = logging.getLogger("rg.hand_io")
SERVICE = "hand_io"
RECONNECT_S = 0.5
REFUSED_LOG_INTERVAL_S = 2.0
STATS_LOG_INTERVAL_S = 10.0


@dataclass
class Stats:
    cycles: int = 0
    published: int = 0
    dxl_failures: int = 0
    teensy_failures: int = 0
    goal_writes: int = 0
    faults: int = 0
    reboots: int = 0
    watchdog_rearms: int = 0

    def line(self) -> str:
        return ", ".join(f"{k} {v}" for k, v in self.__dict__.items())


class HandIo:
    def __init__(self, node: ServiceNode, cfg: HardwareConfig, bus: MotorBus | None = None, board: RollerBoard | None = None,
                 clock: Callable[[], float] = time.monotonic, wall: Callable[[], float] = time.time,
                 start_timeout_s: float = 10.0):
        self.node = node
        self.cfg = cfg
        self.bus = bus if bus is not None else DynamixelBus(cfg)
        self.board = board if board is not None else TeensyBoard(cfg)
        self.clock = clock
        self.wall = wall
        self.follower = CommandFollower(cfg)
        self.start_timeout_s = start_timeout_s
        """Give up (exit code 3) when the hand has never answered for this long."""
        self.ever_connected = False
        self.gave_up = ""
        self.lock = threading.Lock()
        self.stats = Stats()
        self.policy = RebootPolicy(cfg.dynamixel.reboot_on_error, cfg.dynamixel.reboot_window_s, {})
        self.healthy = False
        self.fault_reason = ""
        self.measured: np.ndarray | None = None
        self._last_goals: dict[str, int] | None = None
        self._last_refused_log = -1e9
        self._stop_pending: StopCommand | None = None
        h = node.hand
        self.pub = node.publisher(keys.state_rollers(h), express=True)
        node.subscribe(keys.cmd_joints(h), JointCommand, self.on_command)
        node.subscribe(keys.cmd_stop(h), StopCommand, self.on_stop)

    # ------------------------------------------------------------ inputs (Zenoh threads: quick)
    def on_command(self, msg: JointCommand, _key: str = "") -> None:
        with self.lock:
            why = self.follower.command(msg.names, msg.position, self.clock())
        if why and self.clock() - self._last_refused_log > REFUSED_LOG_INTERVAL_S:
            self._last_refused_log = self.clock()
            self.node.log_event("warning", f"refused cmd/joints: {why} ({self.follower.refused} refused so far)")

    def on_stop(self, msg: StopCommand, _key: str = "") -> None:
        with self.lock:
            self._stop_pending = msg

    def _apply_stop(self) -> None:
        with self.lock:
            msg, self._stop_pending = self._stop_pending, None
            if msg is None:
                return
            if msg.action == "stop":
                if self.measured is not None:
                    self.follower.stop(self.measured, msg.reason)
                else:
                    self.follower.stopped, self.follower.stop_reason = True, msg.reason
            else:
                self.follower.resume()
        self.node.log_event("warning" if msg.action == "stop" else "info",
                            f"e-stop: {msg.action}" + (f" ({msg.reason})" if msg.reason else ""))

    # ------------------------------------------------------------ devices
    def connect(self) -> None:
        """Open and configure both devices (raises DeviceError)."""
        self.bus.open()
        self.bus.configure(on_hw_error=lambda joint, bits: self._apply_reboot_policy(joint, bits, self.clock()))
        ack = self.board.open()
        log.info("Teensy: protocol %d, firmware %d.%d, %d channels, watchdog %d ms", ack.version, ack.fw_major,
                 ack.fw_minor, ack.n_channels, ack.watchdog_ms)
        self._last_goals = None

    def disconnect(self, torque_off: bool) -> None:
        if torque_off:
            try:
                self.bus.torque_off()
            except Exception as e:  # the port may be gone already
                log.warning("torque off failed: %s", e)
        for dev in (self.board, self.bus):
            try:
                dev.close()
            except Exception:
                pass

    def _set_healthy(self, ok: bool, reason: str = "") -> None:
        if ok and not self.healthy:
            self.healthy = True
            self.fault_reason = ""
            self.node.announce()
            self.node.log_event("info", "hand ready: servos and roller board answering")
        elif not ok and self.healthy:
            self.healthy = False
            self.fault_reason = reason
            self.stats.faults += 1
            self.node.withdraw()
            self.node.log_event("error", f"hand unusable: {reason}")

    # ------------------------------------------------------------ one cycle
    def cycle(self, now: float) -> bool:
        """One exchange with both devices; True when a state was published."""
        self.stats.cycles += 1
        self._apply_stop()
        with self.lock:
            device_targets = None if self.measured is None else self._device_targets
            decision = self.follower.step(now, device_targets)
            stopped = self.follower.stopped
        targets = decision.targets
        board_targets = channel_targets(self.cfg, targets) if (decision.commanding and targets is not None) else None
        board_state = self.board.exchange(board_targets, hold=stopped)
        if board_state is None:
            self.stats.teensy_failures += 1
        if targets is not None and (decision.commanding or stopped):
            goals = servo_goals(self.cfg, targets)
            if goals != self._last_goals and self.bus.write_goals(goals):
                self._last_goals = goals
                self.stats.goal_writes += 1
        readings = self.bus.read()
        stamp = self.wall()
        if readings is None:
            self.stats.dxl_failures += 1
        if readings is None or board_state is None:
            return False
        self._last_good = now
        if self._last_goals is not None and decision.commanding:
            self._check_goals_taken(readings)
        jv = assemble(self.cfg, readings, board_state)
        with self.lock:
            self.measured = jv.position
            self._device_targets = jv.target
        if board_state.status & tp.Status.FAULT:
            raise DeviceError("roller board reports a motor driver fault")
        self.pub.put(RollerState(stamp_s=stamp, position=tuple(jv.position.tolist()), velocity=tuple(jv.velocity.tolist()),
                                 effort=tuple(jv.effort.tolist()), target=tuple(jv.target.tolist())))
        self.stats.published += 1
        return True

    def _check_goals_taken(self, readings) -> None:
        """A servo whose Goal Position is not what was written last refuses goals: its Bus
        Watchdog tripped (hand_io was silent longer than bus_watchdog_ms, e.g. a stalled
        machine). Re-arm it and write the goals again."""
        for joint, r in readings.items():
            if r.goal_ticks != self._last_goals[joint] and self.bus.rearm_watchdog(joint):
                self.stats.watchdog_rearms += 1
                self.node.log_event("warning", f"{joint}: Bus Watchdog had tripped (no packet for "
                                               f"{self.cfg.dynamixel.bus_watchdog_ms} ms): re-armed")
                self._last_goals = None
                return

    def _apply_reboot_policy(self, joint: str, bits: int, now: float) -> None:
        """Say that ``joint`` is rebooted for ``bits``, or raise DeviceError when the policy
        refuses (a second error within its window). Run-time polls and the check at (re)connect
        go through here alike: a reconnect does not reset the policy."""
        names = hw.hw_error_names(bits)
        if self.policy.decide(joint, now) == "fault":
            raise DeviceError(f"{joint}: hardware error {names} again within {self.policy.window_s} s "
                              "(torque stays off; fix the cause, then restart hand_io)")
        self.node.log_event("warning", f"{joint}: hardware error {names}: rebooting it (policy: once per "
                                       f"{self.policy.window_s} s)")

    def check_hw_errors(self, now: float) -> None:
        errors = self.bus.read_hw_errors()
        if errors is None:
            return
        seen, self._hw_seen = self._hw_seen, errors
        for joint, bits in errors.items():
            # a real error stays until a reboot: act on it when two polls in a row agree (a late
            # status packet of another instruction can pass for one poll's answer)
            if not bits or seen.get(joint) != bits:
                continue
            self._apply_reboot_policy(joint, bits, now)
            self.bus.reboot(joint)
            self.bus.hold(joint)
            self._hw_seen = {}
            self.stats.reboots += 1
            self._last_goals = None

    _device_targets: np.ndarray | None = None
    _hw_seen: dict[str, int] = {}
    _last_good: float = 0.0

    def run(self) -> None:
        """Connect, cycle until the node stops, reconnect after faults; torque off at the end."""
        period = 1.0 / self.cfg.loop.rate_hz
        connected = False
        next_stats = self.clock() + STATS_LOG_INTERVAL_S
        started = self.clock()
        try:
            while not self.node.stopping:
                if not connected:
                    try:
                        self.connect()
                        connected = True
                        self.ever_connected = True
                        self._last_good = self.clock()
                    except DeviceError as e:
                        if not self.ever_connected and self.clock() - started > self.start_timeout_s:
                            self.gave_up = f"no hand after {self.start_timeout_s:.0f} s: {e}"
                            self.node.log_event("error", self.gave_up)
                            return
                        self._set_healthy(False, str(e))
                        if self.stats.cycles == 0 and not self.fault_reason:
                            self.node.log_event("error", f"cannot start: {e}")
                        self.fault_reason = self.fault_reason or str(e)
                        log.warning("devices: %s (retrying in %.1f s)", e, RECONNECT_S)
                        self.disconnect(torque_off=False)
                        self.node.wait(RECONNECT_S)
                        continue
                t0 = self.clock()
                try:
                    if self.cycle(t0):
                        self._set_healthy(True)
                        # only after a complete read: no late answer of a failed one is in flight
                        if self.stats.cycles % self.cfg.dynamixel.hw_error_poll_cycles == 0:
                            self.check_hw_errors(t0)
                    elif t0 - self._last_good > self.cfg.loop.fault_after_s:
                        raise DeviceError(f"no good answer for {t0 - self._last_good:.2f} s "
                                          f"(servo reads failed {self.stats.dxl_failures}, board {self.stats.teensy_failures})")
                except DeviceError as e:
                    self._set_healthy(False, str(e))
                    log.error("fault: %s", e)
                    # torque stays as it is: a servo that hears nothing stops by its Bus Watchdog, and
                    # the reconnect (a warm start) carries on from the goals it holds; a servo whose
                    # hardware error persists has its torque off already
                    self.disconnect(torque_off=False)
                    connected = False
                    self.node.wait(RECONNECT_S)
                    continue
                if t0 > next_stats:
                    next_stats = t0 + STATS_LOG_INTERVAL_S
                    log.info("stats: %s", self.stats.line())
                wait = t0 + period - self.clock()
                if wait > 0:
                    time.sleep(wait)
        finally:
            self.disconnect(torque_off=True)
            log.info("final stats: %s", self.stats.line())


def run(node: ServiceNode, cfg: HardwareConfig, start_timeout_s: float = 10.0) -> str:
    """The service body: liveliness comes and goes with the hand's health (not at start).
    Returns why it gave up ("" when it was stopped)."""
    app = HandIo(node, cfg, start_timeout_s=start_timeout_s)
    app.run()
    if app.gave_up:
        node.stop_event.set()
    return app.gave_up
