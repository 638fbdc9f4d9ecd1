"""Grasp feasibility, pure: can the open hand close on the object at this pose?

The sim's grasp (``rg_sim.sim.grasp``) opens every finger fully (bases at +15 deg, palm at
-20 mm) and closes each one until its roller touches the object. A pose is feasible here when,
for every finger, the roller sphere is clear of the object with the finger fully open and
touches or overlaps it with the finger fully closed (bases at -10 deg, palm at +20 mm), i.e. a
contact exists inside the joint range, and the pose lies in the workspace box. The contact
coordinate of each finger is found by bisection on the closed-form distance of
:mod:`rg_common.contact_geometry` (vectorised over the fingers).

Not modelled (the sim finds these by simulating): whether the closed grasp is stable, collisions
of the finger links other than the rollers, and the sim's lifting of an object that overlaps
the fully lowered palm (here: infeasible, the pose cannot be held where it was asked).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from . import hand
from .contact_geometry import BoxShape, sphere_contacts
from .geometry import Pose, quat_to_matrix

BISECTION_ITERATIONS = 30


@dataclass(frozen=True)
class Feasibility:
    ok: bool
    reason: str
    contact_base: np.ndarray
    """(4,) base coordinate (rad; palm: m) where each roller first touches the object (NaN where
    there is none in the range)."""


def _centres(base: np.ndarray) -> np.ndarray:
    return np.array([hand.finger_frames(f, float(b))[0] for f, b in zip(hand.FINGERS, base)])


def grasp_feasibility(shape: BoxShape, pose: Pose, workspace_margin_m: float = 0.005) -> Feasibility:
    rot, pos = quat_to_matrix(pose.quat), pose.position
    is_palm = np.array([f.is_palm for f in hand.FINGERS])
    base_idx = np.array([hand.JOINT_INDEX[f"{f.name}_base"] for f in hand.FINGERS])
    lower, upper = hand.JOINT_LOWER[base_idx], hand.JOINT_UPPER[base_idx]
    free = np.where(is_palm, lower, upper)  # fully open
    blocked = np.where(is_palm, upper, lower)  # fully closed

    def gap(base: np.ndarray) -> np.ndarray:
        return sphere_contacts(shape, rot, pos, _centres(base), hand.ROLLER_RADIUS_M).distance_m

    reasons = []
    if not hand.in_workspace(pos, workspace_margin_m):
        reasons.append("outside the workspace")
    g_free, g_blocked = gap(free), gap(blocked)
    for f, gf, gb in zip(hand.FINGERS, g_free, g_blocked):
        if gf < 0:
            reasons.append(f"finger {f.name} overlaps the object even fully open")
        elif gb > 0:
            reasons.append(f"finger {f.name} cannot reach the object")
    valid = (g_free >= 0) & (g_blocked <= 0)
    lo, hi = free.copy(), blocked.copy()
    for _ in range(BISECTION_ITERATIONS):
        mid = 0.5 * (lo + hi)
        clear = gap(mid) > 0
        lo, hi = np.where(clear, mid, lo), np.where(clear, hi, mid)
    contact = np.where(valid, lo, np.nan)
    return Feasibility(not reasons, "; ".join(reasons), contact)


@lru_cache(maxsize=32)
def _known_shape(name: str) -> BoxShape:
    from .contact_geometry import object_shape

    return object_shape(name)


def require_feasible(object_name: str, pose: Pose, what: str = "goal", workspace_margin_m: float = 0.005) -> None:
    """Raise ``MessageError`` code ``infeasible_pose`` (with the reason) when the open hand could
    not hold ``object_name`` at ``pose``: the check ``srv/manipulate``, ``srv/plan`` and
    ``srv/sim/reset`` make before they act. Unknown objects are the caller's ``unknown_value``."""
    from .errors import MessageError

    f = grasp_feasibility(_known_shape(object_name), pose, workspace_margin_m)
    if not f.ok:
        raise MessageError(f"{what} pose {[round(float(x), 4) for x in pose.position]} m of {object_name!r} "
                           f"cannot be held: {f.reason}", "infeasible_pose")
