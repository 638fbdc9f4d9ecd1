"""Configuration of the aim-and-roll controller core: one frozen dataclass, documented defaults.

Units. The controller runs once per *control step* of ``control_period_s`` (10 ms, as in the
authors' code: 100 Hz, 50 MuJoCo substeps of 0.2 ms). Gains and increment limits are
expressed **per control step**, because that is how the authors' numbers are defined; the
``*_per_s`` properties give the equivalent rates for reference. Running the core at another
rate needs the per-step values rescaled (``rescaled``).

Increment limits. The facts sheet gives the authors' action scaling per *physics* step
(base 0.08 deg, pivot 1 deg, roller 0.2 deg, palm 0.2 mm); a control step holds
``PHYSICS_SUBSTEPS_PER_CONTROL_STEP`` = 50 of them, so the per-control-step limits are
base 4 deg, pivot 50 deg, roller 10 deg, palm 10 mm. On top of that the aim itself turns the
pivot by at most ``pivot_aim_step_rad`` (their controller: 3 deg per control step); the
tighter of the two applies.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace

from rg_common.hand import ROLLER_RADIUS_M

PHYSICS_SUBSTEPS_PER_CONTROL_STEP = 50
"""The authors' MuJoCo substeps per control step (0.2 ms timestep, 10 ms control period)."""

_BASE_PER_PHYSICS_STEP_RAD = math.radians(0.08)
_PIVOT_PER_PHYSICS_STEP_RAD = math.radians(1.0)
_ROLLER_PER_PHYSICS_STEP_RAD = math.radians(0.2)
_PALM_PER_PHYSICS_STEP_M = 0.0002


VERSION_NEUTRAL_OFF: dict[str, object] = {"rot_error_cap": 1.0}
"""Options added after the shipped reachability data were labelled, each with the value that
leaves the controller as it was (its *off* value): :func:`behaviour_fields` leaves such a field
out while it has that value. The reachability labels describe the controller, and the version
recorded with them (``rg_lab.data.datagen.controller_version``) is built from the config's
fields; without this list, adding any field, even one that is off, would mark every dataset
and model stale. An option whose default is *on* changes the controller and must not be
listed."""


def behaviour_fields(config: "ControllerConfig") -> dict[str, object]:
    """The config's fields that define the controller's behaviour: all of them, except options
    of :data:`VERSION_NEUTRAL_OFF` at their off value."""
    return {k: v for k, v in asdict(config).items()
            if not (k in VERSION_NEUTRAL_OFF and v == VERSION_NEUTRAL_OFF[k])}


@dataclass(frozen=True)
class ControllerConfig:
    # ------------------------------------------------------------ timing
    control_period_s: float = 0.01
    """Duration of one control step; every ``*_per_step`` value below refers to it."""

    # ------------------------------------------------------------ desired object motion
    pos_gain_per_step: float = 0.012
    """k_v: the object is asked to translate k_v * e_p (m) per control step toward the goal
    (1.2 /s). The authors' value, per 10 ms step."""
    rot_gain_per_step: float = 0.020
    """k_w: the object is asked to rotate k_w * e_q (rad) per control step about the axis to
    the goal, e_q the paper's eq. 5 error (dimensionless). The authors' value, per 10 ms step."""

    # ------------------------------------------------------------ final approach (ours)
    approach_gain_boost: float = 3.0
    """Final-approach gain schedule (``aim_roll.approach_error``): below the approach floors
    the gains rise, up to this factor, so that the commanded motion per step stays at what the
    authors' law commands at the floor instead of decaying with the error. Their proportional
    law approaches exponentially and crawls over the last stretch at k * tolerance: a 90-degree
    turn of the cube took 330-420 of the 600 steps (240-350 with the schedule) and the position
    of a turning cube hovered at the 5 mm tolerance (the +x turn ended at e_p = 4.96 mm, now
    < 1 mm). Never more motion per step than the authors' law gives at the floor, so the slip
    risk does not grow. 1 turns the schedule off."""
    pos_approach_floor_m: float = 0.008
    """Position error below which the approach schedule holds the commanded translation at
    k_v * 8 mm = 0.1 mm per step (authors' law at 8 mm), until 3 k_v e_p is smaller."""
    rot_approach_floor: float = 0.15
    """Eq. 5 error (~25 deg) below which the commanded rotation is held at k_w * 0.15 = 0.003 rad
    (0.17 deg) per step, until 3 k_w e_q is smaller."""
    rot_error_cap: float = 1.0
    """Ours, off by default: the eq. 5 error the rotation gain multiplies is at most this, so a
    large turn starts at k_w * cap instead of up to k_w * 1 (1.15 deg per step at 180 deg). 1 is
    off (eq. 5's error is at most 1); steps of less than ~100 deg are never capped at 0.6.
    Measured at 0.6 (``docs/manipulation.md`` round 19): condition 3 on B-E 185 against 176 of
    383 trials of the untuned seeds (won 23, lost 14, McNemar p = 0.19), the cube 75 against
    74 of 95; not the default, since every reachability label would have to be simulated again
    with it."""

    # ------------------------------------------------------------ per-step increment limits
    max_base_step_rad: float = PHYSICS_SUBSTEPS_PER_CONTROL_STEP * _BASE_PER_PHYSICS_STEP_RAD
    """4 deg per control step (0.08 deg per physics step x 50)."""
    max_pivot_step_rad: float = PHYSICS_SUBSTEPS_PER_CONTROL_STEP * _PIVOT_PER_PHYSICS_STEP_RAD
    """50 deg per control step (1 deg per physics step x 50): actuation limit."""
    max_roller_step_rad: float = PHYSICS_SUBSTEPS_PER_CONTROL_STEP * _ROLLER_PER_PHYSICS_STEP_RAD
    """10 deg per control step (0.2 deg per physics step x 50)."""
    max_palm_step_m: float = PHYSICS_SUBSTEPS_PER_CONTROL_STEP * _PALM_PER_PHYSICS_STEP_M
    """10 mm per control step (0.2 mm per physics step x 50)."""
    pivot_aim_step_rad: float = math.radians(3.0)
    """The aim turns the pivot at most this much per control step (their controller: 3 deg)."""
    pivot_turn_radius_m: float = 0.003
    """Ours: the aim also turns the pivot by at most |v_r| / this per control step (v_r the
    desired rolling displacement), i.e. the roller's path on the object turns with a radius of
    at least 3 mm (``aim_roll.pivot_rate_limit``). Turning the pivot drags the object (the
    contact is off the pivot axis, see ``aim_roll``); at full rate on a small rolling demand the
    drag dominated, and the swings fed on the error they caused. Measured on the cube's
    acceptance cases: without the limit the 1 cm x translations take up to 130 steps instead of
    80 (and with the former 100-step stuck window and 1 ms physics they got stuck at 1 mm and
    below); at 6 mm the +y translation, whose pivots must turn ~140 deg, gets stuck at 90 %
    command delay. 2-4 mm passed every case at every delay."""
    pivot_tie_band_rad: float = math.radians(17.0)
    """Ours: when both equivalent aims are within this of 90 deg away, the sense whose pivot
    drag helps the desired contact motion is taken instead of the (numerically arbitrary)
    nearest (``aim_roll.aim_pivot``). A pure x translation puts fingers A and D exactly at the
    tie at the start; without the tie-break it bifurcated on rounding (passed or got stuck
    depending on the turn radius and the delay), and the x and +y translations take 99 and
    190 steps instead of 79 and 154. The pivot may then travel up to 90 deg + this band
    (the authors: at most 90 deg). 0 turns it off."""

    # ------------------------------------------------------------ target lead (anti wind-up)
    max_base_lead_rad: float = math.radians(6.0)
    """Base targets accumulate (the lead over the measured angle is the grasp squeeze); they
    never lead the measured angle by more than this."""
    max_palm_lead_m: float = 0.01
    max_roller_lead_rad: float = math.radians(30.0)
    """Roller targets accumulate too, but stay within this of the measured roller angle."""
    squeeze_leak_per_step: float = 0.05
    """Ours: squeeze floor. Each step a base target whose squeeze (lead over the measurement in
    the closing direction) is below the nominal one (the initial targets' lead at the first
    step, i.e. the grasp's squeeze) is also pulled this fraction of the deficit back (time
    constant 20 steps); a squeeze above the nominal accumulates as before. Without it the
    commanded normal motions that the object does not follow (the sphere model's normals are
    15-35 deg off on flat faces) drained one finger's squeeze: in a 90-degree turn of the cube
    finger A lost its grip while B and C sat at the lead clamp, and the turn took up to 550
    steps instead of ~350. 0 restores pure accumulation (the authors' scaling)."""

    squeeze_symmetric: bool = False
    """Ours: the squeeze regulation also pulls a squeeze above the nominal back (same leak)."""

    # ------------------------------------------------------------ numerical guards
    min_roller_radius_m: float = 0.25 * ROLLER_RADIUS_M
    """r_eff (contact distance from the roller axis) is regularised below this: the roller
    increment is least-squares w.v / max(|w|^2, r_min^2), bounded by |v| / r_min."""
    min_base_lever_m: float = 0.01
    """Same regularisation for the contact's distance from the base axis."""
    min_velocity_m: float = 1e-9
    """Contact velocities shorter than this (per step) count as zero: hold the pivot."""
    projection_min_det: float = 1e-3
    """Gram determinant (1 - cos^2) of (u_b, u_r) below which u_r is replaced by the tangent
    direction perpendicular to u_b (their near-parallel projection would blow up)."""

    max_pose_distance_m: float = 0.5
    """An object or goal pose farther than this from the grasp-frame origin (along any axis) is
    garbage: hold."""

    # ------------------------------------------------------------ object-centre estimate
    sphere_max_condition: float = 1e4
    """Condition number of the (centred, scaled) 4x4 sphere system above which the four roller
    centres count as coplanar and the circle + prior fallback is used."""
    sphere_max_radius_m: float = 0.25
    """A fitted sphere larger than this is rejected (near-coplanar in disguise)."""

    # ------------------------------------------------------------ contact model (ours)
    contact_model: str = "shape"
    """Default "shape" (ours; primitive-step benchmark, tuning seeds, with ``contact_ik``: 91.7 %
    success against 65.3 % for the paper's sphere model; the sphere model with the IK: 72 % on
    8 starts per object; the shape model without the IK: 65.7 %). "sphere": the paper's model (contacts on the sphere through the roller centres, rotation
    about its centre). "shape": contacts at the closest points of the known object (its parts
    passed to ``step``), posed at the tracked pose, to the roller spheres, with their surface
    normals; the object turns about its tracked origin (the point the goal pose names)."""
    shape_lost_margin_m: float = 0.004
    """With the shape model: a roller whose surface is farther than this from the object's has
    lost contact (the tracked pose is what the margin has to absorb)."""

    contact_ik: bool = True
    """Ours: base, pivot and roller increments from the contact-point IK (``aim_roll.contact_ik``):
    the pivot's drag of the contact is part of the solution instead of a disturbance. Measured
    (primitive steps, tuning seeds, shape contacts): an 11-degree turn of the cube with the
    aim-and-roll split turned the object 0.5 deg per step *against* the commanded 0.17 deg
    (pivots swinging at 2-3 deg per step with contacts 20-47 deg off their axes); with the IK
    success went from 65.7 % to 91.7 %, median unwanted motion from 2.4 / 1.4 mm and 3.5 / 3.9 deg
    (turns / shifts) to 1.2 / 0.6 mm and 1.6 / 1.4 deg. False: the paper's eqs. 2-4 split."""
    ik_base_damping_m: float = 1e-4
    ik_pivot_damping_m: float = 0.003
    """Pivot damping of the IK (m per rad): below this drag lever the aim preference wins.
    Tuning seeds: 1 mm 86.7 %, 3 mm 91.7 %, 6 mm 87.0 %."""
    ik_roller_damping_m: float = 1e-4
    ik_aim_weight: float = 1.0
    """Fraction of the aim's pivot increment the IK's pivot damping pulls toward (0: pure damped
    IK). Tuning seeds: 0 88.0 %, 0.5 89.3 %, 1 91.7 %."""
    ik_reaim_rad: float = 0.5
    """IK mode: a pivot farther than this from its aim re-aims (its damping rises to
    ``ik_reaim_damping_m``, so it follows the aim) while base and spin take what they can of its
    drag. 0: off. Without it the damped IK settles where the pivot's drag opposes its aim (the
    cube's 1 cm +y shift from the centre: fingers B and C, 30 deg off axis, stop at pivot
    ~40 deg with the aim at ~90 deg, stuck; 3 of the 6 acceptance cases stuck). Tuning seeds:
    off 94.7 %, 0.5 rad 96.3 %, 0.8 rad 92.7 % (with a sticky aim sense: 0.5 96.0 %, 0.65
    95.7 %); it costs unwanted motion (median 1.1 -> 1.5 mm and 1.5 -> 2.6 deg on turns), which
    is why it now waits for a stall (``ik_reaim_stall_steps``)."""
    ik_reaim_damping_m: float = 0.05
    ik_twist_weight_m: float = 0.005
    """Ours: weight (m per rad) of the IK's torsion row (``aim_roll.contact_ik``): each finger's
    spin about its contact normal should match the object's. The sim's contacts have torsional
    friction (condim 4, 0.005 m against 1 for sliding), so a pivot turning under load also twists
    the object about that contact's normal, which the three translational rows cannot see
    (rectangular turn 4 of the tuning set turned the wrong way from the first step with the
    pivots moving 1 deg per step). Tuning seeds (with the 50-step stall gate): 0 98.7 %,
    0.005 m 99.0 %, 0.02 m 97.0 %; median unwanted motion 1.15 / 0.62 mm and 1.66 / 1.38 deg
    (turns / shifts) -> 0.95 / 0.44 mm and 1.41 / 0.88 deg at 0.005 m. 0: off."""
    ik_reaim_stall_steps: int = 50
    """Ours: the re-aim of ``ik_reaim_rad`` only acts once the progress metric has not improved
    (by ``stuck_min_improvement`` on its best) for this many steps; before that the damped IK
    alone moves the pivots, so a primitive step is not dragged off by the swings at its start,
    and the large motions that the damped IK alone leaves stuck (the acceptance cases) still get
    their re-aim. 0: always (the loaded re-aim from the first step). Primitive steps, tuning
    seeds: always 96.3 %, 25 steps 97.5 % (on 158 episodes, 2 lost, none won), 50 steps 98.7 %;
    median unwanted motion on turns 1.50 mm / 2.56 deg -> 1.15 mm / 1.66 deg, on shifts
    1.02 mm / 2.67 deg -> 0.62 mm / 1.38 deg."""
    ik_reaim_stall_below: float = 3.0
    """Ours: the stall gate of ``ik_reaim_stall_steps`` only holds while the best progress
    metric (e_p / 5 mm + e_q / 0.05) is below this; farther from the goal the re-aim acts at
    once. A primitive step starts at 1.2-1.4 (6 mm, 11 deg), a 90 deg turn at ~11. Condition 3
    (protocol, seed 1, cube and rectangular, 16 pairs each): the gate everywhere 7+4/32
    (cube 44 %: 9 of 16 timed out, the large turns waited for stalls), no gate 13+5/32."""
    max_pivot_lead_rad: float = math.radians(20.0)
    """IK mode: pivot targets accumulate like base and roller targets, within this of the measurement."""

    # ------------------------------------------------------------ contact loss
    lost_contact_margin_m: float = 0.015
    """A roller centre farther than r + this from the estimated object surface has lost
    contact. Generous: a cube's contact distance from its centre varies by ~14 mm between
    face centre and edge, which the sphere model cannot see."""
    contact_loss_steps: int = 1
    """Ours: hysteresis. A finger counts as having lost contact only after this many steps in a
    row with a raw loss (force flag or geometric test); one step in contact resets it. The
    sim's sampled roller force flips between 0 and ~2 N on alternate steps. 1: no hysteresis."""
    close_step_rad: float = math.radians(-0.3)
    """Base increment of a revolute finger that lost contact (their value; negative closes)."""
    palm_close_step_m: float = 0.0001
    """Palm slide increment when it lost contact (+z closes toward the object; our choice)."""

    # ------------------------------------------------------------ termination
    reach_pos_tol_m: float = 0.005
    reach_ori_tol: float = 0.05
    """Paper eq. 5 error (0.05 ~ 8.1 deg)."""
    reach_margin: float = 0.0
    """The episode counts as reached once the measured pose is within (1 - margin) x the two
    tolerances (the progress metric keeps the tolerances themselves). For a tracked pose, which
    is noisy and late while success is judged on the true pose: a margin stops the controller
    inside the tolerance rather than on its edge. 0 for the true pose (the sim's); the
    evaluation protocol and ``rg-controller --reach-margin`` use 0.1 with a tracker. Measured
    (docs/evaluation_protocol.md): condition 3 under the protocol's tracking noise and latency,
    seed 1, cube 10/16 -> 12/16, rectangular 6/16 -> 8/16 (3 of 13 cube runs "reached" on the
    tracked pose had ended at e_q 0.051-0.053 on the truth); on the true pose it only costs:
    primitive steps 297 -> 295 of 300 (tuning), 287 -> 284 of 300 (reporting)."""
    drop_pos_jump_m: float = 0.006
    drop_rot_jump_rad: float = math.radians(11.0)
    drop_window_steps: int = 5
    stuck_window_steps: int = 400
    """Stuck: the progress metric e_p/reach_pos_tol + e_q/reach_ori_tol has not improved by
    ``stuck_min_improvement`` on its best value for this many control steps (4 s; our choice;
    the authors have no stuck test, only the 600-step budget) and is not recovering (below).
    Was 100. It must outlast the longest legitimate transient without progress: re-aiming a
    roller by up to ~180 deg at the turning-radius-limited rate (~0.03 rad per step at
    0.1 mm of rolling per step) takes ~100 steps, during which the pivot drag can hold the
    object away from the goal (the cube's +y translation with the command 70 % of a period
    late was cut at step 100 and reaches the goal at step 155). Raised from 150 to 400 with the
    IK (primitive steps, tuning seeds: 93.0 % -> 94.7 %; slow final approaches that had been cut
    at step 151 at 5.1-5.4 mm or e_q 0.050-0.052 now reach the tolerance)."""
    stuck_min_improvement: float = 0.2
    stuck_trend_steps: int = 50
    """...and it is not ``stuck_min_improvement`` below its value this many steps ago. Without
    this clause an episode that is first carried away from the goal (the pivot swings at the
    start of a translation drag the object) was declared stuck at step 100 while it was coming
    back at 0.1 mm per step (the cube's 1 cm +y translation, which then reaches the goal)."""
    max_steps: int = 600
    """Step budget (the authors' 600 control steps = 6 s)."""

    # ------------------------------------------------------------ derived
    @property
    def pos_gain_per_s(self) -> float:
        return self.pos_gain_per_step / self.control_period_s

    @property
    def rot_gain_per_s(self) -> float:
        return self.rot_gain_per_step / self.control_period_s

    @property
    def pivot_step_limit_rad(self) -> float:
        return min(self.max_pivot_step_rad, self.pivot_aim_step_rad)

    def rescaled(self, control_period_s: float) -> "ControllerConfig":
        """The same behaviour per second at another control period (gains, limits, windows)."""
        k = control_period_s / self.control_period_s

        def steps(n: int) -> int:
            return max(1, round(n / k))

        return replace(
            self,
            control_period_s=control_period_s,
            pos_gain_per_step=self.pos_gain_per_step * k,
            rot_gain_per_step=self.rot_gain_per_step * k,
            max_base_step_rad=self.max_base_step_rad * k,
            max_pivot_step_rad=self.max_pivot_step_rad * k,
            max_roller_step_rad=self.max_roller_step_rad * k,
            max_palm_step_m=self.max_palm_step_m * k,
            pivot_aim_step_rad=self.pivot_aim_step_rad * k,
            close_step_rad=self.close_step_rad * k,
            palm_close_step_m=self.palm_close_step_m * k,
            drop_window_steps=steps(self.drop_window_steps),
            squeeze_leak_per_step=1.0 - (1.0 - self.squeeze_leak_per_step) ** k,
            stuck_window_steps=steps(self.stuck_window_steps),
            stuck_trend_steps=steps(self.stuck_trend_steps),
            max_steps=steps(self.max_steps),
        )
