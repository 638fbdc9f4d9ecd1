"""The evaluation protocol (``rg_lab.eval.protocol``): feasible pairs, randomisation that changes
the physics, the tracked pose's latency and noise, and the final errors' run until no progress."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from rg_common.contact_geometry import object_shape
from rg_common.feasibility import grasp_feasibility
from rg_common.geometry import Pose, quat_angle_between, quat_from_axis_angle
from rg_lab.eval.protocol import (NOMINAL, FinalApproach, Randomisation, TrackedPoseModel, apply_mass_scale,
                                  draw_feasible_pairs)
from rg_lab.eval.trials import trial_perturbation


@dataclass(frozen=True)
class _Obs:
    object_pos_m: np.ndarray
    object_quat_wxyz: np.ndarray


def test_the_tracked_pose_is_exactly_the_latency_old_without_noise():
    model = TrackedPoseModel(latency_steps=6, pos_noise_m=0.0, rot_noise_rad=0.0, rng=np.random.default_rng(0))
    seen = [model(_Obs(np.array([0.001 * k, 0, 0]), np.array([1.0, 0, 0, 0]))).object_pos_m[0] for k in range(20)]
    # the oldest known pose until six are known, then the pose of six periods ago
    assert seen[:7] == [0.0] * 7
    assert np.allclose(seen[6:], 0.001 * np.arange(0, 14))


def test_the_tracked_pose_noise_has_the_stated_size():
    sigma_p, sigma_r = 0.0003, math.radians(0.3)
    model = TrackedPoseModel(0, sigma_p, sigma_r, np.random.default_rng(1))
    q0 = quat_from_axis_angle([1, 1, 0], 0.7)
    out = [model(_Obs(np.zeros(3), q0)) for _ in range(4000)]
    pos = np.array([o.object_pos_m for o in out])
    assert np.allclose(pos.std(axis=0), sigma_p, rtol=0.08) and np.allclose(pos.mean(axis=0), 0.0, atol=3e-5)
    # a rotation vector with per-axis sd sigma has a mean squared angle of 3 sigma^2 (chi-square, 3 dof)
    angles = np.array([quat_angle_between(o.object_quat_wxyz, q0) for o in out])
    assert np.mean(angles ** 2) == pytest.approx(3 * sigma_r ** 2, rel=0.08)
    assert all(abs(np.linalg.norm(o.object_quat_wxyz) - 1.0) < 1e-12 for o in out[:50])


def test_draws_are_per_trial_and_reproducible():
    r = Randomisation()
    a, b = trial_perturbation(r, "cube", 0, 0, 0), trial_perturbation(r, "cube", 0, 1, 0)
    assert a == trial_perturbation(r, "cube", 0, 0, 0)
    assert a.seed != b.seed and a.friction_scale != b.friction_scale and a.mass_scale != b.mass_scale
    draws = [trial_perturbation(r, "mug", p, k, 3) for p in range(10) for k in range(10)]
    fr, ms = np.array([d.friction_scale for d in draws]), np.array([d.mass_scale for d in draws])
    assert fr.min() >= 0.8 and fr.max() <= 1.2 and fr.max() - fr.min() > 0.3
    assert ms.min() >= 0.8 and ms.max() <= 1.2 and ms.max() - ms.min() > 0.3
    n = trial_perturbation(NOMINAL, "cube", 0, 3, 0)
    assert n.friction_scale == 1.0 and n.mass_scale == 1.0
    with pytest.raises(ValueError):
        Randomisation(mass_range=(1.2, 0.8))
    with pytest.raises(ValueError):
        Randomisation(tracking_latency_s=math.nan)
    assert Randomisation.from_dict(r.to_dict()) == r


def test_a_heavier_object_sags_lower_in_the_same_grasp(sim):
    """The mass scale changes the physics: under the same grip, gravity pulls a heavier cube
    further down (the roller contacts are compliant), and the scale is undone afterwards."""
    sim.load("cube")
    mass0 = float(sim.model.body_mass[sim.object_body])
    z = {}
    for scale in (0.8, 1.2):
        sim.load("cube")
        restore = apply_mass_scale(sim, scale)
        try:
            assert sim.model.body_mass[sim.object_body] == pytest.approx(mass0 * scale)
            res = sim.reset("cube", Pose.identity(), seed=0)
            assert res.ok, res.reason
            z[scale] = res.pose.position[2]
        finally:
            restore()
    assert z[1.2] < z[0.8] - 1e-6, z
    assert sim.model.body_mass[sim.object_body] == mass0


def test_pivot_noise_changes_the_initial_pivots_and_zero_noise_does_not():
    from rg_common import hand
    from rg_sim.sim import PIVOT_INDICES, open_configuration

    q0 = open_configuration(np.random.default_rng(5))
    assert np.all(q0[list(PIVOT_INDICES)] == 0.0)
    qs = np.array([open_configuration(np.random.default_rng(k), math.radians(3.0))[list(PIVOT_INDICES)] for k in range(300)])
    assert qs.std() == pytest.approx(math.radians(3.0), rel=0.12)
    # the rollers draw first: the same seed gives the same roller angles with or without noise
    rollers = [hand.JOINT_INDEX[f"{f.name}_roller"] for f in hand.FINGERS]
    assert np.array_equal(open_configuration(np.random.default_rng(5), 0.05)[rollers], q0[rollers])


def test_feasible_pairs_pass_the_shared_test_and_the_sims_grasp(sim):
    pairs, stats = draw_feasible_pairs("rectangular", 3, np.random.default_rng(2), sim=sim)
    shape = object_shape("rectangular")
    for start, goal in pairs:
        for p in (start, goal):
            assert grasp_feasibility(shape, p).ok
            assert sim.reset("rectangular", p, seed=0).ok
    assert stats["drawn"] == 6 + stats["infeasible"] + stats["sim_grasp_failed"]
    # the long prism is infeasible in many orientations: the draw really rejects poses
    assert stats["infeasible"] > 0


@pytest.mark.slow
def test_randomised_repeats_differ_and_a_run_cut_short_goes_on_until_no_progress():
    """Two repeats of the same trial differ (not equal to 1 um; with the nominal protocol they
    agree to 1e-12 m: the rollers are spheres, their initial angles change nothing). An 11 deg
    turn takes the controller about 40-70 steps: with a 15-step budget the run times out far
    from the goal, and the final approach goes on until the controller ends by itself."""
    import argparse

    from rg_lab.eval.execution import run_trial, trial_job
    from rg_lab.eval.trials import Trial

    start = Pose.identity()
    goal = Pose.of([0.003, 0.0, 0.0], quat_from_axis_angle([0, 0, 1], math.radians(11)))
    pairs = {"cube": [(start, goal)]}

    def trial(r, randomisation, steps):
        args = argparse.Namespace(seed=0, steps_per_waypoint=steps, on_waypoint_failure="next",
                                  randomisation=randomisation, final_approach=FinalApproach(cap_steps=600))
        return run_trial(trial_job(Trial("cube", 0, r, "c3"), pairs, {}, args))

    rows = [trial(r, Randomisation(), 15) for r in (0, 1)]
    for row in rows:
        assert row["grasp_ok"] and row["termination"] == "timeout" and row["steps"] == 15, row
        assert not row["success"] and row["orientation_error"] > 0.05
        assert row["approach_steps"] > 0 and row["approach_termination"] in ("reached", "stuck")
        assert row["final_orientation_error"] < row["orientation_error"]
    a, b = (np.array(r["final"]["pos_m"]) for r in rows)
    assert np.linalg.norm(a - b) > 1e-6
    n0, n1 = (trial(r, NOMINAL, 15) for r in (0, 1))
    assert np.linalg.norm(np.subtract(n0["final"]["pos_m"], n1["final"]["pos_m"])) < 1e-9
    # a run that ends by itself is not continued
    done = trial(0, NOMINAL, 600)
    assert done["termination"] == "reached" and done["approach_steps"] == 0
    assert done["final_pos_error_m"] == done["pos_error_m"]
    # the cube held at the centre keeps its rollers in contact through an 11 deg turn (a counter
    # that read contact as loss would give shares near 1)
    assert len(done["contact_lost_share"]) == 4 and len(done["contact_lost_share_early"]) == 4
    assert max(done["contact_lost_share_early"]) < 0.3 and max(done["contact_lost_share"]) < 0.3, done


def test_contact_loss_count_is_the_share_of_steps_below_the_threshold():
    from types import SimpleNamespace

    from rg_controller.policy import CONTACT_FORCE_MIN_N, contact_lost_flags
    from rg_lab.eval.protocol import ContactLossCount

    c = ContactLossCount(early_steps=2)
    low = CONTACT_FORCE_MIN_N / 2
    for f in ([1.0, low, 1.0, 1.0], [1.0, low, low, 1.0], [float("nan"), 1.0, low, CONTACT_FORCE_MIN_N]):
        c.add(contact_lost_flags(SimpleNamespace(roller_forces_n=np.array(f))))  # as FinalErrorPolicy counts them
    assert c.share() == [0.0, round(2 / 3, 4), round(2 / 3, 4), 0.0]  # NaN: not a loss, as the controller reads it
    assert c.share_early() == [0.0, 1.0, 0.5, 0.0]
    with pytest.raises(ValueError, match="shape"):
        c.add([True, False])
    c.add(contact_lost_flags(SimpleNamespace(roller_forces_n=None)))  # no force reading: not a step of the count
    assert c.steps == 3  # the bad readings changed nothing
    assert ContactLossCount().share() == [0.0] * 4
