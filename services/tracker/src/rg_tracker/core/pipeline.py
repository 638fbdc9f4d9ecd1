"""The tags + IMU tracker as one pure object: images and IMU samples in, fused poses out.

``TagImuTracker.on_image`` decodes a frame, detects the tags, solves the object's pose from
all of them (:mod:`.pnp`), moves it into the grasp frame through the camera's pose and hands
it to the filter (:mod:`.fusion`) at the exposure time; ``on_imu`` feeds the gyro;
``output`` is the fused pose now. Every input that cannot be used (a corrupt JPEG, a frame
with no known tag, an unknown tag id, a NaN gyro sample) leaves the estimate unchanged and
returns a one-line reason for the shell to log.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from rg_common.camera import CameraSetup, Intrinsics
from rg_common.geometry import quat_to_matrix
from rg_common.tags import PALM_TAG_IDS, ObjectTags

from .fusion import FusedPose, FusionConfig, FusionFilter, TagMeasurement
from .pnp import Detection, PnPConfig, TagPose, detect, make_detector, solve_object_pose


@dataclass
class FrameResult:
    stamp_s: float
    detections: list[Detection] = field(default_factory=list)
    tag_pose: TagPose | None = None
    measurement: TagMeasurement | None = None
    problem: str = ""


class TagImuTracker:
    def __init__(self, tags: ObjectTags, camera: CameraSetup, fusion: FusionConfig | None = None, pnp: PnPConfig = PnPConfig(),
                 other_known_ids: frozenset[int] = frozenset(PALM_TAG_IDS)):
        self.tags = tags
        self.by_id = tags.by_id()
        self.camera = camera
        self.pnp = pnp
        self.filter = FusionFilter(fusion or FusionConfig(imu_in_object=tuple(tags.imu_pose.quat_wxyz)))
        self.detector = make_detector()
        self.unknown_ids: set[int] = set(other_known_ids)
        """Ids already reported (or expected in view, like the palm tag): not logged again."""

    def decode(self, data: bytes) -> np.ndarray | None:
        buf = np.frombuffer(data, dtype=np.uint8)
        img = cv2.imdecode(buf, cv2.IMREAD_GRAYSCALE) if buf.size else None
        return img

    def on_image(self, stamp_s: float, data: bytes, intrinsics: Intrinsics | None = None) -> FrameResult:
        res = FrameResult(stamp_s)
        gray = self.decode(data)
        if gray is None:
            res.problem = f"frame at {stamp_s:.3f}: not a decodable image ({len(data)} bytes)"
            return res
        k = intrinsics or self.camera.intrinsics
        if gray.shape != (k.height, k.width):
            res.problem = f"frame at {stamp_s:.3f}: {gray.shape[1]}x{gray.shape[0]} px, intrinsics say {k.width}x{k.height}"
            return res
        return self.on_gray(stamp_s, gray, k, res)

    def on_gray(self, stamp_s: float, gray: np.ndarray, k: Intrinsics, res: FrameResult | None = None) -> FrameResult:
        res = res or FrameResult(stamp_s)
        res.detections = detect(self.detector, gray)
        tp = solve_object_pose(res.detections, self.by_id, k.matrix(), k.dist_array(), self.pnp)
        new_unknown = {d.id for d in res.detections if d.id not in self.by_id} - self.unknown_ids
        if new_unknown:
            self.unknown_ids |= new_unknown
            res.problem = f"tag ids {sorted(new_unknown)} are not on {self.tags.object}: ignored"
        if tp is None:
            return res
        res.tag_pose = tp
        cam = self.camera.camera_pose
        pose = cam.compose(tp.object_in_camera)
        Rgc = quat_to_matrix(cam.quat)
        T = np.zeros((6, 6))
        T[:3, :3] = Rgc
        T[3:, 3:] = Rgc
        m = TagMeasurement(stamp_s, pose, T @ tp.cov @ T.T, len(tp.used_ids))
        res.measurement = m
        why = self.filter.add_tags(m)
        if why:
            res.problem = (res.problem + "; " if res.problem else "") + why
        return res

    def on_imu(self, stamp_s: float, gyro_rad_s) -> str:
        return self.filter.add_gyro(stamp_s, gyro_rad_s)

    def output(self) -> FusedPose | None:
        return self.filter.output()
