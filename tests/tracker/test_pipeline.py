"""The tracker on images of the simulated scene: accuracy, bad inputs, calibration commands."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from rg_common.camera import Intrinsics, load_setup
from rg_common.geometry import Pose, quat_angle_between, quat_from_rotvec
from rg_common.tags import object_tags
from rg_sim.camera import Scene, TagRenderer, tag_texture
from rg_tracker.calibrate import calibrate_extrinsics, calibrate_intrinsics
from rg_tracker.core.pipeline import TagImuTracker
from rg_tracker.tagsheet import CHARUCO_SQUARE_M, CHARUCO_SQUARES, charuco_board

SETUP = load_setup()
T0 = 1_800_000_000.0


@pytest.fixture(scope="module")
def renderer():
    return TagRenderer("cube", SETUP)


def frame(renderer, pose: Pose, seed: int = 0) -> bytes:
    return renderer.jpeg(Scene(pose), np.random.default_rng(seed))


POSE = Pose.of((0.004, -0.006, 0.003), quat_from_rotvec([0.25, -0.4, 0.6]))


def test_pose_from_a_rendered_frame(renderer):
    tr = TagImuTracker(object_tags("cube"), SETUP)
    res = tr.on_image(T0, frame(renderer, POSE))
    assert res.problem == "" and len(res.tag_pose.used_ids) >= 1
    m = res.measurement
    assert np.linalg.norm(m.pose.position - POSE.position) < 1.5e-3
    assert quat_angle_between(m.pose.quat, POSE.quat) < math.radians(0.5)
    out = tr.output()  # no IMU yet: the tags' pose at the exposure, not stale
    assert out is not None and out.stamp_s == T0 and not out.stale and out.tags == len(res.tag_pose.used_ids)


def test_corrupt_jpeg_is_logged_and_changes_nothing(renderer):
    tr = TagImuTracker(object_tags("cube"), SETUP)
    tr.on_image(T0, frame(renderer, POSE))
    before = tr.output()
    good = frame(renderer, Pose.identity(), 1)
    for bad in (b"", b"\xff\xd8garbage", good[: len(good) // 3][:20]):
        res = tr.on_image(T0 + 0.1, bad)
        assert "not a decodable image" in res.problem
        assert tr.output() == before
    wrong_size = cv2.imencode(".jpg", np.zeros((100, 100), np.uint8))[1].tobytes()
    assert "intrinsics say" in tr.on_image(T0 + 0.2, wrong_size).problem
    assert tr.output() == before


def test_nan_imu_sample_is_logged_and_changes_nothing(renderer):
    tr = TagImuTracker(object_tags("cube"), SETUP)
    tr.on_image(T0, frame(renderer, POSE))
    assert tr.on_imu(T0 + 0.01, [0.0, 0.0, 0.0]) == ""
    before = tr.output()
    assert tr.on_imu(T0 + 0.02, [0.0, float("nan"), 0.0]) == "non-finite gyro sample"
    assert tr.on_imu(T0 + 0.02, [0.0, 1e3, 0.0]).startswith("gyro rate")
    assert tr.on_imu(T0 + 0.005, [0.0, 0.0, 0.0]) == "gyro sample out of order"
    assert tr.output() == before


def test_an_unknown_tag_id_is_logged_once_and_does_not_move_the_pose(renderer):
    img = cv2.imdecode(np.frombuffer(frame(renderer, POSE), np.uint8), cv2.IMREAD_GRAYSCALE)
    stranger = cv2.resize(tag_texture(renderer.dictionary, 123), (120, 120), interpolation=cv2.INTER_AREA)
    with_stranger = img.copy()
    with_stranger[20:140, 20:140] = stranger
    a = TagImuTracker(object_tags("cube"), SETUP)
    b = TagImuTracker(object_tags("cube"), SETUP)
    ra = a.on_gray(T0, img, SETUP.intrinsics)
    rb = b.on_gray(T0, with_stranger, SETUP.intrinsics)
    assert 123 in [d.id for d in rb.detections]
    assert rb.problem == "tag ids [123] are not on cube: ignored" and ra.problem == ""
    assert 123 in rb.tag_pose.unknown_ids and 123 not in rb.tag_pose.used_ids
    assert a.output().pose == b.output().pose
    assert b.on_gray(T0 + 0.05, with_stranger, SETUP.intrinsics).problem == ""  # said once


def test_palm_tag_gives_the_camera_pose(renderer):
    img = cv2.imdecode(np.frombuffer(frame(renderer, Pose.identity()), np.uint8), cv2.IMREAD_GRAYSCALE)
    pose, n = calibrate_extrinsics([img], SETUP.intrinsics)
    assert n == 1
    assert np.linalg.norm(pose.position - SETUP.camera_pose.position) < 5e-3
    assert quat_angle_between(pose.quat, SETUP.camera_pose.quat) < math.radians(0.5)


def _board_view(k: Intrinsics, rvec, tvec) -> np.ndarray:
    """The ChArUco board seen by a pinhole camera (board plane z = 0, homography K [r1 r2 t])."""
    board = charuco_board()
    px_per_m = 4000
    w, h = (int(CHARUCO_SQUARES[0] * CHARUCO_SQUARE_M * px_per_m), int(CHARUCO_SQUARES[1] * CHARUCO_SQUARE_M * px_per_m))
    tex = board.generateImage((w, h), marginSize=0)
    tex = cv2.copyMakeBorder(tex, 40, 40, 40, 40, cv2.BORDER_CONSTANT, value=255)
    R, _ = cv2.Rodrigues(np.asarray(rvec, float))
    S = np.array([[1 / px_per_m, 0, -40 / px_per_m], [0, 1 / px_per_m, -40 / px_per_m], [0, 0, 1]])
    # board texture pixel -> board metres (board frame: x right, y down the image, origin top-left corner)
    H = k.matrix() @ np.column_stack([R[:, 0], R[:, 1], np.asarray(tvec, float)]) @ S
    img = cv2.warpPerspective(tex, H, (k.width, k.height), flags=cv2.INTER_AREA, borderValue=128)
    return img


def test_charuco_intrinsics_from_synthetic_views():
    k = Intrinsics(640, 480, 600.0, 605.0, 322.0, 236.0)
    views = []
    tilt = 0.6  # rad: views tilted this much tell the focal length from distortion (1 % off at 0.35)
    for i, (rx, ry) in enumerate([(0, 0), (1, 0), (-1, 0.2), (0, 1), (0.6, -1), (-0.7, -0.8), (0.8, 0.8), (-0.5, 0.9)]):
        t = np.array([-0.085 + 0.01 * (i % 3), -0.06 + 0.005 * (i % 2), 0.30 + 0.02 * (i % 4)])
        views.append(_board_view(k, [rx * tilt, ry * tilt, 0.1 * i], t))
    got, rms = calibrate_intrinsics(views)
    assert rms < 0.5
    assert got.fx == pytest.approx(k.fx, rel=0.01) and got.fy == pytest.approx(k.fy, rel=0.01)
    assert got.cx == pytest.approx(k.cx, abs=4) and got.cy == pytest.approx(k.cy, abs=4)
