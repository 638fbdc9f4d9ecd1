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
from dataclasses import dataclass, replace

from rg_common.hand import ROLLER_RADIUS_M

PHYSICS_SUBSTEPS_PER_CONTROL_STEP = 50
"""The authors' MuJoCo substeps per control step (0.2 ms timestep, 10 ms control period)."""

_BASE_PER_PHYSICS_STEP_RAD = math.radians(0.08)
_PIVOT_PER_PHYSICS_STEP_RAD = math.radians(1.0)
_ROLLER_PER_PHYSICS_STEP_RAD = math.radians(0.2)
_PALM_PER_PHYSICS_STEP_M = 0.0002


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

    # ------------------------------------------------------------ target lead (anti wind-up)
    max_base_lead_rad: float = math.radians(6.0)
    """Base targets accumulate (the lead over the measured angle is the grasp squeeze); they
    never lead the measured angle by more than this."""
    max_palm_lead_m: float = 0.01
    max_roller_lead_rad: float = math.radians(30.0)
    """Roller targets accumulate too, but stay within this of the measured roller angle."""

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

    # ------------------------------------------------------------ contact loss
    lost_contact_margin_m: float = 0.015
    """A roller centre farther than r + this from the estimated object surface has lost
    contact. Generous: a cube's contact distance from its centre varies by ~14 mm between
    face centre and edge, which the sphere model cannot see."""
    close_step_rad: float = math.radians(-0.3)
    """Base increment of a revolute finger that lost contact (their value; negative closes)."""
    palm_close_step_m: float = 0.0001
    """Palm slide increment when it lost contact (+z closes toward the object; our choice)."""

    # ------------------------------------------------------------ termination
    reach_pos_tol_m: float = 0.005
    reach_ori_tol: float = 0.05
    """Paper eq. 5 error (0.05 ~ 8.1 deg)."""
    drop_pos_jump_m: float = 0.006
    drop_rot_jump_rad: float = math.radians(11.0)
    drop_window_steps: int = 5
    stuck_window_steps: int = 100
    """Stuck: the progress metric e_p/reach_pos_tol + e_q/reach_ori_tol has not improved by
    ``stuck_min_improvement`` for this many control steps (1 s; our choice)."""
    stuck_min_improvement: float = 0.2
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
            stuck_window_steps=steps(self.stuck_window_steps),
            max_steps=steps(self.max_steps),
        )
