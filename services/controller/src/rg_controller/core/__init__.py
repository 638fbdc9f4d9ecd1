"""Pure core of the aim-and-roll low-level controller (numpy only; no Zenoh, I/O, clock, RNG).

Entry point: :func:`step`. Building blocks (vectorised over the four fingers, finger order of
``rg_common.hand.FINGERS``): :func:`forward_kinematics`, :func:`fit_sphere`, the
:mod:`.aim_roll` functions, and the :class:`Termination` helpers.
"""

from .aim_roll import (
    aim_pivot,
    base_direction,
    base_increment,
    contact_geometry,
    contact_velocities,
    desired_object_motion,
    nearest_equivalent_angle,
    project,
    roller_increment,
    rolling_direction,
)
from .config import PHYSICS_SUBSTEPS_PER_CONTROL_STEP, ControllerConfig
from .controller import ControllerState, StepInfo, init_state, step
from .kinematics import FingerKinematics, base_motion, forward_kinematics, roller_axes
from .sphere import SphereFit, SphereFitStatus, fit_sphere
from .termination import Termination, TerminationTracker, classify_sequence, is_jump, is_reached, progress_metric

__all__ = [
    "PHYSICS_SUBSTEPS_PER_CONTROL_STEP",
    "ControllerConfig",
    "ControllerState",
    "FingerKinematics",
    "SphereFit",
    "SphereFitStatus",
    "StepInfo",
    "Termination",
    "TerminationTracker",
    "aim_pivot",
    "base_direction",
    "base_increment",
    "base_motion",
    "classify_sequence",
    "contact_geometry",
    "contact_velocities",
    "desired_object_motion",
    "fit_sphere",
    "forward_kinematics",
    "init_state",
    "is_jump",
    "is_reached",
    "nearest_equivalent_angle",
    "progress_metric",
    "project",
    "roller_axes",
    "roller_increment",
    "rolling_direction",
    "step",
]
