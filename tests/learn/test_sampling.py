"""Pose-pair sampling: ranges, distributions, determinism, tolerance skipping, rebalancing."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rg_common.quat import orientation_error_many, quat_angle_many
from rg_lab.data.sampling import (
    DATA_POS_HALF_EXTENT_M,
    PairSamplingConfig,
    perturb_poses,
    rebalance_pairs,
    sample_pairs,
    shard_rng,
    within_tolerance,
)


def test_ranges_and_shapes():
    s, g = sample_pairs(np.random.default_rng(0), 5000)
    assert s.shape == g.shape == (5000, 7)
    h = np.asarray(DATA_POS_HALF_EXTENT_M)
    for p in (s, g):
        assert np.all(np.abs(p[:, :3]) <= h)
        # uniform: fills the box (corners reached, mean ~0, variance h^2 / 3)
        assert np.allclose(np.abs(p[:, :3]).max(axis=0), h, rtol=0.02)
        assert np.allclose(p[:, :3].var(axis=0), h**2 / 3, rtol=0.1)
        assert np.allclose(np.linalg.norm(p[:, 3:], axis=1), 1.0) and np.all(p[:, 3] >= 0)
        # orientations uniform on SO(3): each quaternion component squared averages 1/4
        assert np.allclose(np.mean(p[:, 3:] ** 2, axis=0), 0.25, atol=0.02)
    ang = quat_angle_many(s[:, 3:], g[:, 3:])
    assert ang.max() <= math.pi + 1e-9
    # relative angle uniform on [0, pi]: deciles evenly spaced
    assert np.allclose(np.quantile(ang, np.linspace(0.1, 0.9, 9)), np.linspace(0.1, 0.9, 9) * math.pi, atol=0.06)
    assert not np.any(within_tolerance(s, g))


def test_haar_mode_and_max_angle():
    cfg = PairSamplingConfig(rel_rot="haar", max_rel_rot_rad=math.radians(90))
    s, g = sample_pairs(np.random.default_rng(1), 2000, cfg)
    assert quat_angle_many(s[:, 3:], g[:, 3:]).max() <= math.radians(90) + 1e-9
    s, g = sample_pairs(np.random.default_rng(1), 4000, PairSamplingConfig(rel_rot="haar"))
    # Haar relative angle: mean (pi / 2 + 2 / pi) ~ 126.5 deg
    assert np.degrees(quat_angle_many(s[:, 3:], g[:, 3:]).mean()) == pytest.approx(126.5, abs=2.0)
    with pytest.raises(ValueError):
        PairSamplingConfig(rel_rot="nope")
    with pytest.raises(ValueError):
        PairSamplingConfig(max_rel_rot_rad=4.0)


def test_trivial_pairs_are_skipped():
    """With a tiny range almost every raw pair is within tolerance; none survive."""
    cfg = PairSamplingConfig(pos_half_extent_m=(0.002, 0.002, 0.002), max_rel_rot_rad=math.radians(20))
    s, g = sample_pairs(np.random.default_rng(2), 300, cfg)
    assert len(s) == 300
    assert not np.any(within_tolerance(s, g))
    e_q = orientation_error_many(s[:, 3:], g[:, 3:])
    e_p = np.linalg.norm(s[:, :3] - g[:, :3], axis=1)
    assert np.all((e_p >= 0.005) | (e_q >= 0.05))


def test_determinism_and_independent_shards():
    a = sample_pairs(shard_rng(7, "cube", 3), 100)
    b = sample_pairs(shard_rng(7, "cube", 3), 100)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    for other in (shard_rng(7, "cube", 4), shard_rng(8, "cube", 3), shard_rng(7, "mug", 3)):
        c = sample_pairs(other, 100)
        assert not np.allclose(a[0], c[0])


def test_rebalancing_stays_near_the_parents():
    rng = np.random.default_rng(5)
    s, g = sample_pairs(rng, 200)
    s2, g2, parent = rebalance_pairs(rng, s, g, per_pair=3)
    assert s2.shape == (600, 7) and np.array_equal(parent, np.repeat(np.arange(200), 3))
    d_pos = np.linalg.norm(s2[:, :3] - s[parent, :3], axis=1)
    d_rot = quat_angle_many(s2[:, 3:], s[parent, 3:])
    # 3 mm per axis (clipped): rms ~ 3 sqrt(3) mm; |N(0, 10 deg)| has mean 10 sqrt(2 / pi) = 8 deg
    assert np.sqrt(np.mean(d_pos**2)) < 0.006
    assert np.degrees(d_rot.mean()) == pytest.approx(10 * math.sqrt(2 / math.pi), abs=1.0)
    assert np.all(np.abs(s2[:, :3]) <= np.asarray(DATA_POS_HALF_EXTENT_M))
    assert not np.any(within_tolerance(s2, g2))
    # the noise is applied to both poses independently
    assert not np.allclose(quat_angle_many(g2[:, 3:], g[parent, 3:]), d_rot)


def test_perturb_without_noise_is_identity():
    rng = np.random.default_rng(6)
    s, _ = sample_pairs(rng, 10)
    assert np.allclose(perturb_poses(rng, s, 0.0, 0.0), s)
