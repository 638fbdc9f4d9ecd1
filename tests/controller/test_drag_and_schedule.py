"""Pivot drag, turning-radius limit, tie-break, final-approach schedule, squeeze regulation and
the recovery clause of the stuck test (the fixes behind the acceptance cases)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from rg_common import hand
from rg_common.geometry import Pose, quat_from_axis_angle
from rg_controller.core import (
    ControllerConfig,
    Termination,
    aim_pivot,
    classify_sequence,
    contact_geometry,
    fit_sphere,
    forward_kinematics,
    init_state,
    step,
)
from rg_controller.core.aim_roll import approach_error, desired_object_motion, pivot_drag, pivot_rate_limit

from ._support import idx, material_displacement, nominal_joints, random_unit

CFG = ControllerConfig()
R = hand.ROLLER_RADIUS_M
PIVOTS = np.array([idx(f.name, "pivot") for f in hand.FINGERS])
BASES = np.array([idx(f.name, "base") for f in hand.FINGERS])
IS_PALM = np.array([f.is_palm for f in hand.FINGERS])


# ---------------------------------------------------------------- final approach
@pytest.mark.parametrize("boost, floor", [(3.0, 0.008), (3.0, 0.15), (1.0, 0.15), (5.0, 0.0)])
def test_approach_error_is_the_authors_above_the_floor_and_bounded_below(boost, floor):
    es = np.linspace(0.0, 3 * max(floor, 0.01), 301)
    out = np.array([approach_error(float(e), boost, floor) for e in es])
    assert out[0] == 0.0  # vanishes at the goal
    np.testing.assert_allclose(out[es >= floor], es[es >= floor])  # authors' law
    assert np.all(out >= es - 1e-15)  # never slower than the authors' law
    assert np.all(out <= np.maximum(es, floor) + 1e-15)  # never more than their motion at the floor
    assert np.all(out <= max(boost, 1.0) * es + 1e-15)  # the gain rises by at most the boost
    assert np.all(np.diff(out) >= -1e-15)  # monotone, hence continuous steps


def test_desired_motion_uses_the_schedule():
    pose = Pose.identity()
    goal = Pose.of([0.002, 0, 0], quat_from_axis_angle([0, 0, 1], 0.1))
    dp, dtheta, e_p, e_q = desired_object_motion(CFG, pose, goal)
    assert np.linalg.norm(dp) == pytest.approx(CFG.pos_gain_per_step * min(CFG.pos_approach_floor_m, 3 * e_p))
    assert np.linalg.norm(dtheta) == pytest.approx(CFG.rot_gain_per_step * min(CFG.rot_approach_floor, 3 * e_q))
    off = replace(CFG, approach_gain_boost=1.0)
    dp, dtheta, e_p, e_q = desired_object_motion(off, pose, goal)
    assert np.linalg.norm(dp) == pytest.approx(CFG.pos_gain_per_step * e_p)
    assert np.linalg.norm(dtheta) == pytest.approx(CFG.rot_gain_per_step * e_q)


@pytest.mark.parametrize("angle_deg", [5.0, 60.0, 100.0, 101.0, 150.0, 179.0])
def test_rotation_error_cap_binds_only_beyond_its_angle(angle_deg):
    """Eq. 5's error is sqrt(2) sin(theta / 4), so a cap c binds beyond theta = 4 asin(c / sqrt 2)
    (100.4 deg for 0.6); the default (1) never binds."""
    pose = Pose.identity()
    goal = Pose.of([0, 0, 0], quat_from_axis_angle([0.3, -0.5, 0.8], math.radians(angle_deg)))
    e_q = math.sqrt(2.0) * math.sin(math.radians(angle_deg) / 4)
    _, dtheta, _, e = desired_object_motion(CFG, pose, goal)
    assert e == pytest.approx(e_q)
    uncapped = CFG.rot_gain_per_step * approach_error(e_q, CFG.approach_gain_boost, CFG.rot_approach_floor)
    assert np.linalg.norm(dtheta) == pytest.approx(uncapped)
    capped = replace(CFG, rot_error_cap=0.6)
    _, dtheta_c, _, _ = desired_object_motion(capped, pose, goal)
    binds = angle_deg > math.degrees(4 * math.asin(0.6 / math.sqrt(2.0)))
    assert np.linalg.norm(dtheta_c) == pytest.approx(CFG.rot_gain_per_step * 0.6 if binds else uncapped)
    np.testing.assert_allclose(dtheta_c / np.linalg.norm(dtheta_c), dtheta / np.linalg.norm(dtheta))  # same axis


def test_rotation_error_cap_is_outside_the_labelled_version_when_off():
    from rg_controller.core.config import behaviour_fields

    assert "rot_error_cap" not in behaviour_fields(CFG)
    assert behaviour_fields(replace(CFG, rot_error_cap=0.6))["rot_error_cap"] == 0.6


# ---------------------------------------------------------------- pivot drag and turning
def _grasp(rng):
    q = nominal_joints()
    q[PIVOTS] = rng.uniform(-math.pi, math.pi, 4)
    kin = forward_kinematics(q)
    centre = fit_sphere(kin.roller_centre).centre + rng.normal(scale=0.005, size=3)
    _, p_c = contact_geometry(kin, centre, R)
    return q, kin, p_c


def test_pivot_drag_is_the_material_motion_of_the_contact_per_radian():
    rng = np.random.default_rng(60)
    for _ in range(50):
        q, kin, p_c = _grasp(rng)
        dphi = 1e-6
        q1 = q.copy()
        q1[PIVOTS] += dphi
        moved = material_displacement(q, q1, p_c)
        np.testing.assert_allclose(moved / dphi, pivot_drag(kin, p_c), atol=1e-7)
        # r sin(delta): zero only when the contact lies on the pivot axis
        offset = np.linalg.norm(np.cross(kin.pivot_axis, p_c - kin.roller_centre), axis=1)
        np.testing.assert_allclose(np.linalg.norm(pivot_drag(kin, p_c), axis=1), offset)


def test_pivot_rate_is_limited_by_the_rolling_demand():
    beta = np.array([0.0, 1e-5, 1e-4, 1.0])
    limit = pivot_rate_limit(CFG, beta)
    np.testing.assert_allclose(limit[:3], np.abs(beta[:3]) / CFG.pivot_turn_radius_m)
    assert limit[3] == CFG.pivot_step_limit_rad
    assert limit[0] == 0.0  # nothing to roll: the pivot holds
    off = pivot_rate_limit(replace(CFG, pivot_turn_radius_m=0.0), beta)
    np.testing.assert_allclose(off, CFG.pivot_step_limit_rad)


def test_tie_break_takes_the_sense_whose_drag_helps():
    rng = np.random.default_rng(61)
    checked = 0
    for _ in range(400):
        q, kin, _ = _grasp(rng)
        v_r = np.cross(kin.pivot_axis, random_unit(rng, 4)) * 1e-4
        help_sign = rng.choice([-1.0, 1.0], size=4)
        nearest, _ = aim_pivot(kin, v_r, CFG)
        chosen, _ = aim_pivot(kin, v_r, CFG, drag_help=help_sign)
        d = np.abs(nearest - q[PIVOTS])
        tie = d > 0.5 * math.pi - CFG.pivot_tie_band_rad
        # outside the tie band: the authors' nearest equivalent
        np.testing.assert_allclose(chosen[~tie], nearest[~tie])
        # same roller axis line either way
        k = (chosen - nearest) / math.pi
        np.testing.assert_allclose(k, np.round(k), atol=1e-9)
        # in the band: the turn goes the helpful way (when that equivalent is within the range)
        for i in np.flatnonzero(tie):
            cur = q[PIVOTS][i]
            other = nearest[i] - math.pi * np.sign(nearest[i] - cur)
            if np.sign(nearest[i] - cur) == help_sign[i] or abs(other) > math.pi:
                assert chosen[i] == nearest[i]
            else:
                assert chosen[i] == pytest.approx(other) and np.sign(chosen[i] - cur) == help_sign[i]
                checked += 1
        assert np.all(np.abs(chosen - q[PIVOTS]) <= 0.5 * math.pi + CFG.pivot_tie_band_rad + 1e-9)
    assert checked > 10


# ---------------------------------------------------------------- squeeze regulation
def _stalled_leads(cfg, steps=150):
    """Leads (target - measured) after ``steps`` steps toward a goal the object never follows."""
    q = nominal_joints()
    centre = fit_sphere(forward_kinematics(q).roller_centre).centre
    pose = Pose.of(centre, [1, 0, 0, 0])
    goal = Pose.of(centre + [0.0, 0.01, 0.0], [1, 0, 0, 0])
    squeeze = q.copy()
    squeeze[BASES] += np.where(IS_PALM, 0.002, math.radians(-2.0))
    state = init_state(squeeze)
    cfg = replace(cfg, stuck_window_steps=10_000)
    for _ in range(steps):
        targets, state, info = step(cfg, q, pose, goal, state)
        assert not info.hold
    return targets[BASES] - q[BASES], squeeze[BASES] - q[BASES]


def test_squeeze_floor_keeps_every_finger_squeezing():
    closing = np.where(IS_PALM, 1.0, -1.0)
    lead, nominal = _stalled_leads(CFG)
    squeeze, nominal_squeeze = lead * closing, nominal * closing
    assert np.all(nominal_squeeze > 0)
    assert np.all(squeeze > 0.3 * nominal_squeeze)  # A retreats for +y but keeps its grip
    band = np.where(IS_PALM, CFG.max_palm_lead_m, CFG.max_base_lead_rad)
    assert np.all(squeeze <= band + 1e-12)
    # pure accumulation (the authors' scaling) opens finger A away from the object entirely
    lead0, _ = _stalled_leads(replace(CFG, squeeze_leak_per_step=0.0))
    assert np.min(lead0 * closing) < 0
    # a squeeze above the nominal is not bled off: B and C push as hard either way
    np.testing.assert_allclose(squeeze[1:3], (lead0 * closing)[1:3], rtol=1e-9)


def test_rescaled_leak_has_the_same_time_constant():
    fast = CFG.rescaled(0.005)
    assert (1 - fast.squeeze_leak_per_step) ** 2 == pytest.approx(1 - CFG.squeeze_leak_per_step)
    assert fast.stuck_trend_steps == 2 * CFG.stuck_trend_steps


# ---------------------------------------------------------------- stuck: recovery clause
GOAL = Pose.of([0.01, 0.0, 0.0], [1, 0, 0, 0])


def _line(xs):
    return [Pose.of([x, 0.0, 0.0], [1, 0, 0, 0]) for x in xs]


STUCK_CFG = replace(CFG, stuck_window_steps=150)
"""The recovery clause is tested with a window shorter than the way back (the default window,
400 steps since the contact-point IK, outlasts this whole sequence)."""


def test_an_object_coming_back_from_a_disturbance_is_not_stuck():
    # carried 6 mm away from the goal in 60 steps, then back at 0.05 mm per step
    CFG = STUCK_CFG
    away = [-0.0001 * k for k in range(60)]
    back = [away[-1] + 0.00005 * k for k in range(1, 400)]
    status, k = classify_sequence(CFG, _line(away + back), GOAL)
    assert status is Termination.REACHED
    assert k > CFG.stuck_window_steps
    # the old test (no recovery clause) ended it at step 100
    old = replace(CFG, stuck_trend_steps=0)
    assert classify_sequence(old, _line(away + back), GOAL) == (Termination.STUCK, CFG.stuck_window_steps)


def test_drifting_away_or_stalling_after_a_disturbance_is_still_stuck():
    CFG = STUCK_CFG
    away = [-0.0001 * k for k in range(60)]
    stall = [away[-1]] * 300
    status, k = classify_sequence(CFG, _line(away + stall), GOAL)
    assert status is Termination.STUCK and k == CFG.stuck_window_steps
    drift = [-0.00002 * k for k in range(400)]  # slowly away from the goal
    assert classify_sequence(CFG, _line(drift), GOAL) == (Termination.STUCK, CFG.stuck_window_steps)
