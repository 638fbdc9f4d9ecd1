"""SE(3) and quaternion helpers. Quaternions are ``[w, x, y, z]`` unit quaternions.

Pure numpy. Rerun wants ``xyzw``: :func:`wxyz_to_xyzw` is the one place that converts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

QUAT_NORM_TOLERANCE = 1e-3
"""A wire quaternion may deviate this much from unit norm before it is rejected."""
_EPS = 1e-12


def quat_normalize(q) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    n = float(np.linalg.norm(q))
    if not math.isfinite(n) or n < _EPS:
        raise ValueError(f"quaternion of norm {n} cannot be normalised")
    return q / n


def quat_identity() -> np.ndarray:
    return np.array([1.0, 0.0, 0.0, 0.0])


def quat_conj(q) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    return np.array([q[0], -q[1], -q[2], -q[3]])


def quat_mul(a, b) -> np.ndarray:
    """Hamilton product a * b (apply b first, then a, when rotating vectors)."""
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


def quat_from_axis_angle(axis, angle_rad: float) -> np.ndarray:
    axis = np.asarray(axis, dtype=float)
    n = float(np.linalg.norm(axis))
    if n < _EPS:
        return quat_identity()
    h = 0.5 * angle_rad
    return np.concatenate([[math.cos(h)], math.sin(h) * axis / n])


def quat_from_rotvec(rotvec) -> np.ndarray:
    rv = np.asarray(rotvec, dtype=float)
    return quat_from_axis_angle(rv, float(np.linalg.norm(rv)))


def quat_to_rotvec(q) -> np.ndarray:
    """Rotation vector (axis * angle, angle in [0, pi]) of a unit quaternion."""
    q = quat_normalize(q)
    if q[0] < 0:
        q = -q
    s = float(np.linalg.norm(q[1:]))
    if s < _EPS:
        return 2.0 * q[1:]  # small-angle limit
    angle = 2.0 * math.atan2(s, q[0])
    return q[1:] / s * angle


def quat_to_matrix(q) -> np.ndarray:
    w, x, y, z = quat_normalize(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def quat_from_matrix(m) -> np.ndarray:
    """Unit quaternion (w >= 0) of a rotation matrix (Shepperd's method)."""
    m = np.asarray(m, dtype=float)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    q = quat_normalize(q)
    return -q if q[0] < 0 else q


def quat_rotate(q, v) -> np.ndarray:
    return quat_to_matrix(q) @ np.asarray(v, dtype=float)


def quat_angle_between(a, b) -> float:
    """Rotation angle in [0, pi] between two orientations."""
    d = abs(float(np.dot(quat_normalize(a), quat_normalize(b))))
    return 2.0 * math.acos(min(1.0, d))


def orientation_error(q_desired, q_current) -> float:
    """Paper eq. 5: min(|q_d - q_c|, |q_d + q_c|) / sqrt(2) = sqrt(2) sin(theta / 4), in [0, 1]."""
    qd = quat_normalize(q_desired)
    qc = quat_normalize(q_current)
    return min(float(np.linalg.norm(qd - qc)), float(np.linalg.norm(qd + qc))) / math.sqrt(2.0)


def quat_slerp(a, b, t: float) -> np.ndarray:
    a = quat_normalize(a)
    b = quat_normalize(b)
    d = float(np.dot(a, b))
    if d < 0:
        b, d = -b, -d
    if d > 1.0 - 1e-9:
        return quat_normalize(a + t * (b - a))
    theta = math.acos(d)
    return (math.sin((1 - t) * theta) * a + math.sin(t * theta) * b) / math.sin(theta)


def random_quat(rng: np.random.Generator) -> np.ndarray:
    """Uniform on SO(3) (normalised 4-D Gaussian), w >= 0."""
    q = rng.normal(size=4)
    q = q / np.linalg.norm(q)
    return -q if q[0] < 0 else q


def wxyz_to_xyzw(q) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    return np.array([q[1], q[2], q[3], q[0]])


@dataclass(frozen=True)
class Pose:
    """A rigid pose in the grasp frame: position in metres and a unit quaternion (wxyz)."""

    pos_m: tuple[float, float, float]
    quat_wxyz: tuple[float, float, float, float]

    @staticmethod
    def identity() -> "Pose":
        return Pose((0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0))

    @staticmethod
    def of(pos_m, quat_wxyz) -> "Pose":
        q = quat_normalize(quat_wxyz)
        return Pose(tuple(float(x) for x in pos_m), tuple(float(x) for x in q))  # type: ignore[arg-type]

    @property
    def position(self) -> np.ndarray:
        return np.asarray(self.pos_m, dtype=float)

    @property
    def quat(self) -> np.ndarray:
        return np.asarray(self.quat_wxyz, dtype=float)

    def matrix(self) -> np.ndarray:
        t = np.eye(4)
        t[:3, :3] = quat_to_matrix(self.quat)
        t[:3, 3] = self.position
        return t

    def compose(self, other: "Pose") -> "Pose":
        """self * other."""
        q = quat_mul(self.quat, other.quat)
        p = self.position + quat_rotate(self.quat, other.position)
        return Pose.of(p, q)

    def inverse(self) -> "Pose":
        qi = quat_conj(self.quat)
        return Pose.of(-quat_rotate(qi, self.position), qi)

    def transform_points(self, points) -> np.ndarray:
        pts = np.asarray(points, dtype=float)
        return pts @ quat_to_matrix(self.quat).T + self.position

    def to_dict(self) -> dict:
        return {"pos_m": list(self.pos_m), "quat_wxyz": list(self.quat_wxyz)}


def pose_errors(goal: Pose, current: Pose) -> tuple[float, float]:
    """(position error in m, paper eq. 5 orientation error)."""
    return (
        float(np.linalg.norm(goal.position - current.position)),
        orientation_error(goal.quat, current.quat),
    )
