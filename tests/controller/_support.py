"""Independent helpers for the controller-core tests: a nominal grasp, random configurations,
a rigid-body model of each roller built only from the hand specification, and an ideal
rolling-sphere plant for closed-loop checks."""

from __future__ import annotations

import math

import numpy as np

from rg_common import hand
from rg_common.geometry import Pose, quat_from_rotvec, quat_mul

NOMINAL_BASE_RAD = math.radians(3.5)
"""Opens the fingers so the rollers touch a 68 mm cube (0.048 + L sin(3.5 deg) = 0.034 + r)."""
NOMINAL_PALM_M = 0.0095
"""Palm roller top at the cube's bottom face (-0.034 m)."""


def idx(finger: str, kind: str) -> int:
    return hand.JOINT_INDEX[f"{finger}_{kind}"]


def nominal_joints() -> np.ndarray:
    q = np.zeros(hand.N_JOINTS)
    for f in hand.FINGERS:
        q[idx(f.name, "base")] = NOMINAL_PALM_M if f.is_palm else NOMINAL_BASE_RAD
    return q


def random_joints(rng: np.random.Generator, roller_span: float = 20.0) -> np.ndarray:
    q = np.empty(hand.N_JOINTS)
    for i, j in enumerate(hand.JOINTS):
        lo, hi = (j.lower, j.upper) if math.isfinite(j.upper) else (-roller_span, roller_span)
        q[i] = rng.uniform(lo, hi)
    return q


def random_unit(rng: np.random.Generator, n: int | None = None) -> np.ndarray:
    v = rng.normal(size=(3,) if n is None else (n, 3))
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def rodrigues(axis, angle: float) -> np.ndarray:
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k


def roller_body(finger: hand.FingerSpec, base: float, pivot: float, roller: float) -> tuple[np.ndarray, np.ndarray]:
    """(origin, rotation) of the roller body: the finger link ([z1, z2, d], identity for the
    palm), turned by the pivot about z2, then spun by the roller angle about its axis."""
    centre, z2, d = hand.finger_frames(finger, base)
    link = np.eye(3) if finger.is_palm else np.column_stack([finger.base_axis, z2, d])
    rot = rodrigues(z2, pivot) @ link
    return centre, rodrigues(hand.roller_axis(finger, base, pivot), roller) @ rot


def material_displacement(q0: np.ndarray, q1: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(4, 3) displacement of the roller-body points (4, 3) that sit at ``points`` at q0."""
    out = np.empty((len(hand.FINGERS), 3))
    for i, f in enumerate(hand.FINGERS):
        j = [idx(f.name, k) for k in ("base", "pivot", "roller")]
        c0, r0 = roller_body(f, *q0[j])
        c1, r1 = roller_body(f, *q1[j])
        out[i] = c1 + r1 @ (r0.T @ (points[i] - c0)) - points[i]
    return out


def rolling_sphere_update(pose: Pose, centre: np.ndarray, contacts: np.ndarray, displacements: np.ndarray) -> Pose:
    """Ideal rolling without slip: the object twist (dp, dtheta) whose contact-point motion
    dp + dtheta x (p_c - centre) best matches the rollers' material displacements."""
    rows, rhs = [], []
    for p, dx in zip(contacts, displacements):
        r = p - centre
        skew_r = np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])
        rows.append(np.hstack([np.eye(3), -skew_r]))  # dtheta x r = -[r]x dtheta
        rhs.append(dx)
    sol, *_ = np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=None)
    return Pose.of(pose.position + sol[:3], quat_mul(quat_from_rotvec(sol[3:]), pose.quat))
