"""PnP over all tags against synthetic projections (closed-form pinhole, no OpenCV in the truth)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rg_common.camera import sim_setup
from rg_common.geometry import Pose, quat_angle_between, quat_from_rotvec
from rg_common.tags import object_tags
from rg_tracker.core.pnp import Detection, solve_object_pose

SETUP = sim_setup()
K = SETUP.intrinsics.matrix()
DIST = np.zeros(5)
TAGS = object_tags("cube").by_id()


def project(points_cam: np.ndarray) -> np.ndarray:
    """u = fx x / z + cx, v = fy y / z + cy."""
    k = SETUP.intrinsics
    return np.column_stack([k.fx * points_cam[:, 0] / points_cam[:, 2] + k.cx, k.fy * points_cam[:, 1] / points_cam[:, 2] + k.cy])


def synthetic(obj_in_cam: Pose, noise_px: float = 0.0, rng=None) -> list[Detection]:
    """Detections of every tag facing the camera."""
    out = []
    for t in TAGS.values():
        c = obj_in_cam.transform_points(t.corners())
        n = obj_in_cam.compose(t.pose).matrix()[:3, 2]
        if n @ c.mean(axis=0) >= -1e-3 * np.linalg.norm(c.mean(axis=0)):  # facing away or edge-on
            continue
        uv = project(c)
        if noise_px:
            uv = uv + rng.normal(scale=noise_px, size=uv.shape)
        out.append(Detection(t.id, uv))
    return out


def cube_in_camera(rotvec, pos_grasp=(0.0, 0.0, 0.0)) -> Pose:
    return SETUP.camera_pose.inverse().compose(Pose.of(pos_grasp, quat_from_rotvec(rotvec)))


POSES = [cube_in_camera(r, p) for r, p in [
    ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0)), ((0.3, -0.2, 0.5), (0.01, -0.005, 0.008)), ((1.2, 0.4, -0.3), (-0.015, 0.01, -0.01)),
    ((0.0, 0.0, 2.5), (0.02, 0.02, 0.0)), ((-0.7, 0.9, 0.1), (0.0, -0.02, 0.015)),
]]


@pytest.mark.parametrize("truth", POSES)
def test_exact_projections_give_the_pose_back(truth):
    dets = synthetic(truth)
    assert len(dets) >= 2
    got = solve_object_pose(dets, TAGS, K, DIST)
    assert got is not None and sorted(got.used_ids) == sorted(d.id for d in dets) and not got.rejected_ids
    assert np.linalg.norm(got.object_in_camera.position - truth.position) < 1e-7
    assert quat_angle_between(got.object_in_camera.quat, truth.quat) < 1e-7
    assert got.rms_px < 1e-5


def test_noisy_corners_error_matches_the_reported_covariance():
    rng = np.random.default_rng(3)
    truth = POSES[1]
    errs, sig = [], []
    for _ in range(200):
        got = solve_object_pose(synthetic(truth, 0.3, rng), TAGS, K, DIST)
        errs.append(got.object_in_camera.position - truth.position)
        sig.append(np.sqrt(np.diag(got.cov)[3:]))
    errs = np.array(errs)
    # 0.3 px noise: millimetres at most at 0.33 m (mostly along the line of sight); the covariance
    # predicts the spread within 35 %
    assert np.max(np.linalg.norm(errs, axis=1)) < 3e-3
    ratio = errs.std(axis=0) / np.mean(sig, axis=0)
    assert np.all((ratio > 0.65) & (ratio < 1.35)), ratio


def test_a_tag_with_wrong_corners_is_rejected():
    truth = POSES[2]
    dets = synthetic(truth)
    assert len(dets) >= 3
    bad = Detection(dets[0].id, dets[0].corners + np.array([25.0, -10.0]))
    got = solve_object_pose([bad, *dets[1:]], TAGS, K, DIST)
    assert got.rejected_ids == (bad.id,)
    assert np.linalg.norm(got.object_in_camera.position - truth.position) < 1e-6


def test_unknown_ids_are_reported_and_ignored():
    truth = POSES[1]
    dets = synthetic(truth)
    stranger = Detection(77, dets[0].corners + 40.0)
    a = solve_object_pose(dets, TAGS, K, DIST)
    b = solve_object_pose([*dets, stranger], TAGS, K, DIST)
    assert b.unknown_ids == (77,) and 77 not in b.used_ids
    assert b.object_in_camera == a.object_in_camera
    assert solve_object_pose([stranger], TAGS, K, DIST) is None


def test_single_tag_resolves_the_planar_ambiguity_by_reprojection():
    truth = cube_in_camera((0.0, 0.0, 0.0))
    dets = [d for d in synthetic(truth) if d.id == 4]  # the top tag alone
    got = solve_object_pose(dets, TAGS, K, DIST)
    assert quat_angle_between(got.object_in_camera.quat, truth.quat) < math.radians(1e-4)
