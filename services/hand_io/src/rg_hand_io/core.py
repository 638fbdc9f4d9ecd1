"""hand_io's pure core: which targets the joints get this cycle, and what the state is.

No I/O, no wall clock: times come in as arguments (monotonic seconds).

:class:`CommandFollower` owns the 12 joint targets (spec order, joint units):

* a ``cmd/joints`` command sets the goal of the named joints (a subset is allowed);
* each cycle the targets move toward the goal at most ``rate_limit * dt`` (per joint kind) and
  stay inside the joint limits;
* a goal older than ``command_hold_s`` is not followed any further: every joint holds;
* while no command is being followed, the targets are the ones the devices report (so a reset
  of the emulated hand, a servo reboot or another program's move is adopted, not undone);
* e-stop: the targets become the measured positions, commands are refused until ``resume``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rg_common import hand, hardware as hw
from rg_common import teensy_protocol as tp
from rg_common.hardware import HardwareConfig

SERVO_INDEX = {j: hand.JOINT_INDEX[j] for j in hw.SERVO_JOINTS}
CHANNEL_INDEX = tuple(hand.JOINT_INDEX[n] for n in tp.CHANNEL_NAMES)
MAX_DT_FACTOR = 2.0
"""A cycle longer than this many nominal periods moves the targets as if it were this long."""


def rate_limits(cfg: HardwareConfig) -> np.ndarray:
    """Per-joint target speed limits (rad/s; the palm slide in m/s)."""
    r = cfg.loop.rate_limit
    out = np.empty(hand.N_JOINTS)
    for i, j in enumerate(hand.JOINTS):
        kind = "palm" if j.unit == "m" else j.kind.value
        out[i] = r[kind]
    return out


@dataclass
class Decision:
    targets: np.ndarray
    commanding: bool
    """True while a fresh command is being followed (the devices get new targets)."""


class CommandFollower:
    def __init__(self, cfg: HardwareConfig):
        self.hold_s = cfg.loop.command_hold_s
        self.nominal_dt = 1.0 / cfg.loop.rate_hz
        self.limits = rate_limits(cfg)
        self.targets: np.ndarray | None = None
        self.goal: np.ndarray | None = None
        self.goal_time: float = -math.inf
        self.stopped = False
        self.stop_reason = ""
        self._last_step: float | None = None
        self.refused = 0
        self.accepted = 0

    # ------------------------------------------------------------ inputs
    def command(self, names, position, now: float) -> str:
        """Take a command; returns "" when accepted, else why it was refused."""
        if self.stopped:
            self.refused += 1
            return f"e-stop active ({self.stop_reason or 'no reason given'}): send resume on cmd/stop"
        if self.targets is None:
            self.refused += 1
            return "no device state yet"
        goal = self.goal.copy() if self.goal is not None and now - self.goal_time <= self.hold_s else self.targets.copy()
        for n, p in zip(names, position):
            goal[hand.JOINT_INDEX[n]] = p
        self.goal = np.clip(goal, hand.JOINT_LOWER, hand.JOINT_UPPER)
        self.goal_time = now
        self.accepted += 1
        return ""

    def stop(self, measured: np.ndarray, reason: str) -> None:
        self.stopped = True
        self.stop_reason = reason
        self.targets = np.clip(np.asarray(measured, dtype=float), hand.JOINT_LOWER, hand.JOINT_UPPER)
        self.goal = None

    def resume(self) -> None:
        self.stopped = False
        self.stop_reason = ""
        self.goal = None

    # ------------------------------------------------------------ one cycle
    def fresh(self, now: float) -> bool:
        return self.goal is not None and not self.stopped and now - self.goal_time <= self.hold_s

    def step(self, now: float, device_targets: np.ndarray | None) -> Decision:
        """The targets for this cycle. ``device_targets``: what the devices report they servo to."""
        dt = self.nominal_dt if self._last_step is None else min(now - self._last_step, MAX_DT_FACTOR * self.nominal_dt)
        self._last_step = now
        if self.stopped:
            assert self.targets is not None
            return Decision(self.targets.copy(), False)
        if not self.fresh(now):
            self.goal = None
            if device_targets is not None:
                self.targets = np.asarray(device_targets, dtype=float).copy()
            return Decision(self.targets.copy() if self.targets is not None else None, False)
        assert self.targets is not None and self.goal is not None
        delta = np.clip(self.goal - self.targets, -self.limits * dt, self.limits * dt)
        self.targets = np.clip(self.targets + delta, hand.JOINT_LOWER, hand.JOINT_UPPER)
        return Decision(self.targets.copy(), True)


# ------------------------------------------------------------------ conversions
@dataclass(frozen=True)
class ServoReading:
    goal_ticks: int
    position_ticks: int
    velocity_raw: int
    current_raw: int


@dataclass(frozen=True)
class JointVectors:
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray
    target: np.ndarray


def assemble(cfg: HardwareConfig, servos: dict[str, ServoReading], board: tp.State) -> JointVectors:
    """Servo readings + the board's STATE -> the 12 joints (spec order, joint units)."""
    pos, vel, eff, tgt = (np.zeros(hand.N_JOINTS) for _ in range(4))
    for joint, r in servos.items():
        sc = cfg.servo(joint)
        i = SERVO_INDEX[joint]
        pos[i] = hw.ticks_to_joint(sc, r.position_ticks)
        vel[i] = hw.velocity_to_joint(sc, r.velocity_raw, r.position_ticks)
        eff[i] = hw.current_to_effort(sc, r.current_raw)
        tgt[i] = hw.ticks_to_joint(sc, r.goal_ticks)
    for k, (c, i) in enumerate(zip(cfg.teensy.channels, CHANNEL_INDEX)):
        pos[i] = hw.channel_to_joint(c, board.position[k])
        vel[i] = c.sign * board.velocity[k]
        eff[i] = c.sign * board.effort[k]
        tgt[i] = hw.channel_to_joint(c, board.target[k])
    return JointVectors(pos, vel, eff, tgt)


def servo_goals(cfg: HardwareConfig, targets: np.ndarray) -> dict[str, int]:
    return {j: hw.joint_to_ticks(cfg.servo(j), float(targets[SERVO_INDEX[j]])) for j in hw.SERVO_JOINTS}


def channel_targets(cfg: HardwareConfig, targets: np.ndarray) -> tuple[float, ...]:
    return tuple(hw.joint_to_channel(c, float(targets[i])) for c, i in zip(cfg.teensy.channels, CHANNEL_INDEX))


@dataclass
class RebootPolicy:
    """Reboot a servo once on a hardware error; a second error within ``window_s`` is a fault."""

    enabled: bool
    window_s: float
    last_reboot: dict[str, float]

    def decide(self, joint: str, now: float) -> str:
        """"reboot" or "fault"."""
        if not self.enabled:
            return "fault"
        last = self.last_reboot.get(joint)
        if last is not None and now - last < self.window_s:
            return "fault"
        self.last_reboot[joint] = now
        return "reboot"
