"""Forward kinematics of the four fingers, stacked into (4, 3) arrays.

The formulas live once, in :mod:`rg_common.hand` (``finger_frames``, ``roller_axis``); this
module only evaluates them per finger and stacks the results, so the rest of the core works
on arrays indexed by finger (order of ``hand.FINGERS``: A, B, C, D = palm).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rg_common import hand

from .vec import cross

N_FINGERS = len(hand.FINGERS)
IS_PALM = np.array([f.is_palm for f in hand.FINGERS])
BASE_IDX = np.array([hand.JOINT_INDEX[f"{f.name}_{hand.JointKind.BASE.value}"] for f in hand.FINGERS])
PIVOT_IDX = np.array([hand.JOINT_INDEX[f"{f.name}_{hand.JointKind.PIVOT.value}"] for f in hand.FINGERS])
ROLLER_IDX = np.array([hand.JOINT_INDEX[f"{f.name}_{hand.JointKind.ROLLER.value}"] for f in hand.FINGERS])
BASE_POS_M = np.array([f.base_pos_m for f in hand.FINGERS], dtype=float)
"""Base hinge position (revolute) or carriage origin (palm)."""
BASE_AXIS = np.array([f.base_axis for f in hand.FINGERS], dtype=float)
"""z1 = n x z (revolute hinge axis) or +z (palm slide direction)."""


@dataclass(frozen=True, eq=False)
class FingerKinematics:
    """Per-finger geometry at one joint configuration; every array has shape (4, 3) or (4,)."""

    base: np.ndarray
    """Base joint positions (rad; palm: slide in m)."""
    pivot: np.ndarray
    roller: np.ndarray
    roller_centre: np.ndarray
    pivot_axis: np.ndarray
    """z2, through the roller centre."""
    direction: np.ndarray
    """Finger direction d (palm: +z)."""
    base_axis: np.ndarray
    """z1 (palm: the slide direction +z)."""
    roller_axis: np.ndarray
    """Spin axis at the current pivot angle."""
    pivot_zero_axis: np.ndarray
    """Roller axis at pivot 0 (the reference of the pivot angle)."""
    pivot_quarter_axis: np.ndarray
    """Roller axis at pivot +pi/2 (= z2 x pivot_zero_axis)."""


def split_joints(joints: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    q = np.asarray(joints, dtype=float)
    return q[BASE_IDX], q[PIVOT_IDX], q[ROLLER_IDX]


_Z = np.array([0.0, 0.0, 1.0])
_NORMAL = np.array([f.inward_normal for f in hand.FINGERS], dtype=float)
_PIVOT_REF = np.where(IS_PALM[:, None], np.array([1.0, 0.0, 0.0]), BASE_AXIS)
"""Roller axis at pivot 0: z1 for the revolute fingers, +x for the palm (hand.roller_axis)."""


def finger_frames(base: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(4, 3) roller centres, pivot axes z2 and finger directions d: ``hand.finger_frames`` for
    all fingers at once (the tests check they agree)."""
    b = np.asarray(base, dtype=float)[:, None]
    c, s = np.cos(b), np.sin(b)
    z2 = np.where(IS_PALM[:, None], _Z, _NORMAL * c + _Z * s)
    d = np.where(IS_PALM[:, None], _Z, _Z * c - _NORMAL * s)
    palm_centre = np.array([0.0, 0.0, hand.PALM_ROLLER_Z_AT_ZERO_M]) + _Z * b
    centre = np.where(IS_PALM[:, None], palm_centre, BASE_POS_M + hand.FINGER_LENGTH_M * d)
    return centre, z2, d


def roller_axes(base: np.ndarray, pivot: np.ndarray, z2: np.ndarray | None = None) -> np.ndarray:
    """(4, 3) roller spin axes for given base and pivot positions (``hand.roller_axis``)."""
    if z2 is None:
        z2 = finger_frames(base)[1]
    phi = np.asarray(pivot, dtype=float)[:, None]
    return _PIVOT_REF * np.cos(phi) + cross(z2, _PIVOT_REF) * np.sin(phi)


def forward_kinematics(joints: np.ndarray) -> FingerKinematics:
    """Roller centres, pivot, base and roller axes of all fingers from the 12 joint positions."""
    base, pivot, roller = split_joints(joints)
    centre, z2, d = finger_frames(base)
    return FingerKinematics(
        base=base,
        pivot=pivot,
        roller=roller,
        roller_centre=centre,
        pivot_axis=z2,
        direction=d,
        base_axis=BASE_AXIS.copy(),
        roller_axis=roller_axes(base, pivot, z2),
        pivot_zero_axis=_PIVOT_REF.copy(),
        pivot_quarter_axis=cross(z2, _PIVOT_REF),
    )


def base_motion(kin: FingerKinematics, points: np.ndarray) -> np.ndarray:
    """(4, 3) velocity of a point rigidly attached to each finger per unit base rate.

    Revolute: z1 x (p - p_b) (its norm is the point's distance from the base axis); palm: +z
    per metre of slide. Pivot and roller held.
    """
    lever = cross(kin.base_axis, points - BASE_POS_M)
    return np.where(IS_PALM[:, None], kin.base_axis, lever)
