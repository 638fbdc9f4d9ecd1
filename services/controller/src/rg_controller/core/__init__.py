"""Pure core of the aim-and-roll low-level controller (numpy only; no Zenoh, I/O, clock, RNG).

Entry point: :func:`step`. Building blocks (vectorised over the four fingers, finger order of
``rg_common.hand.FINGERS``): :func:`forward_kinematics`, :func:`fit_sphere`, the
:mod:`.aim_roll` functions, and the :class:`Termination` helpers.

Choices where the authors' description is ambiguous (see also each module's docstring):

* u_b is the velocity direction of the roller's material contact point under base motion
  (revolute: z1 x (p_c - p_b), palm: +z), not z2 itself (eq. 3); the two differ by the
  roller radius over the finger length (~17 %) and the former makes the base increment exact.
* The rotation axis is that of q_goal * q_cur^-1 (grasp frame); the facts sheet's
  log(R_cur^-1 R_goal) is the body-frame axis.
* The roller increment is the least-squares w.v_r / |w|^2 (w = a x (p_c - p_r)), computed
  about the axis at the *commanded* pivot: |v_r| / r_eff when aimed, shrinking with the
  misalignment while the pivot still turns; regularised for r_eff -> 0.
* The pivot equivalent (a or -a) nearest the measured pivot may lie just beyond +-pi; it is
  clipped to the joint limit there (small misalignment) rather than swung round by ~2 pi.
* The per-step limits scale all fingers' base and roller increments by one common factor,
  so that the contact motions stay those of one rigid object motion.
* Contact loss: caller flags, or a roller centre farther than r + margin from a sphere centred
  on the tracked pose (its offset and radius taken at the first exact fit). With four rollers
  the fitted sphere always passes through all of them, so the fit alone cannot single out a
  finger. Shape-sensitive for elongated objects: pass flags there, or raise the margin.

Additions to the authors' controller (ours; each documented in config.py and where it acts),
found on the acceptance cases in the MuJoCo simulation (cube at the workspace centre,
90-degree turns and 1 cm translations, commands up to 90 % of a period late):

* Pivot turning radius (``pivot_turn_radius_m``) and drag-aware tie-break
  (``pivot_tie_band_rad``): turning a pivot drags the object, since the contact is off the
  pivot axis (20-32 deg on the flat faces fingers B and C touch; ``aim_roll`` docstring).
* Squeeze floor (``squeeze_leak_per_step``): accumulated base targets no longer drain one
  finger's squeeze below the grasp's (it may still grow).
* Final-approach gain schedule (``approach_gain_boost`` and the two floors): no exponential
  crawl over the last stretch to the tolerance.
* Stuck test: a recovery clause (``stuck_trend_steps``) and a 150-step window.

Since issue 13 (defaults; ``docs/manipulation.md``, measured on the primitive-step benchmark):

* Contacts from the object's known shape (``step(..., shape=BoxShape)``, the closest points of
  the object at its tracked pose to the roller spheres, ``rg_common.contact_geometry``); the
  object turns about its tracked origin. The sphere model stays as ``contact_model="sphere"``
  (and is what runs when no shape is passed).
* Contact-point IK (``aim_roll.contact_ik``): base, pivot and roller increments from one damped
  least-squares solve per finger, the pivot's drag being part of the motion; the aim is a soft
  preference on the pivot, followed outright by a pivot far from it (``ik_reaim_rad``). Pivot
  targets then accumulate like base and roller targets (``max_pivot_lead_rad``).
* Optional contact-loss hysteresis (``contact_loss_steps``).
* The far-pivot re-aim waits for a stall (``ik_reaim_stall_steps``), and the IK has a torsion
  row (``ik_twist_weight_m``): a finger's spin about its contact normal matches the object's.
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
