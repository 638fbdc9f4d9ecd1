"""The object's pose from every visible tag at once.

``detect``: AprilTag 36h11 corners (OpenCV ArUco detector, AprilTag sub-pixel refinement).
``solve_object_pose``: one rigid pose from all corners of all known tags:

1. hypotheses: each tag alone gives up to two poses (IPPE for squares: the planar ambiguity);
   each is carried to the object frame through the tag's pose on the object;
2. the hypothesis with the most tags reprojecting within ``inlier_px`` (then the smallest
   error) wins: a mis-detected or mis-decoded tag cannot pull the pose (outlier rejection);
3. Levenberg-Marquardt refinement over the inliers' corners, residuals again, outliers
   dropped, refined once more;
4. covariance of (rvec, tvec) from the reprojection Jacobian, sigma^2 (J^T J)^-1, with the
   corner noise sigma estimated from the residuals (never below ``corner_sigma_floor_px``).

Tags whose id is not in the layout are reported (``unknown_ids``) and otherwise ignored.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from rg_common.geometry import Pose, quat_from_matrix, quat_to_matrix
from rg_common.tags import Tag

DICTIONARY = cv2.aruco.DICT_APRILTAG_36h11


@dataclass(frozen=True)
class Detection:
    id: int
    corners: np.ndarray
    """4 x 2 pixels: top-left, top-right, bottom-right, bottom-left of the black square."""


def make_detector() -> cv2.aruco.ArucoDetector:
    """Sub-pixel corners by AprilTag's own refinement (edge fits of the quad): on the simulated
    images (12 poses, 848 x 480, blur + noise + JPEG) the cube's pose came out with median
    errors 0.36 mm / 0.08 deg, against 1.07 mm / 0.23 deg with cornerSubPix, 2.8 mm / 0.10 deg
    with contour refinement and 2.4 mm / 0.40 deg without refinement."""
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_APRILTAG
    return cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(DICTIONARY), params)


def detect(detector: cv2.aruco.ArucoDetector, gray: np.ndarray) -> list[Detection]:
    corners, ids, _ = detector.detectMarkers(gray)
    if ids is None:
        return []
    return [Detection(int(i), np.asarray(c, dtype=float).reshape(4, 2)) for i, c in zip(ids.ravel(), corners)]


@dataclass(frozen=True)
class PnPConfig:
    inlier_px: float = 2.0
    """A tag whose corners reproject worse than this (RMS) is an outlier."""
    corner_sigma_floor_px: float = 0.15
    max_tag_skew: float = 0.0
    """Reserved: 0 accepts every detected tag."""


@dataclass(frozen=True)
class TagPose:
    """The object's pose in the camera frame from one image."""

    object_in_camera: Pose
    used_ids: tuple[int, ...]
    rejected_ids: tuple[int, ...]
    unknown_ids: tuple[int, ...]
    rms_px: float
    cov: np.ndarray = field(compare=False)
    """6 x 6 covariance of (rotation vector perturbation in the camera frame [rad], position [m])."""

    @property
    def pos_sigma_m(self) -> float:
        return float(np.sqrt(max(np.linalg.eigvalsh(self.cov[3:, 3:]).max(), 0.0)))

    @property
    def rot_sigma_rad(self) -> float:
        return float(np.sqrt(max(np.linalg.eigvalsh(self.cov[:3, :3]).max(), 0.0)))


def _to_pose(rvec: np.ndarray, tvec: np.ndarray) -> Pose:
    R, _ = cv2.Rodrigues(np.asarray(rvec, dtype=float).reshape(3, 1))
    return Pose.of(np.asarray(tvec, dtype=float).ravel(), quat_from_matrix(R))


def _to_rt(pose: Pose) -> tuple[np.ndarray, np.ndarray]:
    rvec, _ = cv2.Rodrigues(quat_to_matrix(pose.quat))
    return rvec.reshape(3, 1), pose.position.reshape(3, 1).copy()


def _square(size_m: float) -> np.ndarray:
    h = size_m / 2
    return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])


def _tag_rms(pose: Pose, obj: np.ndarray, img: np.ndarray, K: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """RMS reprojection error per tag (obj: n x 4 x 3, img: n x 4 x 2)."""
    rvec, tvec = _to_rt(pose)
    proj, _ = cv2.projectPoints(obj.reshape(-1, 3), rvec, tvec, K, dist)
    d = proj.reshape(-1, 4, 2) - img
    return np.sqrt(np.mean(np.sum(d * d, axis=2), axis=1))


def _refine(pose: Pose, obj: np.ndarray, img: np.ndarray, K: np.ndarray, dist: np.ndarray) -> Pose:
    rvec, tvec = _to_rt(pose)
    rvec, tvec = cv2.solvePnPRefineLM(obj.reshape(-1, 3), img.reshape(-1, 2), K, dist, rvec, tvec)
    return _to_pose(rvec, tvec)


def solve_object_pose(detections: list[Detection], tags: dict[int, Tag], K: np.ndarray, dist: np.ndarray,
                      cfg: PnPConfig = PnPConfig()) -> TagPose | None:
    """The object's pose in the camera from the detected tags, or None without a known tag."""
    known = [d for d in detections if d.id in tags]
    unknown = tuple(sorted({d.id for d in detections if d.id not in tags}))
    if not known:
        return None
    obj = np.stack([tags[d.id].corners() for d in known])  # n x 4 x 3, object frame
    img = np.stack([d.corners for d in known])  # n x 4 x 2
    # 1-2: hypotheses from single tags, scored on all tags
    best: tuple[int, float, Pose] | None = None
    for k, d in enumerate(known):
        tag = tags[d.id]
        n, rvecs, tvecs, _ = cv2.solvePnPGeneric(_square(tag.size_m), d.corners, K, dist, flags=cv2.SOLVEPNP_IPPE_SQUARE)
        for rv, tv in zip(rvecs[:n], tvecs[:n]):
            tag_in_cam = _to_pose(rv, tv)
            hyp = tag_in_cam.compose(tag.pose.inverse())
            rms = _tag_rms(hyp, obj, img, K, dist)
            score = (int(np.sum(rms < cfg.inlier_px)), -float(np.sum(np.minimum(rms, 10 * cfg.inlier_px))))
            if best is None or score > best[:2]:
                best = (score[0], score[1], hyp)
    assert best is not None
    pose = best[2]
    # 3: refine on inliers, reject, refine again
    inl = _tag_rms(pose, obj, img, K, dist) < cfg.inlier_px
    if not inl.any():
        inl[:] = True
    for _ in range(2):
        pose = _refine(pose, obj[inl], img[inl], K, dist)
        rms = _tag_rms(pose, obj, img, K, dist)
        new = rms < cfg.inlier_px
        if not new.any() or np.array_equal(new, inl):
            break
        inl = new
    # 4: covariance from the Jacobian
    rvec, tvec = _to_rt(pose)
    proj, J = cv2.projectPoints(obj[inl].reshape(-1, 3), rvec, tvec, K, dist)
    r = (proj.reshape(-1, 2) - img[inl].reshape(-1, 2)).ravel()
    m = r.size
    sigma2 = max(float(r @ r) / max(m - 6, 1), cfg.corner_sigma_floor_px ** 2)
    Jp = J[:, :6]
    cov_rt = sigma2 * np.linalg.pinv(Jp.T @ Jp)
    # rvec perturbation -> rotation perturbation in the camera frame (small angles: the left
    # Jacobian of SO(3) is ~I for the error sizes here, so cov_rt's rvec block is used as is)
    used = tuple(d.id for d, ok in zip(known, inl) if ok)
    rejected = tuple(d.id for d, ok in zip(known, inl) if not ok)
    return TagPose(pose, used, rejected, unknown, float(np.sqrt(np.mean(rms[inl] ** 2))), cov_rt)
