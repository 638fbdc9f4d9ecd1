"""Fusion of tag poses (camera) and gyro samples (IMU): an error-state Kalman filter on SO(3).

Orientation: the state is the object's orientation ``q`` (object -> grasp frame) and the gyro
bias ``b`` (IMU frame); the filter runs on their 6-dimensional error (a rotation vector in the
object frame, and the bias error), the multiplicative EKF of spacecraft attitude estimation:

* propagate with every gyro sample: ``q <- q * exp(R_oi (w - b) dt)``, ``P <- F P F^T + Q``;
* correct with every tag pose: residual ``log(q^-1 q_tag)`` (object frame), covariance from
  the PnP fit, Mahalanobis gate (a pose failing it is rejected; after ``reinit_after_rejects``
  rejections in a row the filter restarts from the tags, which are then the better guess);
  the bias is observed through the residuals, so gyro bias and drift are corrected while
  tags are visible and orientation continues on the bias-corrected gyro when none are.

Position comes from the tags only (the IMU's accelerometer is not integrated): a
constant-velocity Kalman filter per axis, extrapolated to the output time.

Latency: every sample carries its measurement stamp. The filter keeps the states after each
gyro sample for ``history_s``; a camera pose, which arrives later than the gyro samples after
its exposure, is applied at its exposure time in the past and the gyro samples since are
replayed, so the output (at the newest gyro stamp) includes it without a lag. A camera pose
newer than the newest gyro sample waits for the gyro (or, once the IMU is silent for
``imu_timeout_s``, is applied with the orientation held).

``R_oi`` is the IMU's mounting in the object: it starts at the tag layout's nominal
``imu_pose`` and is estimated while tags are visible (``_align``: rotations seen by the tags
against rotations integrated by the gyro, a Wahba problem with the nominal mounting as a
prior). On the synthetic test trajectory a 2.9 deg mounting error drops to 1.1 deg in 10 s and
0.7 deg in 20 s, and the drift over a 3 s dropout from 6.2 to 2.6 deg.

Pure: no clock (times are stamps), no I/O.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

from rg_common.geometry import Pose, quat_conj, quat_from_rotvec, quat_mul, quat_normalize, quat_to_matrix, quat_to_rotvec


def _log(q: np.ndarray) -> np.ndarray:
    q = q if q[0] >= 0 else -q
    return quat_to_rotvec(q)


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _exp_matrix(v: np.ndarray) -> np.ndarray:
    return quat_to_matrix(quat_from_rotvec(v))


@dataclass(frozen=True)
class FusionConfig:
    gyro_noise_rad_s_rt_hz: float = math.radians(0.015)
    """Gyro angle random walk (rate noise density), rad/s/sqrt(Hz)."""
    gyro_bias_walk_rad_s2_rt_hz: float = math.radians(0.005)
    """Bias instability modelled as a random walk, rad/s^2/sqrt(Hz)."""
    bias_init_sigma_rad_s: float = math.radians(1.0)
    rot_init_sigma_rad: float = math.radians(2.0)
    tag_rot_sigma_floor_rad: float = math.radians(0.15)
    tag_pos_sigma_floor_m: float = 0.3e-3
    accel_sigma_m_s2: float = 0.02
    """Position process noise: white acceleration of the constant-velocity model."""
    vel_max_m_s: float = 0.2
    gate_chi2: float = 16.27
    """Chi-square (3 dof, p = 0.001) gate on the orientation residual."""
    pos_gate_m: float = 0.01
    reinit_after_rejects: int = 3
    stale_after_s: float = 0.3
    """No tag for longer than this: the position is stale (orientation continues on the gyro)."""
    history_s: float = 1.0
    imu_timeout_s: float = 0.2
    max_gyro_dt_s: float = 0.1
    """A gap between gyro samples longer than this is not integrated (the orientation is held)."""
    no_gyro_rate_sigma_rad_s: float = 1.0
    """Without gyro samples the orientation is held, with this much rotation rate allowed for."""
    max_rate_rad_s: float = 35.0
    """Gyro readings beyond this (2000 deg/s, the sensor's range) are rejected as corrupt."""
    imu_in_object: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    """Quaternion of the IMU frame in the object frame (nominal; refined online, below)."""
    align_window_rad: float = math.radians(6.0)
    """Alignment: a pair (rotation seen by the tags, rotation integrated by the gyro) is taken
    each time the object has turned this much since the last one."""
    align_prior_weight: float = 2.0
    """Weight (in pairs of a 6 deg turn) of the nominal mounting: what the motion does not
    show (rotation about a single axis leaves the mounting about it unseen) stays nominal."""
    align_min_pairs: int = 3
    align_gate_frac: float = 0.2
    """A pair whose turns differ by more than this fraction of the turn is not used."""


@dataclass(frozen=True)
class TagMeasurement:
    stamp_s: float
    pose: Pose
    """The object's pose in the grasp frame from the tags."""
    cov: np.ndarray
    """6 x 6: (rotation error in the grasp frame, left perturbation [rad]; position [m])."""
    tags: int


@dataclass(frozen=True)
class FusedPose:
    stamp_s: float
    pose: Pose
    pos_sigma_m: float
    rot_sigma_rad: float
    tag_age_s: float
    stale: bool
    tags: int


@dataclass
class _State:
    t: float
    q: np.ndarray
    b: np.ndarray
    P: np.ndarray


class FusionFilter:
    def __init__(self, cfg: FusionConfig = FusionConfig()):
        self.cfg = cfg
        self.R_oi_nominal = quat_to_matrix(np.asarray(cfg.imu_in_object, dtype=float))
        self.R_oi = self.R_oi_nominal.copy()
        self._align_H = np.zeros((3, 3))
        self.align_pairs = 0
        self._anchor: tuple[float, np.ndarray] | None = None  # (t, tag orientation) of the last pair
        self._hist: list[_State] = []
        self._gyro: list[tuple[float, np.ndarray]] = []  # (t, w_imu), sorted
        self._pending: list[TagMeasurement] = []
        self._pos: tuple[float, np.ndarray, np.ndarray] | None = None  # (t, x[6], P 6x6)
        self.last_tag_s = -math.inf
        self.last_tags = 0
        self.rejects_in_row = 0
        self.counts = {"gyro": 0, "gyro_rejected": 0, "tags": 0, "tags_rejected": 0, "tags_late": 0, "reinit": 0}

    # ------------------------------------------------------------ state
    @property
    def initialized(self) -> bool:
        return bool(self._hist)

    @property
    def bias(self) -> np.ndarray:
        return self._hist[-1].b.copy() if self._hist else np.zeros(3)

    def _propagate(self, s: _State, t: float, w_imu: np.ndarray | None) -> _State:
        dt = t - s.t
        if dt <= 0:
            return _State(t, s.q, s.b, s.P)
        c = self.cfg
        blind = w_imu is None or dt > c.max_gyro_dt_s
        w = np.zeros(3) if blind else self.R_oi @ (w_imu - s.b)
        q = quat_normalize(quat_mul(s.q, quat_from_rotvec(w * dt)))
        F = np.eye(6)
        F[:3, :3] = _exp_matrix(-w * dt)
        F[:3, 3:] = -self.R_oi * dt
        Q = np.zeros((6, 6))
        Q[:3, :3] = np.eye(3) * (c.no_gyro_rate_sigma_rad_s ** 2 * dt * dt if blind else c.gyro_noise_rad_s_rt_hz ** 2 * dt)
        Q[3:, 3:] = np.eye(3) * c.gyro_bias_walk_rad_s2_rt_hz ** 2 * dt
        return _State(t, q, s.b.copy(), F @ s.P @ F.T + Q)

    def _init(self, m: TagMeasurement) -> None:
        c = self.cfg
        P = np.diag([c.rot_init_sigma_rad ** 2] * 3 + [c.bias_init_sigma_rad_s ** 2] * 3)
        b = self._hist[-1].b.copy() if self._hist else np.zeros(3)
        s = _State(m.stamp_s, m.pose.quat.copy(), b, P)
        self._hist = [s]
        for t, w in self._gyro:
            if t > m.stamp_s:
                self._hist.append(self._propagate(self._hist[-1], t, w))
        self._pos = None
        self._update_position(m)
        self.rejects_in_row = 0
        self._anchor = None  # no alignment pair across a restart (the object may have been moved)

    # ------------------------------------------------------------ inputs
    def add_gyro(self, stamp_s: float, w_imu) -> str:
        """One gyro sample (rad/s, IMU frame, average over the interval ending at ``stamp_s``).
        Returns "" when used, else why it was rejected."""
        w = np.asarray(w_imu, dtype=float)
        if w.shape != (3,) or not np.all(np.isfinite(w)) or not math.isfinite(stamp_s):
            self.counts["gyro_rejected"] += 1
            return "non-finite gyro sample"
        if np.max(np.abs(w)) > self.cfg.max_rate_rad_s:
            self.counts["gyro_rejected"] += 1
            return f"gyro rate {np.max(np.abs(w)):.1f} rad/s beyond the sensor's range"
        if self._gyro and stamp_s <= self._gyro[-1][0]:
            self.counts["gyro_rejected"] += 1
            return "gyro sample out of order"
        self._gyro.append((stamp_s, w))
        self.counts["gyro"] += 1
        if self._hist:
            self._hist.append(self._propagate(self._hist[-1], stamp_s, w))
        self._trim(stamp_s)
        self._flush_pending(force=False)
        return ""

    def add_tags(self, m: TagMeasurement) -> str:
        """A pose from the tags at its exposure time. Returns "" when used, else why not."""
        if not (np.all(np.isfinite(m.cov)) and math.isfinite(m.stamp_s)):
            return "non-finite tag measurement"
        self._pending.append(m)
        self._pending.sort(key=lambda x: x.stamp_s)
        return self._flush_pending(force=False)

    def _flush_pending(self, force: bool) -> str:
        why = ""
        newest_gyro = self._gyro[-1][0] if self._gyro else -math.inf
        while self._pending:
            m = self._pending[0]
            imu_silent = m.stamp_s - newest_gyro > self.cfg.imu_timeout_s
            if self._hist and m.stamp_s > self._hist[-1].t and not imu_silent and not force:
                break  # wait for the gyro to pass the exposure
            self._pending.pop(0)
            why = self._apply(m)
        return why

    def _trim(self, now: float) -> None:
        keep = now - self.cfg.history_s
        if self._gyro and self._gyro[0][0] < keep:
            i = bisect.bisect_left([t for t, _ in self._gyro], keep)
            del self._gyro[:i]
        if len(self._hist) > 1 and self._hist[0].t < keep:
            i = bisect.bisect_left([s.t for s in self._hist], keep)
            del self._hist[:max(0, min(i, len(self._hist) - 1))]

    # ------------------------------------------------------------ the update
    def _rot_cov_body(self, m: TagMeasurement, q: np.ndarray) -> np.ndarray:
        R = quat_to_matrix(q)
        Rm = R.T @ m.cov[:3, :3] @ R
        floor = self.cfg.tag_rot_sigma_floor_rad ** 2
        return Rm + np.eye(3) * floor

    def _apply(self, m: TagMeasurement) -> str:
        self.counts["tags"] += 1
        if not self._hist:
            self._init(m)
            self._mark_tags(m)
            return ""
        if m.stamp_s < self._hist[0].t:
            self.counts["tags_late"] += 1
            return f"tag pose {self._hist[-1].t - m.stamp_s:.3f} s older than the filter's history"
        times = [s.t for s in self._hist]
        j = bisect.bisect_right(times, m.stamp_s) - 1
        gyro_t = [t for t, _ in self._gyro]
        g = bisect.bisect_right(gyro_t, m.stamp_s)
        w_next = self._gyro[g][1] if g < len(self._gyro) else None
        s = self._propagate(self._hist[j], m.stamp_s, w_next)
        # orientation residual in the object frame
        r = _log(quat_mul(quat_conj(s.q), m.pose.quat))
        Rm = self._rot_cov_body(m, s.q)
        S = s.P[:3, :3] + Rm
        d2 = float(r @ np.linalg.solve(S, r))
        pos_jump = self._pos_residual(m)
        if d2 > self.cfg.gate_chi2 or pos_jump > self.cfg.pos_gate_m:
            self.rejects_in_row += 1
            self.counts["tags_rejected"] += 1
            if self.rejects_in_row >= self.cfg.reinit_after_rejects:
                self.counts["reinit"] += 1
                self._init(m)
                self._mark_tags(m)
                return "filter restarted from the tags after repeated rejections"
            return f"tag pose rejected (orientation residual {math.degrees(np.linalg.norm(r)):.1f} deg, chi2 {d2:.1f}; position jump {pos_jump * 1e3:.1f} mm)"
        self.rejects_in_row = 0
        H = np.zeros((3, 6))
        H[:, :3] = np.eye(3)
        K = s.P @ H.T @ np.linalg.inv(S)
        dx = K @ r
        q = quat_normalize(quat_mul(s.q, quat_from_rotvec(dx[:3])))
        b = s.b + dx[3:]
        IKH = np.eye(6) - K @ H
        P = IKH @ s.P @ IKH.T + K @ Rm @ K.T
        upd = _State(m.stamp_s, q, b, 0.5 * (P + P.T))
        # replay the gyro samples after the exposure
        rest = [upd]
        for t, w in self._gyro[g:]:
            rest.append(self._propagate(rest[-1], t, w))
        self._hist = self._hist[:j + 1] + rest
        self._update_position(m)
        self._mark_tags(m)
        self._align(m, upd.b)
        return ""

    # ------------------------------------------------------------ IMU-to-object alignment
    def _align(self, m: TagMeasurement, bias: np.ndarray) -> None:
        """Refine R_oi from the tags: between two tag poses the object turned by theta_o (object
        frame) while the bias-corrected gyro integrated theta_i (IMU frame), and theta_o = R_oi
        theta_i. R_oi maximises sum theta_o^T R theta_i + w tr(R^T R_nominal) (Kabsch/Wahba with the
        nominal mounting as a prior), by SVD."""
        if self._anchor is None or not self._gyro or self._anchor[0] < self._gyro[0][0]:
            self._anchor = (m.stamp_s, m.pose.quat.copy())
            return
        t_a, q_a = self._anchor
        theta_o = _log(quat_mul(quat_conj(q_a), m.pose.quat))
        if np.linalg.norm(theta_o) < self.cfg.align_window_rad:
            return
        q_i = np.array([1.0, 0.0, 0.0, 0.0])
        t_prev = t_a
        for t, w in self._gyro:
            if t <= t_a:
                continue
            t_end = min(t, m.stamp_s)
            q_i = quat_mul(q_i, quat_from_rotvec((w - bias) * (t_end - t_prev)))
            t_prev = t_end
            if t >= m.stamp_s:
                break
        theta_i = _log(q_i)
        self._anchor = (m.stamp_s, m.pose.quat.copy())
        if np.linalg.norm(theta_o - self.R_oi @ theta_i) > self.cfg.align_gate_frac * np.linalg.norm(theta_o):
            return  # the tags and the gyro disagree on the turn itself (a moved object, a gap): no pair
        self._align_H += np.outer(theta_o, theta_i)
        self.align_pairs += 1
        if self.align_pairs < self.cfg.align_min_pairs:
            return
        prior = self.cfg.align_prior_weight * self.cfg.align_window_rad ** 2
        U, _, Vt = np.linalg.svd(self._align_H + prior * self.R_oi_nominal)
        D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
        self.R_oi = U @ D @ Vt

    def _mark_tags(self, m: TagMeasurement) -> None:
        self.last_tag_s = max(self.last_tag_s, m.stamp_s)
        self.last_tags = m.tags

    # ------------------------------------------------------------ position
    def _pos_predict(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        assert self._pos is not None
        t0, x, P = self._pos
        dt = max(0.0, t - t0)
        F = np.eye(6)
        F[:3, 3:] = np.eye(3) * dt
        a2 = self.cfg.accel_sigma_m_s2 ** 2
        G = np.block([[np.eye(3) * dt ** 3 / 3, np.eye(3) * dt ** 2 / 2], [np.eye(3) * dt ** 2 / 2, np.eye(3) * dt]]) * a2
        return F @ x, F @ P @ F.T + G

    def _pos_residual(self, m: TagMeasurement) -> float:
        if self._pos is None or m.stamp_s - self._pos[0] > self.cfg.stale_after_s:
            return 0.0
        x, _ = self._pos_predict(m.stamp_s)
        return float(np.linalg.norm(m.pose.position - x[:3]))

    def _update_position(self, m: TagMeasurement) -> None:
        Rp = m.cov[3:, 3:] + np.eye(3) * self.cfg.tag_pos_sigma_floor_m ** 2
        if self._pos is None or m.stamp_s - self._pos[0] > self.cfg.stale_after_s:
            P = np.zeros((6, 6))
            P[:3, :3] = Rp
            P[3:, 3:] = np.eye(3) * (0.02) ** 2
            self._pos = (m.stamp_s, np.concatenate([m.pose.position, np.zeros(3)]), P)
            return
        if m.stamp_s < self._pos[0]:
            return  # out of order: the newer pose already counted
        x, P = self._pos_predict(m.stamp_s)
        H = np.zeros((3, 6))
        H[:, :3] = np.eye(3)
        S = P[:3, :3] + Rp
        K = P @ H.T @ np.linalg.inv(S)
        x = x + K @ (m.pose.position - x[:3])
        x[3:] = np.clip(x[3:], -self.cfg.vel_max_m_s, self.cfg.vel_max_m_s)
        P = (np.eye(6) - K @ H) @ P
        self._pos = (m.stamp_s, x, 0.5 * (P + P.T))

    # ------------------------------------------------------------ output
    def output(self) -> FusedPose | None:
        """The fused pose at the newest gyro stamp (or the newest tag time without an IMU)."""
        if not self._hist or self._pos is None:
            return None
        s = self._hist[-1]
        t = s.t
        age = t - self.last_tag_s
        stale = age > self.cfg.stale_after_s or self.rejects_in_row > 0
        """Also stale while the tags contradict the estimate (the object was moved, e.g. by a reset,
        or a frame was wrong): the controller holds until a tag pose agrees or the filter restarts."""
        if stale:  # no extrapolation of a position nobody has seen for a while
            x, P = self._pos[1], self._pos[2]
        else:
            x, P = self._pos_predict(t)
        pos_sigma = float(np.sqrt(max(np.linalg.eigvalsh(P[:3, :3]).max(), 0.0)))
        rot_sigma = float(np.sqrt(max(np.linalg.eigvalsh(s.P[:3, :3]).max(), 0.0)))
        return FusedPose(t, Pose.of(x[:3], s.q), pos_sigma, rot_sigma, max(age, 0.0), stale, self.last_tags if not stale else 0)
