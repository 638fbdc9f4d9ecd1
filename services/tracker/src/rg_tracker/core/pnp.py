"""The object's pose from every visible tag at once.

``detect``: AprilTag 36h11 corners (OpenCV's ArUco detector, then our edge-fit sub-pixel refinement).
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
    """OpenCV's detector for the tags; the corners are refined afterwards by :func:`refine_corners`
    (OpenCV's own AprilTag refinement is as accurate but took 140-160 ms per 848 x 480 frame here,
    cornerSubPix is fast but biased on a square's outer corners: see :func:`detect`)."""
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_NONE
    return cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(DICTIONARY), params)


EDGE_SAMPLES = 24
EDGE_MARGIN = 0.15
"""Edge samples skip this fraction of the edge at each end (the corners' blur)."""
EDGE_SEARCH_PX = 3.0
EDGE_STEP_PX = 0.25


def refine_corners(gray: np.ndarray, corners: np.ndarray) -> np.ndarray | None:
    """Sub-pixel corners of a tag's black square: each of its four edges is located at points
    along it (where the intensity profile across the edge crosses half-way between the black
    inside and the white quiet zone, which a symmetric blur does not move), a line is fitted to
    them, and adjacent lines are intersected. None when an edge cannot be measured."""
    c = np.asarray(corners, dtype=float)
    centre = c.mean(axis=0)
    offs = np.arange(-EDGE_SEARCH_PX, EDGE_SEARCH_PX + 1e-9, EDGE_STEP_PX)
    lines = []
    img = gray.astype(np.float32)
    for i in range(4):
        a, b = c[i], c[(i + 1) % 4]
        d = b - a
        length = float(np.linalg.norm(d))
        if length < 8:
            return None
        d /= length
        n = np.array([-d[1], d[0]])
        if n @ (a - centre) < 0:
            n = -n  # outward normal
        ts = np.linspace(EDGE_MARGIN, 1 - EDGE_MARGIN, EDGE_SAMPLES) * length
        base = a[None, :] + ts[:, None] * d[None, :]
        pts = base[:, None, :] + offs[None, :, None] * n[None, None, :]
        prof = cv2.remap(img, pts[..., 0].astype(np.float32), pts[..., 1].astype(np.float32), cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_REPLICATE)
        lo = prof[:, :3].mean(axis=1, keepdims=True)
        hi = prof[:, -3:].mean(axis=1, keepdims=True)
        ok = (hi - lo).ravel() > 20.0
        x = (prof - lo) / np.maximum(hi - lo, 1e-6) - 0.5  # -0.5 inside .. +0.5 outside
        cross = (x[:, :-1] < 0) & (x[:, 1:] >= 0)
        ok &= cross.sum(axis=1) == 1  # one clean crossing
        j = np.argmax(cross, axis=1)
        rows = np.arange(len(x))
        x0, x1 = x[rows, j], x[rows, j + 1]
        f = -x0 / np.where(x1 - x0 == 0, 1.0, x1 - x0)
        found = (base + ((offs[j] + f * EDGE_STEP_PX)[:, None]) * n[None, :])[ok]
        if len(found) < EDGE_SAMPLES // 3:
            return None
        vx, vy, x0, y0 = cv2.fitLine(np.asarray(found, np.float32), cv2.DIST_HUBER, 0, 0.01, 0.01).ravel()
        lines.append((np.array([x0, y0], float), np.array([vx, vy], float)))
    out = np.zeros((4, 2))
    for i in range(4):  # corner i lies on edges i-1 (d -> a) and i (a -> b)
        (p1, v1), (p2, v2) = lines[i - 1], lines[i]
        A = np.column_stack([v1, -v2])
        if abs(np.linalg.det(A)) < 1e-6:
            return None
        s, _ = np.linalg.solve(A, p2 - p1)
        out[i] = p1 + s * v1
    if np.max(np.linalg.norm(out - c, axis=1)) > 2 * EDGE_SEARCH_PX:
        return None
    return out


def detect(detector: cv2.aruco.ArucoDetector, gray: np.ndarray) -> list[Detection]:
    """Tags in a grey image with sub-pixel corners (:func:`refine_corners`; a tag whose edges
    cannot be measured keeps OpenCV's corners). On the simulated images (12 poses, 848 x 480,
    blur + noise + JPEG) the cube's pose came out with median errors of 0.17 mm / 0.08 deg (max
    1.2 mm / 0.4 deg) in 11 ms per frame (loaded 2-core machine); OpenCV's AprilTag refinement
    gave 0.09 mm / 0.07 deg in 110-160 ms, cornerSubPix alone 1.1 mm / 0.23 deg, no refinement
    2.6 mm / 0.40 deg."""
    corners, ids, _ = detector.detectMarkers(gray)
    if ids is None:
        return []
    out = []
    for i, c in zip(ids.ravel(), corners):
        raw = np.asarray(c, dtype=float).reshape(4, 2)
        fine = refine_corners(gray, raw)
        out.append(Detection(int(i), raw if fine is None else fine))
    return out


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
