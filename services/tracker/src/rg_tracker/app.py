"""Tracker service: publishes the fused object pose on ``state/object_pose``.

Source ``tags-imu`` (the real hand's tracker; in sim with ``rg up --tracking tags-imu``):
camera frames (``state/camera/image``, or a ``cv2.VideoCapture`` device) and IMU samples
(``state/imu``, or a serial port) go into :class:`rg_tracker.core.pipeline.TagImuTracker`;
the fused pose goes out after every IMU sample (100 Hz with the MetaMotion or the sim's IMU),
after every frame, and at least every ``1 / min_rate_hz`` (so a stale flag reaches the
controller even when nothing arrives), with ``quality`` (sigmas, tag age, stale).

The tags found in each frame go out on ``state/camera/image/tags`` (the recorder draws them
over the image).

Threads: the Zenoh callbacks only queue (IMU samples: all of them, bounded; frames: only the
newest); one worker runs the core. Bad inputs (a corrupt JPEG, a NaN gyro sample, which the
message decoder already refuses, an unknown tag id) leave the pose unchanged and are logged
(``event/tracker/log``, at most once per ``LOG_INTERVAL_S`` for the same kind of problem).

Source ``sim-truth``: relays the simulator's ground truth (``state/sim/object_pose_truth``)
through a noise model.
"""

from __future__ import annotations

import argparse
import collections
import logging
import threading
import time

import numpy as np

from rg_common import keys
from rg_common.camera import CameraSetup, SIM_CAMERA_FILE, load_camera_pose, load_intrinsics, load_setup
from rg_common.messages import ObjectPose, PoseQuality, TagDetections
from rg_common.objects import OBJECT_NAMES
from rg_common.runtime import ServiceNode
from rg_common.tags import object_tags

from .core.fusion import FusionConfig
from .core.noise import NoiseModel, perturb
from .core.pipeline import TagImuTracker
from .devices import Camera, Frame, Imu, ImuReading, SerialImu, VideoCaptureCamera, ZenohCamera, ZenohImu

log = logging.getLogger("rg.tracker")
SOURCES = ("sim-truth", "tags-imu")
SOURCE_NAME = "tracker/tags-imu"
IMU_QUEUE_MAX = 2000
LOG_INTERVAL_S = 1.0
MIN_RATE_HZ = 30.0


def add_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--source", choices=SOURCES, default="sim-truth", help="pose source (default: %(default)s)")
    p.add_argument("--pos-noise-m", type=float, default=0.0, help="sim-truth: Gaussian position noise sigma (m)")
    p.add_argument("--rot-noise-deg", type=float, default=0.0, help="sim-truth: Gaussian rotation noise sigma (deg)")
    p.add_argument("--seed", type=int, default=0, help="sim-truth: noise RNG seed")
    g = p.add_argument_group("tags-imu")
    g.add_argument("--object", choices=OBJECT_NAMES, default="cube", help="the tracked object (its tags and IMU) (default: %(default)s)")
    g.add_argument("--camera", default="zenoh",
                   help="'zenoh' (frames on state/camera/image) or a cv2.VideoCapture device: an index or a path (default: %(default)s)")
    g.add_argument("--imu", default="zenoh", help="'zenoh' (samples on state/imu) or a serial port (default: %(default)s)")
    g.add_argument("--imu-baud", type=int, default=115200)
    g.add_argument("--camera-file", default=str(SIM_CAMERA_FILE),
                   help="intrinsics + camera pose in the grasp frame, JSON (default: the simulated overhead camera)")
    g.add_argument("--intrinsics", help="intrinsics JSON from `rg-tracker calibrate-intrinsics` (overrides --camera-file's)")
    g.add_argument("--extrinsics", help="camera pose JSON from `rg-tracker calibrate-extrinsics` (overrides --camera-file's)")
    g.add_argument("--stale-after-s", type=float, default=FusionConfig.stale_after_s,
                   help="no tag for longer than this: position flagged stale, the controller holds (default: %(default)s)")
    g.add_argument("--min-rate-hz", type=float, default=MIN_RATE_HZ, help="publish at least this often (default: %(default)s)")


class TruthRelay:
    def __init__(self, node: ServiceNode, noise: NoiseModel, seed: int):
        self.noise = noise
        self.rng = np.random.default_rng(seed)
        self.pub = node.publisher(keys.state_object_pose(node.hand))
        self.relayed = 0
        node.subscribe(keys.state_object_pose_truth(node.hand), ObjectPose, self.on_truth)

    def on_truth(self, msg: ObjectPose, _key: str) -> None:
        pose = perturb(msg.pose, self.noise, self.rng)
        self.pub.put(ObjectPose(msg.stamp_s, pose, "tracker/sim-truth", object=msg.object))
        self.relayed += 1


class TagsImuService:
    """The shell around :class:`TagImuTracker`: sources in, ``state/object_pose`` out."""

    def __init__(self, node: ServiceNode, tracker: TagImuTracker, camera: Camera, imu: Imu, min_rate_hz: float = MIN_RATE_HZ,
                 object_name: str | None = None):
        self.node, self.tracker = node, tracker
        self.object_name = object_name
        self.camera, self.imu = camera, imu
        self.min_period_s = 1.0 / min_rate_hz
        self.pub = node.publisher(keys.state_object_pose(node.hand))
        self.pub_tags = node.publisher(keys.state_camera_tags(node.hand))
        self._imu_q: collections.deque[ImuReading] = collections.deque(maxlen=IMU_QUEUE_MAX)
        self._frame: Frame | None = None
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._last_log: dict[str, float] = {}
        self.published = 0
        self.frames = 0
        self.last_frame_result = None
        self.latencies_s: collections.deque[float] = collections.deque(maxlen=1000)
        """Wall time from a frame's exposure to the publication of the first pose that includes it."""

    # ---------------------------------------------------------------- callbacks: queue only
    def on_frame(self, f: Frame) -> None:
        with self._lock:
            self._frame = f
        self._wake.set()

    def on_imu(self, r: ImuReading) -> None:
        self._imu_q.append(r)
        self._wake.set()

    # ---------------------------------------------------------------- worker
    def start(self) -> None:
        self.camera.start(self.on_frame)
        self.imu.start(self.on_imu)
        self.node.spawn(self.loop, "fusion")

    def stop(self) -> None:
        self.camera.stop()
        self.imu.stop()

    def _problem(self, text: str) -> None:
        kind = text.split(":", 1)[0][:40] if ":" in text else text[:40]
        now = time.monotonic()
        if now - self._last_log.get(kind, -1e9) >= LOG_INTERVAL_S:
            self._last_log[kind] = now
            self.node.log_event("warning", text)

    def step(self) -> bool:
        """Process what has arrived; True when the estimate changed."""
        changed = False
        while self._imu_q:
            r = self._imu_q.popleft()
            why = self.tracker.on_imu(r.stamp_s, r.gyro_rad_s)
            if why:
                self._problem(f"IMU sample at {r.stamp_s:.3f}: {why}")
            else:
                changed = True
        with self._lock:
            f, self._frame = self._frame, None
        new_frame_stamp = None
        if f is not None:
            self.frames += 1
            if f.gray is not None:
                k = f.intrinsics or self.tracker.camera.intrinsics
                res = self.tracker.on_gray(f.stamp_s, f.gray, k)
            else:
                res = self.tracker.on_image(f.stamp_s, f.data or b"", f.intrinsics)
            self.last_frame_result = res
            if res.detections:
                tp = res.tag_pose
                self.pub_tags.put(TagDetections(f.stamp_s, tuple(d.id for d in res.detections),
                                                tuple(tuple(float(x) for x in d.corners.ravel()) for d in res.detections),
                                                tp.used_ids if tp else (), tp.rms_px if tp else 0.0))
            if res.problem:
                self._problem(res.problem)
            if res.measurement is not None:
                changed = True
                new_frame_stamp = f.stamp_s
        if changed:
            self._publish(new_frame_stamp)
        return changed

    def _publish(self, frame_stamp: float | None) -> bool:
        out = self.tracker.output()
        if out is None:
            return False
        q = PoseQuality(out.pos_sigma_m, out.rot_sigma_rad, out.stale, out.tag_age_s, out.tags)
        self.pub.put(ObjectPose(out.stamp_s, out.pose, SOURCE_NAME, q, self.object_name))
        self.published += 1
        self._last_pub = time.monotonic()
        if frame_stamp is not None:
            self.latencies_s.append(time.time() - frame_stamp)
        return True

    def loop(self) -> None:
        self._last_pub = time.monotonic()
        while not self.node.stopping:
            self._wake.wait(self.min_period_s)
            self._wake.clear()
            self.step()
            if time.monotonic() - self._last_pub >= self.min_period_s:
                self._publish(None)


def camera_setup(args: argparse.Namespace) -> CameraSetup:
    setup = load_setup(args.camera_file)
    k = load_intrinsics(args.intrinsics) if args.intrinsics else setup.intrinsics
    pose = load_camera_pose(args.extrinsics) if args.extrinsics else setup.camera_pose
    return CameraSetup(k, pose, args.camera_file)


def make_tags_imu(node: ServiceNode, args: argparse.Namespace) -> TagsImuService:
    tags = object_tags(args.object)
    fusion = FusionConfig(imu_in_object=tuple(tags.imu_pose.quat_wxyz), stale_after_s=args.stale_after_s)
    tracker = TagImuTracker(tags, camera_setup(args), fusion)
    cam: Camera = ZenohCamera(node, keys.state_camera_image(node.hand)) if args.camera == "zenoh" else VideoCaptureCamera(args.camera)
    imu: Imu = ZenohImu(node, keys.state_imu(node.hand)) if args.imu == "zenoh" else SerialImu(args.imu, args.imu_baud)
    svc = TagsImuService(node, tracker, cam, imu, args.min_rate_hz, args.object)
    log.info("tracker: %s, tags %s, camera %s, IMU %s, stale after %.2f s", args.object, list(tags.ids), args.camera, args.imu,
             args.stale_after_s)
    return svc


def make_body(args: argparse.Namespace):
    if args.source == "tags-imu":
        def body(node: ServiceNode) -> None:
            svc = make_tags_imu(node, args)
            svc.start()
            node.announce()
            try:
                node.wait()
            finally:
                svc.stop()

        return body
    noise = NoiseModel(args.pos_noise_m, np.radians(args.rot_noise_deg))

    def body(node: ServiceNode) -> None:
        TruthRelay(node, noise, args.seed)

    return body
