"""The aim-and-roll step, vectorised over fingers (paper section IV-C, eqs. 2-4).

Per finger, with roller centre p_r, roller radius r and object-centre estimate p_hat:

* contact normal n_c = normalize(p_hat - p_r), contact point p_c = p_r + r n_c;
* desired contact velocity v_c = dp + dtheta x (p_c - p_hat) (per control step), with
  dp = k_v e_p' normalize(p_goal - p) and dtheta = k_w e_q' w_hat, where e' is the error
  under the final-approach schedule (:func:`approach_error`; e' = e, the authors' law, for
  errors above the approach floor);
* split v_c = alpha u_b + beta u_r (non-orthogonal projection, eq. 2), u_b the direction the
  base joint moves the contact point (revolute: z1 x (p_c - p_b); palm: +z) and
  u_r = normalize((u_b x v_c) x n_c) (eq. 4), the rolling direction in the contact plane;
* aim: roller axis a = normalize(z2 x v_r); pivot target = signed angle of a about z2 from the
  zero-pivot axis, the equivalent (a or -a) nearest the current pivot; near the 90-degree tie
  the turning sense whose pivot drag helps v_c (:func:`pivot_drag`); the pivot turns at most
  |v_r| / pivot_turn_radius_m per step (:func:`pivot_rate_limit`);
* roll: least-squares roller increment w.v_r / |w|^2 with w = a x (p_c - p_r) the contact
  point's velocity per unit roller rate: |v_r| / r_eff with the sign that moves the contact
  along v_r when the axis is aligned; base increment alpha / |z1 x (p_c - p_b)| (palm:
  alpha, metres of slide).

Pivot drag. The pivot turns the (spherical) roller about z2, which passes through the roller
centre but not through the contact unless the contact normal is z2: the roller's material
contact point then moves by dphi * z2 x (p_c - p_r) (:func:`pivot_drag`), i.e. by
r sin(delta) per radian with delta the angle between z2 and the contact normal, and the
object, held by friction, follows. The paper neglects it ("the contact locations ... are very
close to the axes of the pivot joints"), but on flat faces it is large: in the simulation
fingers B and C touch the x faces of the cube, the box and the mug 20-32 deg off z2 (the
sphere model says 1-10 deg), so a 90-degree swing drags the object by 7-11 mm and tilts it, and the swing
itself is driven by the resulting error (a 1 cm +y translation of the cube was first carried
away from the goal and tilted by 20-50 deg, while its pivots B and C ran on to ~140 deg).
Because the model's delta is that far off, compensating the modelled drag does not help
(tried); what does is to not turn more than the rolling needs (the turning radius limit), and
to pick the helpful sense where the choice is a toss-up.
"""

from __future__ import annotations

import math

import numpy as np

from rg_common import hand
from rg_common.geometry import Pose, orientation_error, quat_conj, quat_mul, quat_to_rotvec

from .config import ControllerConfig
from .kinematics import IS_PALM, PIVOT_IDX, FingerKinematics, base_motion
from .vec import EPS, cross, dot, regularised_ratio, safe_normalize


def contact_geometry(kin: FingerKinematics, centre: np.ndarray, roller_radius_m: float) -> tuple[np.ndarray, np.ndarray]:
    """(n_c, p_c), each (4, 3). A roller centre coinciding with the centre estimate falls back
    to its pivot axis z2 (which points toward the object in a grasp)."""
    n_c, _ = safe_normalize(centre[None, :] - kin.roller_centre, fallback=kin.pivot_axis)
    return n_c, kin.roller_centre + roller_radius_m * n_c


def desired_object_motion(config: ControllerConfig, pose: Pose, goal: Pose) -> tuple[np.ndarray, np.ndarray, float, float]:
    """(dp, dtheta, e_p, e_q): the object's desired translation (m) and rotation vector (rad)
    for one control step, a fraction of the pose error (the authors' interpolation).

    The rotation axis is the world-frame axis of q_goal * q_cur^-1 (the rotation that carries
    the current orientation onto the goal, expressed in the grasp frame).
    Quaternions must have non-zero finite norm (the caller checks).
    """
    err = goal.position - pose.position
    direction, e_p = safe_normalize(err)
    e_q = orientation_error(goal.quat, pose.quat)
    axis, angle = safe_normalize(quat_to_rotvec(quat_mul(goal.quat, quat_conj(pose.quat))))
    if angle < EPS:
        axis = np.zeros(3)
    dp = config.pos_gain_per_step * approach_error(float(e_p), config.approach_gain_boost, config.pos_approach_floor_m) * direction
    e_rot = min(config.rot_error_cap, approach_error(e_q, config.approach_gain_boost, config.rot_approach_floor))
    dtheta = config.rot_gain_per_step * e_rot * axis
    return dp, dtheta, float(e_p), e_q


def approach_error(e: float, boost: float, floor: float) -> float:
    """Final-approach gain schedule: the error the gain multiplies, max(e, min(floor, boost e)).

    Above ``floor`` this is e (the authors' proportional law); below, the commanded motion
    stays at what the law commands at ``floor`` (never more), until boost * e falls below it;
    near the goal the gain is ``boost`` times the authors'. It still vanishes at the goal.
    The authors' law approaches exponentially (time constant 1 / k: 83 steps for position,
    ~140 steps in angle for orientation since e_q ~ angle / 2.8), so the last stretch to the
    tolerance was crawled at k * tol and took most of the budget.
    """
    return max(e, min(floor, boost * e))


def contact_velocities(dp: np.ndarray, dtheta: np.ndarray, centre: np.ndarray, contact_points: np.ndarray) -> np.ndarray:
    """(4, 3) desired displacement of each object contact point for one step."""
    return dp[None, :] + cross(dtheta[None, :], contact_points - centre[None, :])


def rolling_direction(u_b: np.ndarray, v_c: np.ndarray, n_c: np.ndarray, config: ControllerConfig) -> np.ndarray:
    """Eq. 4: u_r = normalize((u_b x v_c) x n_c), rows (4, 3).

    u_r lies in the contact plane and in span(u_b, v_c), so v_c = alpha u_b + beta u_r exactly.
    Fallback (v_c parallel to u_b, or u_r nearly parallel to u_b so that the projection would
    blow up): the tangent direction perpendicular to u_b, normalize(n_c x u_b), or any tangent.
    """
    tangent_fallback, _ = safe_normalize(cross(n_c, u_b))
    any_tangent, _ = safe_normalize(cross(n_c, _least_aligned_axis(n_c)))
    tangent_fallback = np.where(np.linalg.norm(tangent_fallback, axis=-1, keepdims=True) > 0.5, tangent_fallback, any_tangent)
    v_hat, v_norm = safe_normalize(v_c)
    u_r, _ = safe_normalize(cross(cross(u_b, v_hat), n_c), eps=1e-9)
    c = dot(u_r, u_b)
    bad = (np.linalg.norm(u_r, axis=-1) < 0.5) | (1.0 - c * c < config.projection_min_det) | (v_norm < config.min_velocity_m)
    return np.where(bad[:, None], tangent_fallback, u_r)


def _least_aligned_axis(v: np.ndarray) -> np.ndarray:
    return np.eye(3)[np.argmin(np.abs(v), axis=-1)]


def project(v_c: np.ndarray, u_b: np.ndarray, u_r: np.ndarray, min_det: float) -> tuple[np.ndarray, np.ndarray]:
    """Non-orthogonal projection (eq. 2): least-squares (alpha, beta) with
    alpha u_b + beta u_r ~ v_c, exact when v_c lies in span(u_b, u_r). Unit u_b, u_r.
    With a near-singular pair only the u_b component is kept."""
    c = dot(u_b, u_r)
    det = 1.0 - c * c
    r1, r2 = dot(v_c, u_b), dot(v_c, u_r)
    ok = det >= min_det
    safe_det = np.where(ok, det, 1.0)
    alpha = np.where(ok, (r1 - c * r2) / safe_det, r1)
    beta = np.where(ok, (r2 - c * r1) / safe_det, 0.0)
    return alpha, beta


def nearest_equivalent_angle(angle: np.ndarray, current: np.ndarray) -> np.ndarray:
    """The member of angle + k pi nearest ``current``: never more than pi/2 away from it.

    The roller axis a and -a are the same line; the sign goes into the roller increment.
    """
    return angle + math.pi * np.round((current - angle) / math.pi)


def aim_pivot(
    kin: FingerKinematics, v_r: np.ndarray, config: ControllerConfig, drag_help: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """(pivot goal, aimed mask). The goal is the signed angle about z2, from the zero-pivot
    roller axis, of a = normalize(z2 x v_r), taken as the equivalent nearest the current pivot
    angle. Where v_r vanishes or is parallel to z2 there is nothing to aim at: hold.

    Tie-break (ours): when both equivalents lie within ``pivot_tie_band_rad`` of 90 degrees
    away, the nearest is a numerical coin toss (a pure translation along x or y puts fingers
    exactly there at the start), and the two senses drag the object opposite ways. Given
    ``drag_help`` = (z2 x (p_c - p_r)) . v_c per finger (the modelled pivot drag per radian
    projected on the desired contact motion), the sense whose drag helps is taken, if that
    equivalent is within the joint range."""
    a, n = safe_normalize(cross(kin.pivot_axis, v_r))
    aimed = n > config.min_velocity_m
    raw = np.arctan2(dot(a, kin.pivot_quarter_axis), dot(a, kin.pivot_zero_axis))
    goal = nearest_equivalent_angle(raw, kin.pivot)
    if drag_help is not None and config.pivot_tie_band_rad > 0:
        other = goal - math.pi * np.where(goal >= kin.pivot, 1.0, -1.0)
        tie = np.abs(goal - kin.pivot) > 0.5 * math.pi - config.pivot_tie_band_rad
        in_range = (other >= hand.JOINT_LOWER[PIVOT_IDX]) & (other <= hand.JOINT_UPPER[PIVOT_IDX])
        helps = np.sign(other - kin.pivot) * np.sign(drag_help) > 0
        goal = np.where(tie & in_range & helps, other, goal)
    return np.where(aimed, goal, kin.pivot), aimed


def pivot_drag(kin: FingerKinematics, contact_points: np.ndarray) -> np.ndarray:
    """(4, 3) displacement of each roller's material contact point per radian of pivot:
    z2 x (p_c - p_r) (the roller turns with the pivot about z2 through its centre)."""
    return cross(kin.pivot_axis, contact_points - kin.roller_centre)


def pivot_rate_limit(config: ControllerConfig, beta: np.ndarray) -> np.ndarray:
    """(4,) per-step pivot limit: min(pivot_step_limit_rad, |beta| / pivot_turn_radius_m).

    The aim turns the rolling direction by at most one radian per ``pivot_turn_radius_m`` of
    desired rolling (the contact path's minimum turning radius): the pivot drag per step stays
    proportional to the useful motion, a small rolling demand (a late correction, noise in the
    aim) no longer swings the roller at full rate, and the pivot holds when nothing is to roll.
    """
    limit = np.full(np.shape(beta), config.pivot_step_limit_rad)
    if config.pivot_turn_radius_m > 0:
        limit = np.minimum(limit, np.abs(beta) / config.pivot_turn_radius_m)
    return limit


def limit_pivot(current: np.ndarray, goal: np.ndarray, max_step_rad: float) -> np.ndarray:
    return current + np.clip(goal - current, -max_step_rad, max_step_rad)


def roller_increment(
    roller_axis: np.ndarray, contact_points: np.ndarray, roller_centre: np.ndarray, v_r: np.ndarray, min_radius_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """(increment, signed r_eff). Spinning by psi about ``roller_axis`` (right hand) moves the
    roller's contact point by psi * w, w = a x (p_c - p_r); the least-squares increment is
    w.v_r / |w|^2 (= |v_r| / r_eff, with sign, when a is aimed at v_r), regularised for
    |w| -> 0. r_eff = w . v_r_hat is the signed distance between the roller axis line and the
    contact velocity line."""
    w = cross(roller_axis, contact_points - roller_centre)
    v_hat, _ = safe_normalize(v_r)
    return regularised_ratio(dot(w, v_r), dot(w, w), min_radius_m), dot(w, v_hat)


def base_increment(kin: FingerKinematics, contact_points: np.ndarray, alpha: np.ndarray, min_lever_m: float) -> np.ndarray:
    """Base increment (rad; palm: m) moving the contact by alpha along u_b: alpha / lever with
    lever = |z1 x (p_c - p_b)| (distance of the contact from the base axis; palm: 1)."""
    lever = np.linalg.norm(base_motion(kin, contact_points), axis=-1)
    return regularised_ratio(alpha * lever, lever * lever, min_lever_m)


def base_direction(kin: FingerKinematics, contact_points: np.ndarray) -> np.ndarray:
    """u_b: unit direction the base joint moves each contact point (palm: +z)."""
    u_b, _ = safe_normalize(base_motion(kin, contact_points), fallback=kin.pivot_axis)
    return u_b


def contact_ik(kin: FingerKinematics, contact_points: np.ndarray, v_c: np.ndarray, pivot_pref: np.ndarray,
               config: ControllerConfig, pivot_damping_m: np.ndarray | None = None, normals: np.ndarray | None = None,
               twist: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(base, pivot, roller) increments per finger whose roller material contact point moves by
    v_c (damped least squares, 3 x 3 per finger).

    Columns of J (displacement of the roller's material contact point per unit joint motion):
    base z1 x (p_c - p_b) (palm: +z per m), pivot z2 x (p_c - p_r) (the drag: r sin(delta) per
    radian, delta the contact's angle off the pivot axis), roller a x (p_c - p_r). Solved as
    min |J x - v_c|^2 + |L (x - x_pref)|^2 with L = diag(base, pivot, roller damping in metres)
    and x_pref = (0, ``pivot_pref``, 0): where the contact lies near the pivot axis (drag lever
    below ~the pivot damping) the pivot follows the aim, elsewhere its drag is used as the
    motion it is instead of disturbing the object.

    Twist (``ik_twist_weight_m`` > 0, with ``normals`` and the object's desired rotation
    ``twist``): a fourth, weighted row asks the finger's angular velocity about the contact
    normal, (z1.n, z2.n, a.n) per unit joint rate (palm base: 0), to equal the object's,
    dtheta.n: the contact's torsional friction transmits that spin to the object (condim 4 in
    the sim), so a pivot turning under load twists the object about the contact normal."""
    r = contact_points - kin.roller_centre
    cols = np.stack([base_motion(kin, contact_points), cross(kin.pivot_axis, r), cross(kin.roller_axis, r)], axis=-1)
    n = len(v_c)
    lam = np.empty((n, 3))
    lam[:, 0], lam[:, 2] = config.ik_base_damping_m, config.ik_roller_damping_m
    lam[:, 1] = config.ik_pivot_damping_m if pivot_damping_m is None else pivot_damping_m
    lam = lam ** 2
    a = np.einsum("fji,fjk->fik", cols, cols) + lam[:, :, None] * np.eye(3)[None]
    pref = np.zeros((n, 3))
    pref[:, 1] = pivot_pref
    b = np.einsum("fji,fj->fi", cols, v_c) + lam * pref
    if config.ik_twist_weight_m > 0 and normals is not None and twist is not None:
        spin = np.stack([np.where(IS_PALM, 0.0, dot(kin.base_axis, normals)), dot(kin.pivot_axis, normals),
                         dot(kin.roller_axis, normals)], axis=-1)
        w2 = config.ik_twist_weight_m ** 2
        a = a + w2 * spin[:, :, None] * spin[:, None, :]
        b = b + w2 * spin * dot(np.broadcast_to(twist, normals.shape), normals)[:, None]
    x = np.linalg.solve(a, b[..., None])[..., 0]
    return x[:, 0], x[:, 1], x[:, 2]
