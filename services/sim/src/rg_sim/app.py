"""Wiring of the sim service: Zenoh keys around a :class:`rg_sim.sim.HandSim`.

Reads ``cmd/joints`` (JointCommand) and ``cmd/stop`` (StopCommand: ``stop`` holds every joint
where it is and drops joint commands until ``resume``, as hand_io does) and answers ``srv/sim/reset`` (ResetRequest ->
ResetReply); publishes ``state/rollers`` (RollerState), the true object pose on
``state/sim/object_pose_truth`` and, without a tracker, on ``state/object_pose``.

Time: one sim thread steps physics in chunks of ``1 / state_rate_hz`` simulated seconds and
publishes after each chunk; it paces itself so that simulated time runs ``rate_factor`` times
as fast as the wall clock (``rate_factor = 0``: as fast as possible). ``stamp_s`` (the stack's one
clock, ``rg_common.clock``) is the wall clock's epoch at start plus the service clock, which advances with every physics chunk and,
during a reset (which places the object and settles it faster than real time), by the wall
time the reset took (times ``rate_factor``), so stamps track the wall clock in real-time mode.
"""

from __future__ import annotations

import collections
import heapq
import logging
import queue
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from rg_common import hand, keys
from rg_common.errors import MessageError
from rg_common.feasibility import require_feasible
from rg_common.geometry import Pose
from rg_common.camera import load_setup
from rg_common.messages import (CameraImage, ImuSample, JointCommand, ObjectPose, ResetReply, ResetRequest, RollerState,
                                StopCommand)
from rg_common.tags import object_tags
from rg_common.runtime import ServiceNode

from .camera import RenderConfig, Scene, TagRenderer, scene_of
from .imu import ImuConfig, SimImu
from .mjcf import DEFAULT_TIMESTEP_S
from .sim import GraspConfig, HandSim

log = logging.getLogger("rg.sim")

SERVICE = "sim"
TRUTH_SOURCE = "sim_truth"
POSE_SOURCE = "sim"
RESET_POSE_MARGIN_M = 0.03
"""A reset pose further than this outside the workspace box is rejected as out of range."""
MAX_LAG_S = 0.25
"""When the sim falls this far behind the wall clock it stops trying to catch up."""
COMMAND_QUEUE_MAX = 1024
TRACKING_MODES = ("truth", "tags-imu")


@dataclass(frozen=True)
class SimServiceConfig:
    object_name: str = "cube"
    rate_factor: float = 1.0
    """Simulated seconds per wall second; 0 runs as fast as possible."""
    state_rate_hz: float = 200.0
    publish_object_pose: bool = True
    timestep_s: float = DEFAULT_TIMESTEP_S
    seed: int = 0
    tracking: str = "truth"
    """"truth": publish the true pose on state/object_pose (unless publish_object_pose is off);
    "tags-imu": publish camera images and IMU samples for the tracker instead (never the pose)."""
    camera_rate_hz: float = 30.0
    camera_latency_s: float = 0.045
    """Exposure to publication (the render time counts towards it)."""
    imu: ImuConfig = ImuConfig()
    render: RenderConfig = RenderConfig()

    def __post_init__(self):
        if self.tracking not in TRACKING_MODES:
            raise ValueError(f"tracking must be one of {TRACKING_MODES}")
        if not (self.rate_factor >= 0 and math.isfinite(self.rate_factor)):
            raise ValueError("rate_factor must be finite and >= 0 (0: as fast as possible)")
        if not self.state_rate_hz > 0:
            raise ValueError("state_rate_hz must be positive")


class SimService:
    """The sim's shell: owns the HandSim, its lock and the service clock."""

    def __init__(self, cfg: SimServiceConfig, wall_clock: Callable[[], float] = time.time,
                 monotonic: Callable[[], float] = time.monotonic):
        self.cfg = cfg
        self._wall = wall_clock
        self._mono = monotonic
        self.sim = HandSim(cfg.object_name, timestep_s=cfg.timestep_s)
        self.lock = threading.Lock()
        self.clock_s = 0.0
        self._commands: collections.deque[JointCommand] = collections.deque(maxlen=COMMAND_QUEUE_MAX)
        self.chunk_steps = max(1, int(round(1.0 / (cfg.state_rate_hz * cfg.timestep_s))))
        self.commands_applied = 0
        self.commands_refused = 0
        """Joint commands dropped under e-stop."""
        self.stopped = False
        self._stop_pending: collections.deque[StopCommand] = collections.deque(maxlen=16)
        self.resets = 0
        self.last_reset = self.sim.reset(cfg.object_name, Pose.identity(), cfg.seed)
        if not self.last_reset.ok:
            log.warning("initial grasp of %s failed: %s", cfg.object_name, self.last_reset.reason)
        self.epoch_s = wall_clock()
        """Wall-clock time of service clock 0 (taken once the initial grasp has settled)."""

    # ------------------------------------------------------------ inputs
    def on_command(self, msg: JointCommand, _key: str = "") -> None:
        """Zenoh callback: queue only (applied by the sim thread before its next chunk)."""
        self._commands.append(msg)

    def on_stop(self, msg: StopCommand, _key: str = "") -> None:
        """Zenoh callback: queue only (applied by the sim thread before its next chunk)."""
        self._stop_pending.append(msg)

    def _apply_stop(self) -> None:
        while self._stop_pending:
            msg = self._stop_pending.popleft()
            if msg.action == "stop":
                self._commands.clear()
                if not self.stopped:  # hold: every joint servos to where it is now
                    self.sim.set_targets(self.sim.joint_positions())
                self.stopped = True
            else:
                self.stopped = False
            log.warning("e-stop: %s%s", msg.action, f" ({msg.reason})" if msg.reason else "")

    def _apply_commands(self) -> None:
        self._apply_stop()
        if self.stopped:
            self.commands_refused += len(self._commands)
            self._commands.clear()
            return
        if not self._commands:
            return
        q = self.sim.targets()
        while self._commands:
            cmd = self._commands.popleft()
            for name, p in zip(cmd.names, cmd.position):
                q[hand.JOINT_INDEX[name]] = p
            self.commands_applied += 1
        self.sim.set_targets(q)

    def on_reset(self, req: ResetRequest) -> ResetReply:
        """Query worker: place, grasp, settle; answers with the settled pose."""
        if self.stopped:
            raise MessageError("e-stop engaged: send StopCommand resume on cmd/stop before a reset", "estopped")
        if not hand.in_workspace(req.pose.position, RESET_POSE_MARGIN_M):
            raise MessageError(
                f"ResetRequest.pose.pos_m {list(req.pose.pos_m)} lies more than {RESET_POSE_MARGIN_M} m outside the workspace "
                f"box +-{list(hand.WORKSPACE_HALF_EXTENT_M)} m", "out_of_range")
        require_feasible(req.object, req.pose, "reset", workspace_margin_m=RESET_POSE_MARGIN_M)
        t0 = self._mono()
        with self.lock:
            res = self.sim.reset(req.object, req.pose, req.seed, GraspConfig())
            self._commands.clear()
            self.last_reset = res
            self.resets += 1
            elapsed = self._mono() - t0
            self.clock_s += elapsed * self.cfg.rate_factor if self.cfg.rate_factor > 0 else res_duration(GraspConfig())
        log.info("reset %s at %s: ok=%s %s", req.object, list(np.round(req.pose.pos_m, 4)), res.ok, res.reason)
        return ResetReply(ok=res.ok, pose=res.pose)

    # ------------------------------------------------------------ outputs
    def snapshot(self) -> tuple[RollerState, ObjectPose]:
        stamp = self.epoch_s + self.clock_s
        s = self.sim
        state = RollerState(stamp_s=stamp, position=tuple(s.joint_positions().tolist()),
                            velocity=tuple(s.joint_velocities().tolist()), effort=tuple(s.joint_efforts().tolist()),
                            target=tuple(s.targets().tolist()))
        pose = ObjectPose(stamp_s=stamp, pose=s.object_pose(), source=TRUTH_SOURCE, object=s.object_name)
        return state, pose

    def advance(self) -> tuple[RollerState, ObjectPose]:
        """Apply queued commands, step one chunk, return what to publish."""
        with self.lock:
            self._apply_commands()
            self.sim.step(self.chunk_steps)
            self.clock_s += self.chunk_steps * self.sim.timestep_s
            return self.snapshot()


def res_duration(cfg: GraspConfig) -> float:
    return cfg.pin_time_s + cfg.settle_time_s


class SensorPublisher:
    """The simulated camera and IMU (``--tracking tags-imu``): samples taken by the sim loop at
    their stamps, published after their latency; frames rendered and encoded on a worker
    thread (one frame in flight; a frame due while the worker is busy is skipped, as a camera
    drops frames)."""

    def __init__(self, node: ServiceNode, svc: SimService, cfg: SimServiceConfig):
        self.node, self.svc, self.cfg = node, svc, cfg
        self.rng = np.random.default_rng([cfg.seed, 15])
        self.setup = load_setup()
        self._renderers: dict[str, TagRenderer] = {}
        self._imus: dict[str, SimImu] = {}
        self.pub_image = node.publisher(keys.state_camera_image(node.hand))
        self.pub_imu = node.publisher(keys.state_imu(node.hand), express=True)
        self._imu_due: list[tuple[float, int, ImuSample]] = []
        self._seq = 0
        self._frame = 0
        self._next_exposure = -math.inf
        self._jobs: queue.Queue = queue.Queue(maxsize=1)
        self.frames_published = 0
        self.frames_skipped = 0
        self._resets_seen = svc.resets
        node.spawn(self._render_worker, "camera")

    def _imu(self) -> SimImu:
        name = self.svc.sim.object_name
        if self.svc.resets != self._resets_seen:  # the object was placed anew: no rate across the jump
            self._resets_seen = self.svc.resets
            for imu in self._imus.values():
                imu.restart()
        if name not in self._imus:  # one IMU per object (it is embedded in it)
            self._imus[name] = SimImu(self.cfg.imu, object_tags(name).imu_pose.quat, self.rng)
        return self._imus[name]

    def after_chunk(self, stamp: float, scene: Scene) -> None:
        imu = self._imu()
        if imu.due(stamp):
            r = imu.sample(stamp, scene.object_pose.quat)
            if r is not None:
                msg = ImuSample(r.stamp_s, tuple(float(x) for x in r.gyro_rad_s), self._seq, tuple(float(x) for x in r.quat_wxyz))
                heapq.heappush(self._imu_due, (r.arrival_s, self._seq, msg))
                self._seq += 1
        while self._imu_due and self._imu_due[0][0] <= stamp:
            self.pub_imu.put(heapq.heappop(self._imu_due)[2])
        if stamp >= self._next_exposure:
            period = 1.0 / self.cfg.camera_rate_hz
            self._next_exposure = max(self._next_exposure + period, stamp + 0.5 * period)
            try:
                self._jobs.put_nowait((stamp, self.svc.sim.object_name, scene, time.monotonic()))
            except queue.Full:
                self.frames_skipped += 1

    def _render_worker(self) -> None:
        k = self.setup.intrinsics
        while not self.node.stopping:
            try:
                stamp, obj, scene, t_taken = self._jobs.get(timeout=0.1)
            except queue.Empty:
                continue
            if obj not in self._renderers:
                self._renderers[obj] = TagRenderer(obj, self.setup, self.cfg.render)
            data = self._renderers[obj].jpeg(scene, self.rng)
            rate = self.cfg.rate_factor or 1.0
            wait = self.cfg.camera_latency_s / rate - (time.monotonic() - t_taken)
            if wait > 0 and self.node.wait(wait):
                return
            self.pub_image.put(CameraImage(stamp, self._frame, k.width, k.height, k.fx, k.fy, k.cx, k.cy, data,
                                           dist=tuple(k.dist), camera="sim_overhead"))
            self._frame += 1
            self.frames_published += 1


def run(node: ServiceNode, cfg: SimServiceConfig) -> None:
    """Declare everything on ``node`` and run the sim loop until the node stops."""
    svc = SimService(cfg)
    node.clock = lambda: svc.epoch_s + svc.clock_s  # the sim's clock is the stack's (rg_common.clock)
    hand_id = node.hand
    pub_state = node.publisher(keys.state_rollers(hand_id), express=True)
    pub_truth = node.publisher(keys.state_object_pose_truth(hand_id))
    tags_imu = cfg.tracking == "tags-imu"
    pub_pose = node.publisher(keys.state_object_pose(hand_id)) if cfg.publish_object_pose and not tags_imu else None
    sensors = SensorPublisher(node, svc, cfg) if tags_imu else None
    node.subscribe(keys.cmd_joints(hand_id), JointCommand, svc.on_command)
    node.subscribe(keys.cmd_stop(hand_id), StopCommand, svc.on_stop)
    node.serve(keys.srv_sim_reset(hand_id), ResetRequest, svc.on_reset)
    log.info("sim: %s, timestep %.4g s, rate factor %s, state at %.0f Hz, object pose %s",
             cfg.object_name, cfg.timestep_s, cfg.rate_factor or "unlimited", cfg.state_rate_hz,
             "published" if pub_pose else ("left to the tracker: camera and IMU published" if tags_imu else "truth only"))
    node.announce()  # everything is declared: alive means ready
    anchor_mono, anchor_clock = time.monotonic(), svc.clock_s
    while not node.stopping:
        state, truth = svc.advance()
        pub_state.put(state)
        pub_truth.put(truth)
        if sensors is not None:
            with svc.lock:
                scene = scene_of(svc.sim)
            sensors.after_chunk(truth.stamp_s, scene)
        if pub_pose is not None:
            pub_pose.put(ObjectPose(truth.stamp_s, truth.pose, POSE_SOURCE, object=truth.object))
        if cfg.rate_factor > 0:
            due = anchor_mono + (svc.clock_s - anchor_clock) / cfg.rate_factor
            wait = due - time.monotonic()
            if wait > 0:
                node.wait(wait)
            elif wait < -MAX_LAG_S:
                anchor_mono, anchor_clock = time.monotonic(), svc.clock_s
