"""Pose-pair sampling for reachability data (paper IV-B-1, facts sheet): pure, seeded numpy.

Pairs are ``(starts, goals)``, each ``(N, 7)`` ``[x, y, z, w, qx, qy, qz]`` in the grasp frame.

* **Sampled pairs** (:func:`sample_pairs`): both positions uniform in the data box
  ±(0.02, 0.02, 0.01) m around the grasp-frame origin (the facts sheet's data range; the
  planner's workspace is ±(0.02, 0.02, 0.015), and their planner later used ±0.015 in x, y);
  the start orientation uniform on SO(3); the goal orientation the start rotated (in the world
  frame) about a uniformly random axis by an angle uniform in [0, ``max_rel_rot_rad``] = [0, 180°].
  With a uniform start and an independent relative rotation the goal is uniform on SO(3) too,
  so both marginals are the paper's ("orientations randomly sampled in SO(3)"), while the
  relative angle is uniform over 0–180° (facts sheet) instead of Haar-distributed (density
  ∝ 1 - cos θ, mean 126°, which would give few of the short edges the planner queries and even
  fewer positives). ``rel_rot="haar"`` gives independent uniform orientations instead.
  Pairs already within tolerance (e_p < 5 mm *and* eq. 5 e_q < 0.05: the controller's success
  test holds before it moves) are skipped and redrawn.
* **Rebalancing** (:func:`rebalance_pairs`): the paper collects extra samples near positives by
  adding noise to both poses: Gaussian position noise (default σ = 3 mm per axis, clipped to the
  data box) and a rotation about a random axis by |N(0, σ)| (default σ = 10°), left-multiplied
  (world frame). Each new pair remembers its parent's index.

Everything takes a ``numpy.random.Generator``; :func:`shard_rng` derives a shard's generator
from (generator seed, object, shard index), so a resumed run redraws exactly the same pairs.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass

import numpy as np

from rg_common.quat import (
    POS,
    QUAT,
    canonical,
    orientation_error_many,
    quat_angle_many,
    quat_from_axis_angle_many,
    quat_mul_many,
    random_quat_many,
    random_unit_vectors,
)

DATA_POS_HALF_EXTENT_M = (0.02, 0.02, 0.01)
"""Positions of data poses are uniform in this box around the grasp-frame origin (facts sheet)."""
POS_TOLERANCE_M = 0.005
ORIENT_TOLERANCE = 0.05
"""The controller's success test (e_p < 5 mm and eq. 5 e_q < 0.05); pairs already inside it are
skipped."""
REBALANCE_POS_NOISE_M = 0.003
REBALANCE_ROT_NOISE_RAD = math.radians(10.0)
REL_ROT_UNIFORM_ANGLE = "uniform_angle"
REL_ROT_HAAR = "haar"
_MAX_REDRAW_ROUNDS = 1000


@dataclass(frozen=True)
class PairSamplingConfig:
    pos_half_extent_m: tuple[float, float, float] = DATA_POS_HALF_EXTENT_M
    max_rel_rot_rad: float = math.pi
    """Largest relative rotation between start and goal (facts sheet: 0–180°)."""
    rel_rot: str = REL_ROT_UNIFORM_ANGLE
    """``uniform_angle`` (relative angle uniform, ours) or ``haar`` (independent orientations)."""
    pos_tolerance_m: float = POS_TOLERANCE_M
    orient_tolerance: float = ORIENT_TOLERANCE

    def __post_init__(self) -> None:
        if any(not (h >= 0.0 and math.isfinite(h)) for h in self.pos_half_extent_m) or len(self.pos_half_extent_m) != 3:
            raise ValueError(f"pos_half_extent_m must be 3 non-negative numbers, got {self.pos_half_extent_m}")
        if not 0.0 < self.max_rel_rot_rad <= math.pi:
            raise ValueError(f"max_rel_rot_rad must be in (0, pi], got {self.max_rel_rot_rad}")
        if self.rel_rot not in (REL_ROT_UNIFORM_ANGLE, REL_ROT_HAAR):
            raise ValueError(f"rel_rot must be {REL_ROT_UNIFORM_ANGLE!r} or {REL_ROT_HAAR!r}, got {self.rel_rot!r}")


def shard_rng(generator_seed: int, object_name: str, shard_index: int) -> np.random.Generator:
    """The generator for one shard: independent streams per (seed, object, shard), reproducible."""
    entropy = [int(generator_seed) & 0xFFFFFFFF, zlib.crc32(object_name.encode()), int(shard_index)]
    return np.random.default_rng(np.random.SeedSequence(entropy))


def within_tolerance(starts: np.ndarray, goals: np.ndarray, pos_tolerance_m: float = POS_TOLERANCE_M,
                     orient_tolerance: float = ORIENT_TOLERANCE) -> np.ndarray:
    """True where the pair already meets the success test (nothing to do)."""
    e_p = np.linalg.norm(goals[:, POS] - starts[:, POS], axis=1)
    e_q = orientation_error_many(starts[:, QUAT], goals[:, QUAT])
    return (e_p < pos_tolerance_m) & (e_q < orient_tolerance)


def _uniform_positions(rng: np.random.Generator, n: int, half: tuple[float, float, float]) -> np.ndarray:
    h = np.asarray(half, dtype=float)
    return rng.uniform(-h, h, size=(n, 3))


def _raw_pairs(rng: np.random.Generator, n: int, cfg: PairSamplingConfig) -> tuple[np.ndarray, np.ndarray]:
    half = cfg.pos_half_extent_m
    pa = _uniform_positions(rng, n, half)
    pb = _uniform_positions(rng, n, half)
    qa = random_quat_many(rng, n)
    if cfg.rel_rot == REL_ROT_UNIFORM_ANGLE:
        axes = random_unit_vectors(rng, n)
        angles = rng.uniform(0.0, cfg.max_rel_rot_rad, size=n)
        qb = quat_mul_many(quat_from_axis_angle_many(axes, angles), qa)
    else:
        qb = random_quat_many(rng, n)
    return np.concatenate([pa, canonical(qa)], axis=1), np.concatenate([pb, canonical(qb)], axis=1)


def sample_pairs(rng: np.random.Generator, n: int, cfg: PairSamplingConfig | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``n`` start/goal pairs as described in the module docstring; trivial pairs are redrawn."""
    cfg = cfg or PairSamplingConfig()
    if n < 0:
        raise ValueError("n must be non-negative")
    got_s: list[np.ndarray] = []
    got_g: list[np.ndarray] = []
    have = 0
    for _ in range(_MAX_REDRAW_ROUNDS):
        if have >= n:
            break
        m = n - have
        s, g = _raw_pairs(rng, m, cfg)
        keep = ~within_tolerance(s, g, cfg.pos_tolerance_m, cfg.orient_tolerance)
        if cfg.rel_rot == REL_ROT_HAAR and cfg.max_rel_rot_rad < math.pi:
            keep &= quat_angle_many(s[:, QUAT], g[:, QUAT]) <= cfg.max_rel_rot_rad
        got_s.append(s[keep])
        got_g.append(g[keep])
        have += int(keep.sum())
    else:
        raise RuntimeError("could not draw enough non-trivial pairs; is the sampling range degenerate?")
    if not got_s:
        return np.zeros((0, 7)), np.zeros((0, 7))
    return np.concatenate(got_s)[:n], np.concatenate(got_g)[:n]


def perturb_poses(rng: np.random.Generator, poses: np.ndarray, pos_noise_m: float, rot_noise_rad: float,
                  pos_half_extent_m: tuple[float, float, float] = DATA_POS_HALF_EXTENT_M) -> np.ndarray:
    """Gaussian position noise (σ per axis, clipped into the box) and a world-frame rotation about
    a random axis by |N(0, rot_noise_rad)|."""
    poses = np.asarray(poses, dtype=float)
    n = poses.shape[0]
    h = np.asarray(pos_half_extent_m, dtype=float)
    pos = np.clip(poses[:, POS] + rng.normal(0.0, pos_noise_m, size=(n, 3)), -h, h)
    angles = np.abs(rng.normal(0.0, rot_noise_rad, size=n))
    dq = quat_from_axis_angle_many(random_unit_vectors(rng, n), angles)
    q = canonical(quat_mul_many(dq, poses[:, QUAT]))
    return np.concatenate([pos, q], axis=1)


def rebalance_pairs(rng: np.random.Generator, starts: np.ndarray, goals: np.ndarray, per_pair: int = 1,
                    pos_noise_m: float = REBALANCE_POS_NOISE_M, rot_noise_rad: float = REBALANCE_ROT_NOISE_RAD,
                    cfg: PairSamplingConfig | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``per_pair`` noisy copies of each given (positive) pair: ``(starts', goals', parent)``,
    ``parent[i]`` the index of the pair it was drawn near. Copies that fall within tolerance
    are redrawn."""
    cfg = cfg or PairSamplingConfig()
    starts = np.asarray(starts, dtype=float)
    goals = np.asarray(goals, dtype=float)
    if starts.shape != goals.shape or starts.ndim != 2 or starts.shape[1] != 7:
        raise ValueError(f"starts and goals must both be (N, 7), got {starts.shape} and {goals.shape}")
    parent = np.repeat(np.arange(starts.shape[0]), per_pair)
    out_s = np.empty((parent.size, 7))
    out_g = np.empty((parent.size, 7))
    todo = np.arange(parent.size)
    for _ in range(_MAX_REDRAW_ROUNDS):
        if todo.size == 0:
            break
        src = parent[todo]
        s = perturb_poses(rng, starts[src], pos_noise_m, rot_noise_rad, cfg.pos_half_extent_m)
        g = perturb_poses(rng, goals[src], pos_noise_m, rot_noise_rad, cfg.pos_half_extent_m)
        out_s[todo], out_g[todo] = s, g
        todo = todo[within_tolerance(s, g, cfg.pos_tolerance_m, cfg.orient_tolerance)]
    else:
        raise RuntimeError("could not draw non-trivial rebalanced pairs; the parents are within tolerance")
    return out_s, out_g, parent
