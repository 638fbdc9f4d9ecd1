"""Pure core of the tracker: measurement models applied to a true pose.

The simulation-truth source turns the simulator's ground truth into what a tracker would
publish: optional Gaussian position noise and a random rotation of Gaussian angle about a
uniformly random axis, from an injected RNG.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rg_common.geometry import Pose, quat_from_rotvec, quat_mul


@dataclass(frozen=True)
class NoiseModel:
    pos_sigma_m: float = 0.0
    rot_sigma_rad: float = 0.0

    def __post_init__(self):
        if not (self.pos_sigma_m >= 0.0 and self.rot_sigma_rad >= 0.0):
            raise ValueError("noise sigmas must be finite and >= 0")


def perturb(pose: Pose, noise: NoiseModel, rng: np.random.Generator) -> Pose:
    """The pose as a tracker with this noise model would measure it."""
    if noise.pos_sigma_m == 0.0 and noise.rot_sigma_rad == 0.0:
        return pose
    dp = rng.normal(scale=noise.pos_sigma_m, size=3) if noise.pos_sigma_m > 0 else np.zeros(3)
    dq = quat_from_rotvec(rng.normal(scale=noise.rot_sigma_rad, size=3)) if noise.rot_sigma_rad > 0 else np.array([1.0, 0, 0, 0])
    return Pose.of(pose.position + dp, quat_mul(dq, pose.quat))
