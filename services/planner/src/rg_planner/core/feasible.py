"""Grasp feasibility of many poses at once, for the RRT's candidate sampling (issue 20).

``rg_common.feasibility.grasp_feasibility(shape, pose).ok`` says whether the open hand can close
on the object at a pose: the pose lies in the workspace box (grown by a 5 mm margin) and, for
every finger, the roller sphere is clear of the object with the finger fully open and touches
or overlaps it fully closed. It also finds each finger's contact coordinate by 30 bisection
steps, one pose per call: 30-45 ms a pose on this machine, too slow for a planner that draws
~300 candidates per query. :class:`GraspFeasibility` answers the same ``ok`` for a batch of
poses with the same closed-form distances (``rg_common.contact_geometry``) and the same finger
positions, without the bisection (which only locates the contact): the two roller positions per
finger are constants, so a batch is one ``closest_point`` call on ``poses x 8`` sphere centres
moved into the object frame. ``tests/planner/test_feasible.py`` checks it against
``grasp_feasibility`` pose by pose on every object.

Pure (numpy and rg_common).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
from rg_common import hand
from rg_common.contact_geometry import BoxShape, closest_point, object_shape
from rg_common.quat import POS, QUAT, quat_to_matrix_many

WORKSPACE_MARGIN_M = 0.005
"""grasp_feasibility's default margin on the workspace box."""


def _roller_centres(bases: np.ndarray) -> np.ndarray:
    return np.array([hand.finger_frames(f, float(b))[0] for f, b in zip(hand.FINGERS, bases)])


@dataclass(frozen=True)
class GraspFeasibility:
    """``self(poses)``: ``(n, 7)`` pose rows ``[x, y, z, w, qx, qy, qz]`` -> ``(n,)`` bool, True
    where ``grasp_feasibility(shape, pose).ok`` would be."""

    shape: BoxShape
    workspace_margin_m: float = WORKSPACE_MARGIN_M
    _centres: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        is_palm = np.array([f.is_palm for f in hand.FINGERS])
        base_idx = np.array([hand.JOINT_INDEX[f"{f.name}_base"] for f in hand.FINGERS])
        lower, upper = hand.JOINT_LOWER[base_idx], hand.JOINT_UPPER[base_idx]
        free = np.where(is_palm, lower, upper)  # fully open
        blocked = np.where(is_palm, upper, lower)  # fully closed
        object.__setattr__(self, "_centres", np.vstack([_roller_centres(free), _roller_centres(blocked)]))  # (8, 3)

    def __call__(self, poses: np.ndarray) -> np.ndarray:
        poses = np.asarray(poses, dtype=float)
        if poses.ndim != 2 or poses.shape[1] != 7:
            raise ValueError(f"poses must be (n, 7), got {poses.shape}")
        n = poses.shape[0]
        if n == 0:
            return np.zeros(0, dtype=bool)
        half = np.asarray(hand.WORKSPACE_HALF_EXTENT_M) + self.workspace_margin_m
        inside = np.all(np.abs(poses[:, POS]) <= half, axis=1)
        rot = quat_to_matrix_many(poses[:, QUAT])  # (n, 3, 3)
        # sphere_contacts: local = (centre - p) @ R, then the gap to the surface minus the radius
        local = np.einsum("nfi,nij->nfj", self._centres[None, :, :] - poses[:, None, POS], rot)
        gap = closest_point(self.shape, local.reshape(-1, 3)).distance_m.reshape(n, 8) - hand.ROLLER_RADIUS_M
        nf = len(hand.FINGERS)
        return inside & np.all(gap[:, :nf] >= 0, axis=1) & np.all(gap[:, nf:] <= 0, axis=1)


@lru_cache(maxsize=None)
def feasibility_for(object_name: str) -> GraspFeasibility:
    """The test for a known object (built once per process and object; it is immutable)."""
    return GraspFeasibility(object_shape(object_name))
