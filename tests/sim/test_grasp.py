"""Grasping and rolling with real MuJoCo physics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rg_common import hand
from rg_common.geometry import Pose, quat_angle_between, quat_conj, quat_from_axis_angle, quat_mul, quat_to_rotvec
from rg_common.objects import TRAINING_OBJECTS
from rg_common import object_geometry as ob

HOLD_S = 5.0
HOLD_POS_TOL_M = 0.002
HOLD_ROT_TOL_RAD = math.radians(2.0)


@pytest.mark.parametrize("name", TRAINING_OBJECTS)
def test_training_object_held_at_workspace_centre(sim, name):
    res = sim.reset(name, Pose.identity(), seed=0)
    assert res.ok, res.reason
    assert all(res.contacts)
    start = sim.object_pose()
    sim.step(int(round(HOLD_S / sim.timestep_s)))
    end = sim.object_pose()
    assert np.linalg.norm(end.position - start.position) < HOLD_POS_TOL_M
    assert quat_angle_between(start.quat, end.quat) < HOLD_ROT_TOL_RAD
    assert all(sim.roller_contacts() > 0), "all four rollers still touch"
    assert sim.healthy()


def test_reset_is_deterministic_for_a_seed(sim):
    a = sim.reset("cube", Pose.identity(), seed=11)
    qa = sim.joint_positions()
    b = sim.reset("cube", Pose.identity(), seed=11)
    np.testing.assert_array_equal(a.pose.pos_m, b.pose.pos_m)
    np.testing.assert_array_equal(qa, sim.joint_positions())


def test_reset_at_an_offset_rotated_pose(sim):
    want = Pose.of([0.004, -0.003, 0.002], quat_from_axis_angle([0, 0, 1], math.radians(20)))
    res = sim.reset("cube", want, seed=0)
    assert res.ok, res.reason
    assert np.linalg.norm(res.pose.position - want.position) < 0.005
    assert quat_angle_between(res.pose.quat, want.quat) < math.radians(5)


def test_unreachable_pose_is_reported_not_grasped(sim):
    res = sim.reset("cube", Pose.of([0.0, 0.0, 0.2], [1, 0, 0, 0]), seed=0)
    assert not res.ok and "cannot reach" in res.reason


def test_tall_box_is_lifted_off_the_lowered_palm(sim):
    res = sim.reset("rectangular2", Pose.identity(), seed=0)
    assert res.ok, res.reason
    assert res.placed.pos_m[2] > 0.004  # 136 mm tall: its bottom is below the palm's lowest point
    assert hand.in_workspace(res.pose.position)


# ---------------------------------------------------------------- rolling
def _closest_on_rounded_box(p: np.ndarray, half: np.ndarray, r: float) -> np.ndarray:
    """Closest surface point of an axis-aligned box swept by a sphere of radius r (p outside)."""
    inner = half - r
    q = np.clip(p, -inner, inner)
    return q + r * (p - q) / np.linalg.norm(p - q)


def test_rolling_one_pair_turns_the_cube_as_rolling_kinematics_predicts(sim):
    """Roll the A/D pair while B and C hold: the cube must turn about the line through B's and
    C's contacts, in the sense and by the angle that no-slip rolling of roller A predicts."""
    res = sim.reset("cube", Pose.identity(), seed=0)
    assert res.ok, res.reason
    q = sim.joint_positions()
    pose0 = sim.object_pose()
    r = hand.ROLLER_RADIUS_M
    half = np.asarray(ob.object_model("cube").size_m()) / 2

    # contact points from the hand specification and the cube's geometry (not from MuJoCo)
    contact = {}
    centre = {}
    for f in hand.FINGERS:
        c, _, _ = hand.finger_frames(f, q[hand.JOINT_INDEX[f"{f.name}_base"]])
        local = _closest_on_rounded_box(c - pose0.position, half, ob.EDGE_ROUND_M)
        contact[f.name] = local + pose0.position
        centre[f.name] = c
    a_fa = hand.FINGERS[0]
    axis_a = hand.roller_axis(a_fa, q[hand.JOINT_INDEX["A_base"]], q[hand.JOINT_INDEX["A_pivot"]])
    omega_a = 1.0  # rad/s about A's roller axis
    # no slip: the cube's material point at A's contact moves with A's roller surface
    v_a = omega_a * np.cross(axis_a, contact["A"] - centre["A"])
    # B and C hold: the cube can only turn about the line through their contacts
    u = contact["C"] - contact["B"]
    u /= np.linalg.norm(u)
    lever = np.cross(u, contact["A"] - contact["B"])
    rate = float(np.dot(v_a, lever) / np.dot(lever, lever))  # signed rad/s about u
    assert abs(u[0]) > 0.99, "B and C touch opposite faces: the held line runs along x"

    # D counter-rolls in the same sense (its contact moves the way that turn moves the bottom)
    axis_d = hand.roller_axis(hand.PALM, q[hand.JOINT_INDEX["D_base"]], q[hand.JOINT_INDEX["D_pivot"]])
    v_bottom = rate * np.cross(u, contact["D"] - contact["B"])
    omega_d = float(np.dot(np.cross(axis_d, contact["D"] - centre["D"]), v_bottom)) / r ** 2

    roll_s = 0.6
    tgt = sim.targets()
    ia, idd = hand.JOINT_INDEX["A_roller"], hand.JOINT_INDEX["D_roller"]
    for _ in range(int(round(roll_s / sim.control_period_s))):
        tgt[ia] += omega_a * sim.control_period_s
        tgt[idd] += omega_d * sim.control_period_s
        sim.set_targets(tgt)
        sim.step_control()
    sim.step_control(20)  # let the servos catch up with the last targets
    rot = quat_to_rotvec(quat_mul(sim.object_pose().quat, quat_conj(pose0.quat)))
    predicted = rate * roll_s * u
    angle = np.linalg.norm(rot)
    print(f"rolling: turned {math.degrees(angle):.2f} deg about {np.round(rot / angle, 3)}, predicted {math.degrees(np.linalg.norm(predicted)):.2f} deg about {np.round(predicted / np.linalg.norm(predicted), 3)}")
    assert angle > math.radians(5)
    cos_axis = float(np.dot(rot, predicted) / (angle * np.linalg.norm(predicted)))
    assert cos_axis > math.cos(math.radians(10)), f"turned about {rot / angle}, expected {u * np.sign(rate)}"
    assert 0.8 < angle / np.linalg.norm(predicted) < 1.2, f"{math.degrees(angle):.1f} deg vs {math.degrees(np.linalg.norm(predicted)):.1f}"
    assert sim.healthy()


def test_episode_after_a_failed_grasp_runs_no_control_steps(sim):
    """A reset that could not grasp is not a controller outcome: the batch API must not spend
    control steps on it (unless asked to), and must say the grasp failed."""
    from rg_lab.batch import EpisodeSpec, HoldPolicy, run_episode

    spec = EpisodeSpec("cube", Pose.of([0.0, 0.0, 0.2], [1, 0, 0, 0]), seed=0, steps=20)
    calls = []

    def policy(obs):
        calls.append(obs.step)
        return HoldPolicy()(obs)

    tr = run_episode(sim, spec, policy)
    assert not tr.grasp_ok and tr.steps == 0 and calls == [] and len(tr.object_pos_m) == 1
    tr = run_episode(sim, spec, policy, run_failed_grasp=True)
    assert not tr.grasp_ok and tr.steps == 20 and calls == list(range(20))
