"""The simulated IMU embedded in the object (like the paper's mbientlab MetaMotion).

Each sample, at ``rate_hz`` of simulated time: the gyro reading in the IMU frame (rad/s),
the average angular rate over the interval that ends at the sample (from the object's true
orientations, so integrating perfect readings gives back the true motion), plus

* a constant turn-on bias (``bias_sigma_rad_s`` per axis) and a bias random walk
  (``bias_walk_rad_s2_rt_hz``): the drift the tags must correct,
* white rate noise (``noise_rad_s_rt_hz``, sampled at ``rate_hz``),
* the mounting: the IMU frame is the layout's nominal ``imu_pose`` turned by a small
  mounting error (``mount_error_deg`` about a seeded random axis),

and the device's own orientation estimate (``quat_wxyz``: its gyro integrated from the true
start, in its own world frame, heading turned by ``heading_drift_rad_s``), as the MetaMotion's
sensor fusion streams it. Samples reach the stack ``latency_s`` (plus up to ``jitter_s``)
after their stamp, the Bluetooth link's delay; the sim app holds them back that long.

Pure: true orientations and times in, samples out; the generator is seeded by the caller.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rg_common.geometry import quat_conj, quat_from_axis_angle, quat_from_rotvec, quat_mul, quat_normalize, quat_to_matrix, quat_to_rotvec


@dataclass(frozen=True)
class ImuConfig:
    rate_hz: float = 100.0
    noise_rad_s_rt_hz: float = math.radians(0.015)
    bias_sigma_rad_s: float = math.radians(0.5)
    bias_walk_rad_s2_rt_hz: float = math.radians(0.002)
    mount_error_deg: float = 1.0
    heading_drift_rad_s: float = math.radians(1.0 / 60.0)
    latency_s: float = 0.020
    jitter_s: float = 0.008


@dataclass(frozen=True)
class ImuReading:
    stamp_s: float
    gyro_rad_s: np.ndarray
    quat_wxyz: np.ndarray
    arrival_s: float
    """When the sample reaches the stack (stamp + link latency)."""


class SimImu:
    def __init__(self, cfg: ImuConfig, imu_in_object_wxyz, rng: np.random.Generator):
        self.cfg = cfg
        self.rng = rng
        axis = rng.normal(size=3)
        mount_err = quat_from_axis_angle(axis, math.radians(cfg.mount_error_deg))
        self.imu_in_object = quat_normalize(quat_mul(np.asarray(imu_in_object_wxyz, dtype=float), mount_err))
        self.R_io = quat_to_matrix(self.imu_in_object).T  # object -> IMU
        self.bias = rng.normal(scale=cfg.bias_sigma_rad_s, size=3)
        self._last: tuple[float, np.ndarray] | None = None
        self._q_dev: np.ndarray | None = None
        self._t_first = 0.0
        self.period_s = 1.0 / cfg.rate_hz

    def restart(self) -> None:
        """The object was teleported: the next call only takes the new orientation."""
        self._last = None

    def due(self, t: float) -> bool:
        return self._last is None or t - self._last[0] >= self.period_s - 1e-9

    def sample(self, t: float, q_object: np.ndarray) -> ImuReading | None:
        """The reading at time ``t`` given the object's true orientation (None for the first call)."""
        q = np.asarray(q_object, dtype=float)
        if self._last is None:
            self._last = (t, q)
            self._q_dev = quat_mul(q, self.imu_in_object)
            self._t_first = t
            return None
        t0, q0 = self._last
        dt = t - t0
        self._last = (t, q)
        dq = quat_mul(quat_conj(q0), q)
        dq = dq if dq[0] >= 0 else -dq
        w_obj = quat_to_rotvec(dq) / dt
        c = self.cfg
        self.bias = self.bias + self.rng.normal(scale=c.bias_walk_rad_s2_rt_hz * math.sqrt(dt), size=3)
        noise = self.rng.normal(scale=c.noise_rad_s_rt_hz / math.sqrt(dt), size=3)
        gyro = self.R_io @ w_obj + self.bias + noise
        assert self._q_dev is not None
        self._q_dev = quat_normalize(quat_mul(self._q_dev, quat_from_rotvec(gyro * dt)))
        heading = quat_from_axis_angle([0.0, 0.0, 1.0], c.heading_drift_rad_s * (t - self._t_first))
        arrival = t + c.latency_s + self.rng.uniform(0.0, c.jitter_s)
        return ImuReading(t, gyro, quat_mul(heading, self._q_dev), arrival)
