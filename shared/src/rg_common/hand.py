"""Hand specification of the Roller Grasper V3: the one source of names, limits and geometry.

Everything is expressed in the **grasp frame** of the contract (DESIGN.md section 3): origin
at the nominal object centre, z from the palm toward the object, y toward finger A. The
authors' world frame is this frame shifted down by ``WORLD_TO_GRASP_Z_M`` (their nominal
object centre is at world z = 0.2 m).

Numbers come from ``roller_grasper_facts.md``. Deviations from the authors' code:

* Finger bases are placed symmetrically, 120 degrees apart on a 48 mm circle. Their code puts
  two of them at y = -0.034 instead of -0.024 (129/129/101 degrees), which the facts sheet
  marks as doubtful; the paper describes three identical fingers 120 degrees apart.
* The roller joint is unbounded (as on the hardware). Their simulation clips at +-6 pi, an
  artefact of their action scaling.

Kinematic conventions (used by the MuJoCo model, the controller and the tests alike):

* Revolute finger i has inward normal ``n`` (unit, horizontal) and base hinge position
  ``p_b``. The base hinge axis is ``z1 = n x z``. At base angle ``theta1`` the pivot axis is
  ``z2 = n cos(theta1) + z sin(theta1)`` (``n`` rotated by ``theta1`` about ``z1``) and the
  finger direction is ``d = z cos(theta1) - n sin(theta1)``; the roller centre is
  ``p_b + L d``. Positive base angles open the finger (the fingertip moves outward).
* The pivot hinge turns about ``z2`` through the roller centre. At pivot angle 0 the roller
  axis is ``z1``; at pivot angle ``phi`` it is ``z1`` rotated by ``phi`` about ``z2``.
* The palm (finger D) slides along +z; its roller centre is at
  ``PALM_ROLLER_Z_AT_ZERO_M + h``. Its pivot axis is +z and its roller axis at pivot 0 is +x.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

import numpy as np

# ---------------------------------------------------------------- frames
WORLD_TO_GRASP_Z_M = 0.2
"""The authors' nominal object centre in their world frame; grasp frame = world - this."""

# ---------------------------------------------------------------- geometry
ROLLER_RADIUS_M = 0.0215
FINGER_LENGTH_M = 0.1235
"""Base hinge axis to roller centre."""
FINGER_BASE_RADIUS_M = 0.048
FINGER_BASE_Z_M = 0.085 - WORLD_TO_GRASP_Z_M
PALM_ROLLER_Z_AT_ZERO_M = 0.135 - WORLD_TO_GRASP_Z_M
"""Palm roller centre height at slide position 0."""
PALM_BASE_Z_M = PALM_ROLLER_Z_AT_ZERO_M - 0.04
"""The palm carriage origin: the roller centre sits 0.04 m above it at slide 0."""

# ---------------------------------------------------------------- workspace
WORKSPACE_HALF_EXTENT_M = (0.02, 0.02, 0.015)
"""The manipulation workspace: a box centred on the grasp-frame origin (4 x 4 x 3 cm)."""


class JointKind(str, Enum):
    BASE = "base"
    PIVOT = "pivot"
    ROLLER = "roller"


@dataclass(frozen=True)
class JointSpec:
    name: str
    finger: str
    kind: JointKind
    lower: float
    upper: float
    unit: str
    """"m" for the palm slide, "rad" for everything else."""
    gear: float

    def contains(self, value: float) -> bool:
        return self.lower <= value <= self.upper

    def clip(self, value: float) -> float:
        return min(max(value, self.lower), self.upper)


@dataclass(frozen=True)
class FingerSpec:
    name: str
    is_palm: bool
    inward_normal: tuple[float, float, float]
    """Horizontal unit vector from the finger base toward the hand axis (palm: +z)."""
    base_pos_m: tuple[float, float, float]
    """Base hinge position (revolute fingers) or carriage origin (palm), grasp frame."""

    @property
    def joint_names(self) -> tuple[str, str, str]:
        return tuple(f"{self.name}_{k.value}" for k in JointKind)  # type: ignore[return-value]

    @property
    def base_axis(self) -> np.ndarray:
        """z1 = n x z = (n_y, -n_x, 0) for a revolute finger; +z (slide direction) for the palm."""
        if self.is_palm:
            return np.array([0.0, 0.0, 1.0])
        n = self.inward_normal
        return np.array([n[1], -n[0], 0.0])


INF = math.inf
BASE_LIMIT_RAD = (math.radians(-10.0), math.radians(15.0))
PALM_LIMIT_M = (-0.02, 0.02)
PIVOT_LIMIT_RAD = (-math.pi, math.pi)
ROLLER_LIMIT_RAD = (-INF, INF)
GEAR = {"base": 3.0, "palm": 20.0, "pivot": 10.0, "roller": 1.0}

_FINGER_ANGLES_DEG = {"A": 90.0, "B": 210.0, "C": 330.0}
"""Polar angle of each revolute finger's base, counter-clockwise seen from +z."""


def _revolute_finger(name: str) -> FingerSpec:
    a = math.radians(_FINGER_ANGLES_DEG[name])
    outward = (math.cos(a), math.sin(a))
    normal = (-outward[0], -outward[1], 0.0)
    base = (FINGER_BASE_RADIUS_M * outward[0], FINGER_BASE_RADIUS_M * outward[1], FINGER_BASE_Z_M)
    return FingerSpec(name, False, _round(normal), _round(base))


def _round(v: tuple[float, ...]) -> tuple[float, ...]:
    # cos(90 deg) is 6e-17, not 0: keep the specification exact where it should be
    return tuple(0.0 if abs(x) < 1e-15 else x for x in v)


FINGERS: tuple[FingerSpec, ...] = (
    _revolute_finger("A"),
    _revolute_finger("B"),
    _revolute_finger("C"),
    FingerSpec("D", True, (0.0, 0.0, 1.0), (0.0, 0.0, PALM_BASE_Z_M)),
)
FINGER_NAMES: tuple[str, ...] = tuple(f.name for f in FINGERS)
REVOLUTE_FINGERS: tuple[FingerSpec, ...] = tuple(f for f in FINGERS if not f.is_palm)
PALM: FingerSpec = FINGERS[-1]


def _joint_specs() -> tuple[JointSpec, ...]:
    specs = []
    for f in FINGERS:
        base_lim, base_unit, base_gear = (
            (PALM_LIMIT_M, "m", GEAR["palm"]) if f.is_palm else (BASE_LIMIT_RAD, "rad", GEAR["base"])
        )
        specs.append(JointSpec(f"{f.name}_base", f.name, JointKind.BASE, *base_lim, base_unit, base_gear))
        specs.append(JointSpec(f"{f.name}_pivot", f.name, JointKind.PIVOT, *PIVOT_LIMIT_RAD, "rad", GEAR["pivot"]))
        specs.append(JointSpec(f"{f.name}_roller", f.name, JointKind.ROLLER, *ROLLER_LIMIT_RAD, "rad", GEAR["roller"]))
    return tuple(specs)


JOINTS: tuple[JointSpec, ...] = _joint_specs()
JOINT_NAMES: tuple[str, ...] = tuple(j.name for j in JOINTS)
JOINT_INDEX: dict[str, int] = {n: i for i, n in enumerate(JOINT_NAMES)}
N_JOINTS = len(JOINTS)
JOINT_LOWER = np.array([j.lower for j in JOINTS])
JOINT_UPPER = np.array([j.upper for j in JOINTS])


def joint(name: str) -> JointSpec:
    return JOINTS[JOINT_INDEX[name]]


def in_workspace(pos_m, margin_m: float = 0.0) -> bool:
    """True when a grasp-frame position lies inside the workspace box (grown by margin)."""
    p = np.asarray(pos_m, dtype=float)
    half = np.asarray(WORKSPACE_HALF_EXTENT_M) + margin_m
    return bool(np.all(np.abs(p) <= half))


# ---------------------------------------------------------------- kinematics (pure)
def finger_frames(finger: FingerSpec, base_position: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Roller centre, pivot axis z2 and finger direction for one finger at its base position.

    ``base_position`` is the base angle in rad (revolute) or the slide in m (palm).
    """
    if finger.is_palm:
        centre = np.array([0.0, 0.0, PALM_ROLLER_Z_AT_ZERO_M + base_position])
        z = np.array([0.0, 0.0, 1.0])
        return centre, z, z
    n = np.asarray(finger.inward_normal, dtype=float)
    z = np.array([0.0, 0.0, 1.0])
    c, s = math.cos(base_position), math.sin(base_position)
    pivot_axis = n * c + z * s
    direction = z * c - n * s
    centre = np.asarray(finger.base_pos_m) + FINGER_LENGTH_M * direction
    return centre, pivot_axis, direction


def roller_axis(finger: FingerSpec, base_position: float, pivot_rad: float) -> np.ndarray:
    """Unit roller spin axis: the zero-pivot axis turned by the pivot angle about z2."""
    _, z2, direction = finger_frames(finger, base_position)
    if finger.is_palm:
        ref = np.array([1.0, 0.0, 0.0])
    else:
        ref = finger.base_axis
    # Rodrigues about z2 (ref is perpendicular to z2)
    return ref * math.cos(pivot_rad) + cross3(z2, ref) * math.sin(pivot_rad)


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product of two 3-vectors (np.cross costs ~20x more on single vectors)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])
