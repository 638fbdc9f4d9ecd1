"""Wiring of the hand emulator: Zenoh around an :class:`~rg_sim.emulator.hand.EmulatedHand`.

Publishes the true object pose on ``state/sim/object_pose_truth`` and (without a tracker) on
``state/object_pose``, serves ``srv/sim/reset`` like the sim, and ``srv/emulator/faults`` /
``srv/emulator/status``. It publishes no ``state/rollers``: that is hand_io's job, over the
pseudo-terminals.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass

from rg_common import hand, hardware as hw, keys
from rg_common.errors import MessageError
from rg_common.messages import EmulatorStatus, FaultRequest, ObjectPose, ResetReply, ResetRequest, StatusRequest
from rg_common.runtime import ServiceNode

from ..app import RESET_POSE_MARGIN_M
from .hand import EmulatedHand, Faults

log = logging.getLogger("rg.emulator")
SERVICE = "hand_emulator"
TRUTH_SOURCE = "emulator_truth"
POSE_SOURCE = "emulator"


@dataclass(frozen=True)
class EmulatorConfig:
    object_name: str = "cube"
    dynamixel_link: str | None = None
    teensy_link: str | None = None
    pose_rate_hz: float = 100.0
    publish_object_pose: bool = True
    boot_torque: bool = True
    seed: int = 0


class Recorder:
    """Wall-clock records of the watchdogs and every goal/target the devices accepted."""

    def __init__(self, emu: EmulatedHand):
        self.emu = emu
        self.servo_trip_s = {j: -1.0 for j in emu.servos}
        self.teensy_trip_s = -1.0
        self._seen_servo_trips = {j: 0 for j in emu.servos}
        self._seen_teensy_trips = 0
        self.mono_to_wall = time.time() - time.monotonic()

    def on_chunk(self, emu: EmulatedHand) -> None:
        for j, s in emu.servos.items():
            if len(s.watchdog_trips) > self._seen_servo_trips[j]:
                self._seen_servo_trips[j] = len(s.watchdog_trips)
                self.servo_trip_s[j] = s.watchdog_trips[-1] + self.mono_to_wall
        if len(emu.teensy.watchdog_trips) > self._seen_teensy_trips:
            self._seen_teensy_trips = len(emu.teensy.watchdog_trips)
            self.teensy_trip_s = emu.teensy.watchdog_trips[-1] + self.mono_to_wall

    def status(self) -> EmulatorStatus:
        emu = self.emu
        with emu.sim_lock:
            q, qd = emu.sim.joint_positions(), emu.sim.joint_velocities()
        with emu.lock:
            joints = list(emu.servos)
            cfg = emu.cfg
            goal_lo, goal_hi = [], []
            for j in joints:
                s = emu.servos[j]
                vals = [hw.ticks_to_joint(cfg.servo(j), t) for t in (s.goal_writes or [s.goal_ticks()])]
                goal_lo.append(min(vals))
                goal_hi.append(max(vals))
            tgts = emu.teensy.targets_received or [tuple(emu.teensy.target)]
            ch_lo, ch_hi = [], []
            for k, c in enumerate(cfg.teensy.channels):
                vals = [hw.channel_to_joint(c, t[k]) for t in tgts]
                ch_lo.append(min(vals))
                ch_hi.append(max(vals))
            last_rx = [(emu.servos[j].last_rx_s + self.mono_to_wall) if emu.servos[j].last_rx_s is not None else -1.0
                       for j in joints]
            t_rx = emu.teensy.last_rx_s + self.mono_to_wall if emu.teensy.last_rx_s is not None else -1.0
            r = emu.replies
            return EmulatorStatus(
                stamp_s=time.time(), dynamixel_replies=r["dynamixel"], teensy_replies=r["teensy"], dropped=r["dropped"],
                corrupted=r["corrupted"], servo_last_rx_s=tuple(last_rx),
                servo_watchdog_trip_s=tuple(self.servo_trip_s[j] for j in joints), teensy_last_rx_s=t_rx,
                teensy_watchdog_trip_s=self.teensy_trip_s, servo_goal_min=tuple(goal_lo), servo_goal_max=tuple(goal_hi),
                channel_target_min=tuple(_finite(ch_lo)), channel_target_max=tuple(_finite(ch_hi)),
                position=tuple(q.tolist()), velocity=tuple(qd.tolist()),
                hw_error=tuple(emu.servos[j].hw_error for j in joints), teensy_rx_errors=emu.teensy.rx_errors)


def _finite(v: list[float]) -> list[float]:
    return [x if math.isfinite(x) else math.copysign(1e300, x) for x in v]


def apply_faults(emu: EmulatedHand, req: FaultRequest) -> None:
    f = emu.faults
    f.drop_rate, f.crc_error_rate, f.teensy_unplugged = req.drop_rate, req.crc_error_rate, req.teensy_unplugged
    f.rng.seed(req.seed)
    for j in req.overload:
        emu.overload(j)
    log.info("faults now: drop %.3f, crc %.3f, teensy %s, overload %s", f.drop_rate, f.crc_error_rate,
             "unplugged" if f.teensy_unplugged else "plugged", list(req.overload) or "none")


def run(node: ServiceNode, cfg: EmulatorConfig, hw_cfg: hw.HardwareConfig, faults: Faults) -> None:
    h = node.hand
    emu = EmulatedHand(cfg.object_name, hw_cfg, cfg.dynamixel_link, cfg.teensy_link, faults, cfg.boot_torque, seed=cfg.seed)
    rec = Recorder(emu)
    emu.on_chunk = rec.on_chunk
    pub_truth = node.publisher(keys.state_object_pose_truth(h))
    pub_pose = node.publisher(keys.state_object_pose(h)) if cfg.publish_object_pose else None

    def on_reset(req: ResetRequest) -> ResetReply:
        if not hand.in_workspace(req.pose.position, RESET_POSE_MARGIN_M):
            raise MessageError(f"ResetRequest.pose.pos_m {list(req.pose.pos_m)} outside the workspace", "out_of_range")
        res = emu.reset(req.object, req.pose, req.seed)
        log.info("reset %s: ok=%s %s", req.object, res.ok, res.reason)
        return ResetReply(ok=res.ok, pose=res.pose)

    def on_faults(req: FaultRequest) -> EmulatorStatus:
        apply_faults(emu, req)
        return rec.status()

    node.serve(keys.srv_sim_reset(h), ResetRequest, on_reset)
    node.serve(keys.srv_emulator_faults(h), FaultRequest, on_faults)
    node.serve(keys.srv_emulator_status(h), StatusRequest, lambda _r: rec.status())
    emu.start()
    try:
        log.info("hand emulator: %s; Dynamixel bus on %s (%d baud), Teensy on %s", cfg.object_name, emu.dxl_pty.path,
                 emu.baud, emu.teensy_pty.path)
        print(f"dynamixel {emu.dxl_pty.path}\nteensy {emu.teensy_pty.path}", flush=True)
        node.announce()
        period = 1.0 / cfg.pose_rate_hz
        next_t = time.monotonic()
        while not node.stopping:
            stamp = time.time()
            pose = emu.object_pose()
            pub_truth.put(ObjectPose(stamp, pose, TRUTH_SOURCE, object=emu.sim.object_name))
            if pub_pose is not None:
                pub_pose.put(ObjectPose(stamp, pose, POSE_SOURCE, object=emu.sim.object_name))
            next_t += period
            wait = next_t - time.monotonic()
            if wait > 0:
                node.wait(wait)
            else:
                next_t = time.monotonic()
    finally:
        emu.close()


