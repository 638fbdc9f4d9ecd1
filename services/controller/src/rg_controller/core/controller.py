"""The single entry point of the aim-and-roll controller: :func:`step`.

``step(config, joints, object_pose, goal, state) -> (targets, new_state, info)`` maps the 12
measured joint positions (``hand.JOINT_NAMES`` order) and the tracked object pose to 12 joint
position targets for one control step. Pure: the state is an immutable value passed in and
returned; no clock, no RNG, no I/O.

Targets (with ``contact_ik``, the default, pivots accumulate like the others, see
``aim_roll.contact_ik``; the rest of this paragraph describes the paper's split). Pivots are set absolutely (the aim, at most ``pivot_step_limit_rad`` and at most
|v_r| / ``pivot_turn_radius_m`` from the measured pivot). Base and roller targets *accumulate*
from the previous command, as the authors' action scaling does, so the grasp squeeze (the base
target's lead over the measured angle) survives from step to step; increments never push a
target more than ``max_*_lead`` from the measurement (anti wind-up), and a target already
beyond is held, not dragged back.

Squeeze floor (ours). Accumulation integrates every commanded normal displacement that the
object does not follow, and on flat faces the sphere model's normals are 15-35 deg off, so the
squeeze drifted between fingers: during a 90-degree turn of the cube finger A's lead fell to
zero (no grip: its roller slipped and the turn crawled) while B and C sat at the 6-degree
clamp. Each step a base target whose squeeze (its lead in the closing direction) has fallen
below the nominal one is therefore also pulled ``squeeze_leak_per_step`` of the way back to
measured + nominal lead, the nominal lead being the lead of the initial targets (the grasp's
squeeze) at the first step. A squeeze above the nominal is left to accumulate: that integral
push (up to the lead clamp) is what gives the rollers traction late in large turns; a
symmetric leak, which also bled it off, cost 3 of 16 random cube pairs. Fingers that lost
contact just close (no pull).

Hold. A hold command (the previous targets, else the measured joints) is returned, with
``info.hold`` set, when an input is non-finite, a quaternion has zero norm, a pose lies
farther than ``max_pose_distance_m`` from the grasp frame, or the episode has terminated. No NaN ever leaves this module.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from rg_common import hand
from rg_common.contact_geometry import BoxShape, sphere_contacts
from rg_common.geometry import Pose, pose_errors, quat_to_matrix

from . import aim_roll
from .config import ControllerConfig
from .kinematics import BASE_IDX, IS_PALM, N_FINGERS, PIVOT_IDX, ROLLER_IDX, forward_kinematics, roller_axes
from .sphere import SphereFit, SphereFitStatus, fit_sphere
from .termination import Termination, TerminationTracker
from .vec import EPS, cross

_ZEROS3 = np.zeros((N_FINGERS, 3))
_ZEROS = np.zeros(N_FINGERS)


@dataclass(frozen=True, eq=False)
class ControllerState:
    """Everything the controller carries from one step to the next (immutable)."""

    targets: np.ndarray | None = None
    """The last command (12,), or None before the first step."""
    tracker: TerminationTracker = field(default_factory=TerminationTracker)
    sphere_offset_obj_m: np.ndarray | None = None
    """Centre of the sphere through the roller centres, in the object frame (set at the first
    exact fit): with the tracked pose it gives an independent centre for the contact-loss test."""
    sphere_radius_m: float | None = None
    """Reference radius of the sphere through the roller centres (object radius + roller)."""
    base_lead_ref: np.ndarray | None = None
    """Nominal squeeze: each base target's lead over its measured position at the first step
    (clipped to ``max_*_lead``); the squeeze regulation pulls the lead back toward it."""
    lost_run: np.ndarray | None = None
    """Per finger: consecutive steps with a raw contact loss (flag or geometry)."""

    @property
    def steps(self) -> int:
        return self.tracker.steps

    @property
    def termination(self) -> Termination:
        return self.tracker.status


def init_state(initial_targets: np.ndarray | None = None, sphere_radius_m: float | None = None) -> ControllerState:
    """A fresh episode. ``initial_targets``: the command that closed the hand (keeps its
    squeeze); ``sphere_radius_m``: known object radius + roller radius, else taken from the
    first exact fit."""
    t = None
    if initial_targets is not None:
        t = np.asarray(initial_targets, dtype=float).copy()
        if t.shape != (hand.N_JOINTS,) or not np.all(np.isfinite(t)):
            raise ValueError("initial_targets must be 12 finite joint positions")
    return ControllerState(targets=t, sphere_radius_m=sphere_radius_m)


@dataclass(frozen=True, eq=False)
class StepInfo:
    """Diagnostics of one step; every array is finite, (4, 3) or (4,) in finger order."""

    termination: Termination
    hold: bool
    reason: str
    pos_error_m: float = 0.0
    orientation_error: float = 0.0
    sphere: SphereFit | None = None
    contact_normals: np.ndarray = field(default_factory=lambda: _ZEROS3.copy())
    contact_points: np.ndarray = field(default_factory=lambda: _ZEROS3.copy())
    contact_velocities: np.ndarray = field(default_factory=lambda: _ZEROS3.copy())
    """Desired displacement of each contact point this step (m)."""
    alpha: np.ndarray = field(default_factory=lambda: _ZEROS.copy())
    """Component of the contact velocity along u_b (m per step)."""
    beta: np.ndarray = field(default_factory=lambda: _ZEROS.copy())
    """Component along the rolling direction u_r (m per step)."""
    pivot_goal: np.ndarray = field(default_factory=lambda: _ZEROS.copy())
    """Unlimited aim (rad) before rate and joint limits."""
    r_eff_m: np.ndarray = field(default_factory=lambda: _ZEROS.copy())
    in_contact: np.ndarray = field(default_factory=lambda: np.ones(N_FINGERS, dtype=bool))
    scale: float = 1.0
    """Common factor (<= 1) applied to all base and roller increments by the per-step limits."""


def _valid_pose(pose: Pose, max_distance_m: float) -> Pose | None:
    """The pose with a normalised quaternion, or None when it is non-finite, has a zero
    quaternion, or lies absurdly far from the grasp frame."""
    p = np.asarray(pose.pos_m, dtype=float)
    q = np.asarray(pose.quat_wxyz, dtype=float)
    if p.shape != (3,) or q.shape != (4,) or not (np.all(np.isfinite(p)) and np.all(np.isfinite(q))):
        return None
    q_scale = float(np.max(np.abs(q)))
    if np.any(np.abs(p) > max_distance_m) or q_scale < EPS:
        return None
    return Pose.of(p, q / q_scale)  # pre-scaled: no overflow in the norm


def _hold_targets(joints: np.ndarray, state: ControllerState) -> np.ndarray:
    if state.targets is not None and np.all(np.isfinite(state.targets)):
        t = state.targets.copy()
    else:
        t = np.nan_to_num(joints, nan=0.0, posinf=0.0, neginf=0.0)
    return np.clip(t, hand.JOINT_LOWER, hand.JOINT_UPPER)


def _hold(joints, state, tracker, reason, e_p=0.0, e_q=0.0):
    targets = _hold_targets(joints, state)
    info = StepInfo(tracker.status, True, reason, e_p, e_q)
    return targets, replace(state, targets=targets, tracker=tracker), info


def step(
    config: ControllerConfig,
    joints: np.ndarray,
    object_pose: Pose,
    goal: Pose,
    state: ControllerState,
    contact_lost: np.ndarray | None = None,
    shape: BoxShape | None = None,
) -> tuple[np.ndarray, ControllerState, StepInfo]:
    """One control step of aim-and-roll. ``contact_lost``: optional (4,) flags from the caller
    (sim contacts, hardware effort), OR-ed with the geometric test. ``shape``: the held
    object's parts (object frame); with ``config.contact_model == "shape"`` the contacts are
    the closest points of the object, posed at the tracked pose, to the roller spheres, and the
    object turns about its tracked origin (else, and without a shape: the sphere model)."""
    q = np.asarray(joints, dtype=float)
    if q.shape != (hand.N_JOINTS,):
        raise ValueError(f"joints must have shape ({hand.N_JOINTS},), got {q.shape}")
    pose = _valid_pose(object_pose, config.max_pose_distance_m)
    goal_v = _valid_pose(goal, config.max_pose_distance_m)
    if not np.all(np.isfinite(q)) or pose is None or goal_v is None:
        return _hold(q, state, state.tracker.tick(config), "non-finite input")

    tracker = state.tracker.update(config, pose, goal_v)
    e_p, e_q = pose_errors(goal_v, pose)
    if tracker.status.done:
        return _hold(q, state, tracker, tracker.status.value, e_p, e_q)

    r = hand.ROLLER_RADIUS_M
    # a reading beyond a joint's range (sensor noise, or garbage) is taken at the limit for the
    # geometry; rollers are unbounded
    kin = forward_kinematics(np.clip(q, hand.JOINT_LOWER, hand.JOINT_UPPER))
    rot = quat_to_matrix(pose.quat)
    tracked_centre = pose.position if state.sphere_offset_obj_m is None else pose.position + rot @ state.sphere_offset_obj_m
    fit = fit_sphere(kin.roller_centre, prior=tracked_centre, max_condition=config.sphere_max_condition,
                     max_radius_m=config.sphere_max_radius_m)
    offset, radius_ref = state.sphere_offset_obj_m, state.sphere_radius_m
    if fit.status is SphereFitStatus.EXACT:
        if offset is None:
            offset = rot.T @ (fit.centre - pose.position)
            tracked_centre = fit.centre
        if radius_ref is None:
            radius_ref = fit.radius_m
    centre = fit.centre

    # contacts and desired contact motion
    use_shape = shape is not None and config.contact_model == "shape"
    if use_shape:
        near = sphere_contacts(shape, rot, pose.position, kin.roller_centre, r)
        n_c, p_c = -near.normal, near.point
        centre = pose.position
        shape_gap = near.distance_m
    else:
        n_c, p_c = aim_roll.contact_geometry(kin, centre, r)
    dp, dtheta, _, _ = aim_roll.desired_object_motion(config, pose, goal_v)
    v_c = aim_roll.contact_velocities(dp, dtheta, centre, p_c)

    # eqs. 2-4
    u_b = aim_roll.base_direction(kin, p_c)
    u_r = aim_roll.rolling_direction(u_b, v_c, n_c, config)
    alpha, beta = aim_roll.project(v_c, u_b, u_r, config.projection_min_det)
    v_r = beta[:, None] * u_r

    # contact loss: flags, or the roller centre beyond r + margin from the tracked sphere
    lost = np.zeros(N_FINGERS, dtype=bool)
    if contact_lost is not None:
        flags = np.asarray(contact_lost)
        if flags.shape != (N_FINGERS,):
            raise ValueError(f"contact_lost must have shape ({N_FINGERS},)")
        lost |= flags.astype(bool)
    if use_shape:
        lost |= shape_gap > config.shape_lost_margin_m
    elif radius_ref is not None:
        gap = np.linalg.norm(kin.roller_centre - tracked_centre[None, :], axis=1) - radius_ref
        lost |= gap > config.lost_contact_margin_m
    # hysteresis (ours): a finger counts as lost only after contact_loss_steps raw losses in a row
    lost_run = np.where(lost, (state.lost_run if state.lost_run is not None else np.zeros(N_FINGERS, dtype=int)) + 1, 0)
    lost = lost_run >= max(1, config.contact_loss_steps)

    # aim (ties broken by the modelled pivot drag), turning no faster than the rolling needs
    drag_help = np.sum(aim_roll.pivot_drag(kin, p_c) * v_c, axis=1)
    pivot_goal, _ = aim_roll.aim_pivot(kin, v_r, config, drag_help)
    pivot_cmd = aim_roll.limit_pivot(kin.pivot, pivot_goal, aim_roll.pivot_rate_limit(config, beta))
    pivot_cmd = np.clip(pivot_cmd, hand.JOINT_LOWER[PIVOT_IDX], hand.JOINT_UPPER[PIVOT_IDX])
    pivot_cmd = np.where(lost, kin.pivot, pivot_cmd)

    base_limit = np.where(IS_PALM, config.max_palm_step_m, config.max_base_step_rad)
    prev = state.targets if state.targets is not None and np.all(np.isfinite(state.targets)) else q
    # far from the goal the re-aim acts at once (a large motion needs its pivots aimed; their drag
    # is small next to it); near it, only after a stall (a primitive step is not dragged off)
    stalled = (tracker.steps - 1 - tracker.best_step >= config.ik_reaim_stall_steps) | \
        (tracker.best_metric >= config.ik_reaim_stall_below)
    if config.contact_ik:
        # contact-point IK (ours): base, pivot drag and roller spin together produce v_c; the
        # aim enters as a soft preference on the pivot increment
        pref = (pivot_cmd - kin.pivot) * config.ik_aim_weight
        damping = None
        if config.ik_reaim_rad > 0:  # far from its aim, once stalled, the pivot re-aims; base and spin take its drag
            far = (np.abs(pivot_goal - kin.pivot) > config.ik_reaim_rad) & stalled
            damping = np.where(far, config.ik_reaim_damping_m, config.ik_pivot_damping_m)
        d_base, d_pivot, d_roller = aim_roll.contact_ik(kin, p_c, v_c, pref, config, damping, n_c, dtheta)
        r_eff = np.linalg.norm(cross(kin.roller_axis, p_c - kin.roller_centre), axis=-1)
        ratio = np.maximum.reduce([np.abs(d_base) / base_limit, np.abs(d_roller) / config.max_roller_step_rad,
                                   np.abs(d_pivot) / config.pivot_step_limit_rad])
        ratio = np.where(lost, 0.0, ratio)
        scale = 1.0 / max(1.0, float(np.max(ratio)))
        d_base, d_roller, d_pivot = d_base * scale, d_roller * scale, d_pivot * scale
        pivot_cmd = _clamp_lead(prev[PIVOT_IDX], np.where(lost, 0.0, d_pivot), kin.pivot, config.max_pivot_lead_rad)
        pivot_cmd = np.clip(pivot_cmd, hand.JOINT_LOWER[PIVOT_IDX], hand.JOINT_UPPER[PIVOT_IDX])
    else:
        # roll, about the axis the roller will have at the commanded pivot
        axis_cmd = roller_axes(kin.base, pivot_cmd)
        d_roller, r_eff = aim_roll.roller_increment(axis_cmd, p_c, kin.roller_centre, v_r, config.min_roller_radius_m)
        d_base = aim_roll.base_increment(kin, p_c, alpha, config.min_base_lever_m)

        # per-step limits: one common factor keeps the fingers' contact motions consistent
        ratio = np.maximum(np.abs(d_base) / base_limit, np.abs(d_roller) / config.max_roller_step_rad)
        ratio = np.where(lost, 0.0, ratio)
        scale = 1.0 / max(1.0, float(np.max(ratio)))
        d_base, d_roller = d_base * scale, d_roller * scale
    close = np.where(IS_PALM, config.palm_close_step_m, config.close_step_rad)
    d_base = np.where(lost, close, d_base)
    d_roller = np.where(lost, 0.0, d_roller)

    # accumulate on the previous command, regulate the squeeze, clamp the lead over the measurement
    base_lead = np.where(IS_PALM, config.max_palm_lead_m, config.max_base_lead_rad)
    lead_ref = state.base_lead_ref
    if lead_ref is None:
        lead_ref = np.clip(prev[BASE_IDX] - kin.base, -base_lead, base_lead)
    leak = np.where(lost, 0.0, config.squeeze_leak_per_step)  # a finger that lost contact just closes
    pull = kin.base + lead_ref - prev[BASE_IDX]
    closing = np.where(IS_PALM, 1.0, -1.0)  # the direction in which a base target squeezes
    if not config.squeeze_symmetric:
        pull = np.where(pull * closing > 0, pull, 0.0)  # only a squeeze below the nominal is pulled back
    d_base = d_base + leak * pull
    base_cmd = _clamp_lead(prev[BASE_IDX], d_base, kin.base, base_lead)
    roller_cmd = _clamp_lead(prev[ROLLER_IDX], d_roller, kin.roller, config.max_roller_lead_rad)

    targets = np.empty(hand.N_JOINTS)
    targets[BASE_IDX], targets[PIVOT_IDX], targets[ROLLER_IDX] = base_cmd, pivot_cmd, roller_cmd
    targets = np.clip(targets, hand.JOINT_LOWER, hand.JOINT_UPPER)
    info = StepInfo(
        termination=tracker.status, hold=False, reason="", pos_error_m=e_p, orientation_error=e_q, sphere=fit,
        contact_normals=n_c, contact_points=p_c, contact_velocities=v_c, alpha=alpha, beta=beta,
        pivot_goal=pivot_goal, r_eff_m=r_eff, in_contact=~lost, scale=scale,
    )
    if not (np.all(np.isfinite(targets)) and _info_finite(info)):
        return _hold(q, state, tracker, "internal non-finite value", e_p, e_q)
    new_state = ControllerState(targets=targets, tracker=tracker, sphere_offset_obj_m=offset, sphere_radius_m=radius_ref,
                                base_lead_ref=lead_ref, lost_run=lost_run)
    return targets, new_state, info


def _clamp_lead(previous: np.ndarray, increment: np.ndarray, measured: np.ndarray, lead: np.ndarray | float) -> np.ndarray:
    """previous + increment, not pushed beyond measured +- lead; a target already outside the
    band (e.g. the joint was pushed away) is not dragged toward the measurement either."""
    lo = np.minimum(previous, measured - lead)
    hi = np.maximum(previous, measured + lead)
    return np.clip(previous + increment, lo, hi)


def _info_finite(info: StepInfo) -> bool:
    arrays = (info.contact_normals, info.contact_points, info.contact_velocities, info.alpha, info.beta,
              info.pivot_goal, info.r_eff_m, info.sphere.centre if info.sphere else _ZEROS)
    scalars = (info.pos_error_m, info.orientation_error, info.scale, info.sphere.radius_m if info.sphere else 0.0)
    return all(np.all(np.isfinite(a)) for a in arrays) and all(math.isfinite(s) for s in scalars)
