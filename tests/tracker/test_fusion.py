"""The SO(3) filter on a synthetic trajectory with a known gyro bias, late camera poses and dropouts."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rg_common.geometry import Pose, quat_angle_between, quat_from_rotvec, quat_mul, quat_to_matrix
from rg_tracker.core.fusion import FusionConfig, FusionFilter, TagMeasurement

DT = 0.01
CAM_PERIOD = 1 / 30
CAM_LATENCY = 0.045
BIAS = np.radians([0.8, -0.5, 0.3])
MOUNT = quat_from_rotvec([0.0, 0.0, math.pi / 2])  # IMU turned 90 deg about z in the object


def omega(t: float) -> np.ndarray:
    """Object-frame rate: a slow wobble about a turning axis (up to ~40 deg/s)."""
    return np.radians([25 * math.sin(1.3 * t), 20 * math.cos(0.7 * t), 30 * math.sin(0.5 * t + 1)])


def position(t: float) -> np.ndarray:
    return np.array([0.01 * math.sin(0.8 * t), 0.005 * math.cos(0.6 * t), 0.003 * math.sin(1.1 * t)])


def run(seconds: float, dropout=(), seed=0, gyro_noise=math.radians(0.05), tag_sigma=math.radians(0.2), nan_at=None,
        true_mount=MOUNT, align=True):
    rng = np.random.default_rng(seed)
    cfg = FusionConfig(imu_in_object=tuple(MOUNT), align_min_pairs=3 if align else 10**9)
    f = FusionFilter(cfg)
    R_io = quat_to_matrix(true_mount).T
    q = quat_from_rotvec([0.3, -0.2, 1.0])
    t = 100.0
    next_cam = t
    pending = []  # (arrival, measurement)
    log = []
    steps = int(seconds / DT)
    for k in range(steps):
        # truth advances over [t, t + DT] with the rate at the interval's middle
        w = omega(t + DT / 2 - 100.0)
        q = quat_mul(q, quat_from_rotvec(w * DT))
        t += DT
        if t >= next_cam:
            next_cam += CAM_PERIOD
            rel = t - 100.0
            if not any(a <= rel < b for a, b in dropout):
                qm = quat_mul(q, quat_from_rotvec(rng.normal(scale=tag_sigma, size=3)))
                pm = position(rel) + rng.normal(scale=3e-4, size=3)
                cov = np.diag([tag_sigma ** 2] * 3 + [9e-8] * 3)
                pending.append((t + CAM_LATENCY, TagMeasurement(t, Pose.of(pm, qm), cov, 2)))
        gyro = R_io @ w + BIAS + rng.normal(scale=gyro_noise, size=3)
        if nan_at is not None and abs(t - 100.0 - nan_at) < DT / 2:
            before = f.output()
            assert f.add_gyro(t, [float("nan"), 0.0, 0.0]) == "non-finite gyro sample"
            assert f.output() == before
        assert f.add_gyro(t, gyro) == ""
        while pending and pending[0][0] <= t + 1e-9:
            f.add_tags(pending.pop(0)[1])
        out = f.output()
        if out is not None:
            log.append((t - 100.0, quat_angle_between(out.pose.quat, q), np.linalg.norm(out.pose.position - position(t - 100.0)),
                        out.stale, out.stamp_s == pytest.approx(t)))
    return f, np.array(log, dtype=float)


def test_bias_is_learned_and_orientation_tracks_despite_camera_latency():
    f, log = run(20.0)
    settled = log[log[:, 0] > 5.0]
    assert np.degrees(np.median(settled[:, 1])) < 0.15
    assert np.degrees(np.percentile(settled[:, 1], 99)) < 0.4
    assert np.all(settled[:, 4] == 1)  # the output is at the newest gyro stamp: no lag
    assert np.degrees(np.max(np.abs(f.bias - BIAS))) < 0.1  # deg/s
    assert np.median(settled[:, 2]) < 1e-3


def test_without_latency_compensation_the_error_would_be_much_larger():
    """The 45 ms camera delay at up to 40 deg/s is ~1.8 deg: the replay removes it."""
    _, log = run(10.0)
    lag_error = np.degrees(np.linalg.norm(omega(0.0))) * CAM_LATENCY
    assert np.degrees(np.median(log[log[:, 0] > 5.0][:, 1])) < 0.2 * lag_error


def test_dropout_flags_stale_keeps_orientation_and_recovers():
    cfg = FusionConfig()
    f, log = run(16.0, dropout=((10.0, 13.0),))
    during = log[(log[:, 0] > 10.0 + CAM_LATENCY) & (log[:, 0] < 13.0)]
    stale_from = during[during[:, 3] == 1][0, 0]
    assert stale_from == pytest.approx(10.0 + cfg.stale_after_s, abs=0.06)
    assert np.all(during[during[:, 0] > stale_from, 3] == 1)
    # 3 s on the bias-corrected gyro alone: orientation stays within a degree
    assert np.degrees(np.max(during[:, 1])) < 1.0
    after = log[log[:, 0] > 13.0 + CAM_LATENCY + 0.05]
    assert np.all(after[:, 3] == 0)
    assert np.degrees(np.median(after[:, 1])) < 0.2


def test_nan_gyro_sample_is_refused_without_changing_the_pose():
    run(3.0, nan_at=2.0)


def test_a_wrong_tag_pose_is_gated_out_and_repeated_ones_restart_the_filter():
    f, _ = run(4.0)
    out = f.output()
    t = out.stamp_s - 0.02
    flipped = Pose.of(out.pose.position, quat_mul(out.pose.quat, quat_from_rotvec([math.pi, 0, 0])))
    cov = np.diag([1e-5] * 3 + [1e-8] * 3)
    why = f.add_tags(TagMeasurement(t, flipped, cov, 1))
    assert "rejected" in why
    assert quat_angle_between(f.output().pose.quat, out.pose.quat) < math.radians(0.5)
    for i in range(1, FusionConfig().reinit_after_rejects):
        why = f.add_tags(TagMeasurement(t + 0.001 * i, flipped, cov, 1))
    assert "restarted" in why and f.counts["reinit"] == 1


def test_imu_mounting_error_is_estimated_from_the_tags():
    """The IMU sits 2.9 deg off its nominal mounting: the filter learns it (2.2 deg left after 5 s,
    1.1 after 10 s, 0.7 after 20 s of this motion)."""
    true_mount = quat_mul(MOUNT, quat_from_rotvec(np.radians([2.0, -1.5, 1.5])))
    f, log = run(20.0, true_mount=true_mount)
    assert f.align_pairs > 20
    err = np.degrees(np.arccos(np.clip((np.trace(f.R_oi.T @ quat_to_matrix(true_mount)) - 1) / 2, -1, 1)))
    assert err < 1.0
    # a 3 s dropout (about 120 deg of turning on the gyro alone) drifts less than with the nominal
    # mounting (measured: 2.6 deg against 6.2 deg)
    worst = []
    for align in (True, False):
        _, log = run(16.0, dropout=((10.0, 13.0),), true_mount=true_mount, align=align)
        during = log[(log[:, 0] > 10.0 + CAM_LATENCY) & (log[:, 0] < 13.0)]
        worst.append(np.degrees(np.max(during[:, 1])))
    assert worst[0] < 0.6 * worst[1], worst
