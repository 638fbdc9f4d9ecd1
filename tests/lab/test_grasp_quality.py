"""The L1 wrench-space metrics against closed forms, and the V2/V3 measurement on the sim."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rg_lab.grasp.wrench import contact_wrenches, grasp_quality, hull_quality, tangent_basis

TETRA = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], dtype=float) / math.sqrt(3.0)


def test_cross_polytope_volume_and_inradius():
    # conv{+-e_i} in R^6: volume 2^6 / 6!, inradius 1 / sqrt(6) (facet x1 + ... + x6 = 1)
    w = np.vstack([np.eye(6), -np.eye(6)])
    q = hull_quality(w)
    assert q.volume == pytest.approx(2**6 / math.factorial(6), rel=1e-9)
    assert q.epsilon == pytest.approx(1.0 / math.sqrt(6.0), rel=1e-9)
    assert q.force_closure


def test_origin_outside_the_hull_is_not_force_closure():
    w = np.vstack([np.eye(6), -np.eye(6)]) + np.array([2.0, 0, 0, 0, 0, 0])
    q = hull_quality(w)
    assert q.volume == pytest.approx(2**6 / math.factorial(6), rel=1e-9) and q.epsilon == 0.0


def test_cone_edges_have_unit_normal_force_friction_mu_and_torque_r_cross_f_over_rho():
    c = np.array([[0.0, 0.0, -0.03]])
    n = np.array([[0.0, 0.0, 1.0]])
    mu, rho, k = 0.7, 0.05, 6
    w = contact_wrenches(c, n, np.zeros(3), mu, rho, k)
    f, tau = w[:, :3], w[:, 3:]
    np.testing.assert_allclose(f @ n[0], 1.0)
    np.testing.assert_allclose(np.linalg.norm(f - n[0], axis=1), mu)
    np.testing.assert_allclose(tau, np.cross(c[0], f) / rho, atol=1e-15)
    # the edges are spread evenly round the cone: consecutive tangential parts 360/k apart
    t = f[:, :2]
    ang = np.degrees(np.arctan2(t[:, 1], t[:, 0]))
    np.testing.assert_allclose(np.diff(np.unwrap(np.radians(ang))), 2 * math.pi / k)


def test_tangent_basis_is_orthonormal_and_right_handed():
    n = np.random.default_rng(0).normal(size=(50, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    t1, t2 = tangent_basis(n)
    for a, b in ((n, t1), (n, t2), (t1, t2)):
        np.testing.assert_allclose(np.sum(a * b, axis=1), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.sum(np.cross(t1, t2) * n, axis=1), 1.0)


def test_force_closure_and_non_force_closure_grasps_of_a_sphere():
    # four frictional contacts at a regular tetrahedron's vertices: force closure
    fc = grasp_quality(TETRA, -TETRA, np.zeros(3), mu=0.5, torque_scale_m=1.0)
    assert fc.force_closure and fc.volume > 0
    # two antipodal point contacts cannot resist a torque about the line through them
    anti = np.array([[0, 0, 1.0], [0, 0, -1.0]])
    assert not grasp_quality(anti, -anti, np.zeros(3), mu=0.5, torque_scale_m=1.0).force_closure
    # frictionless contacts on a sphere push through its centre: no torque at all
    assert not grasp_quality(TETRA, -TETRA, np.zeros(3), mu=0.0, torque_scale_m=1.0).force_closure
    # all four contacts pushing the same way (+z) cannot resist a push in +z
    up = np.array([[0.3, 0, -1], [-0.3, 0, -1], [0, 0.3, -1], [0, -0.3, -1]])
    up /= np.linalg.norm(up, axis=1, keepdims=True)
    assert not grasp_quality(up, -up, np.zeros(3), mu=0.3, torque_scale_m=1.0).force_closure


def test_more_friction_and_a_fourth_contact_never_shrink_the_wrench_space():
    three = grasp_quality(TETRA[:3], -TETRA[:3], np.zeros(3), mu=0.5, torque_scale_m=1.0)
    four = grasp_quality(TETRA, -TETRA, np.zeros(3), mu=0.5, torque_scale_m=1.0)
    assert four.volume > three.volume and four.epsilon >= three.epsilon
    low = grasp_quality(TETRA, -TETRA, np.zeros(3), mu=0.3, torque_scale_m=1.0)
    assert four.volume > low.volume and four.epsilon > low.epsilon


def test_an_inside_fourth_contact_leaves_the_volume_unchanged():
    # the paper's argument: a contact whose wrenches lie inside W(g2) does not change W
    base = np.vstack([np.eye(6), -np.eye(6)])
    inside = np.vstack([base, 0.1 * np.ones((4, 6)) / 6])
    assert hull_quality(inside).volume == pytest.approx(hull_quality(base).volume, rel=1e-9)


@pytest.mark.slow
def test_sim_grasps_give_v3_at_least_v2(sim):
    from rg_common.geometry import Pose
    from rg_lab.grasp.quality import measure

    row = measure(sim, "cube", Pose.identity(), seed=0, mu=1.0, edges=8)
    assert row["grasp_ok"] and all(row["touching"])
    assert row["v3"]["force_closure"] and row["v3"]["volume"] >= row["v2"]["volume"] > 0
    # every measured normal points into the object: from the contact toward the centre of mass
    pts, nrm, com = np.array(row["points_m"]), np.array(row["normals"]), np.array(row["com_m"])
    assert np.all(np.sum(nrm * (com - pts), axis=1) > 0)


# ------------------------------------------------------------------ upside-down picking (paper V-B)
def test_pick_scene_turns_gravity_toward_the_table_and_the_object_rests_on_it(sim):
    import mujoco

    from rg_lab.grasp import pick as P

    sim.attach(P.pick_model("cube", friction_scale=0.8), "pick:cube")
    assert tuple(sim.model.opt.gravity) == (0.0, 0.0, P.GRAVITY_M_S2)  # from the palm toward the object
    g = sim.object_geoms[0]
    assert sim.model.geom_friction[g][0] == pytest.approx(0.8 * P.SHAPES["cube"].friction)
    assert sim.model.geom_priority[g] > 0  # the object's friction, not the larger of the pair, decides
    # dropped from 1 mm above the table it comes to rest on the table (gravity points at it)
    from rg_common.geometry import Pose

    mujoco.mj_resetData(sim.model, sim.data)
    sim.set_object_pose(Pose.of([0.0, 0.0, P.TABLE_Z_M - P.SHAPES["cube"].rest_m - 1e-3], [1, 0, 0, 0]))
    sim.step(int(0.3 / sim.timestep_s))
    assert abs(P.table_gap_m(sim)) < 1e-3 and P.touches_table(sim)
    sim.object_name = ""  # the module's sim is reloaded by name for other tests


@pytest.mark.slow
def test_a_cube_is_picked_off_the_table_by_rolling_and_pressed_against_the_palm(sim):
    from rg_lab.grasp import pick as P

    sim.attach(P.pick_model("cube"), "pick:cube")
    row = P.pick(sim, "cube", seed=3)
    sim.object_name = ""
    assert row["success"], row["reason"]
    assert row["gap_m"] >= P.MIN_GAP_M and row["palm_force_n"] > 0.5
    # the lift came from rolling: the object moved toward the palm (-z) by the gap
    assert row["start"]["pos_m"][2] - row["final"]["pos_m"][2] >= P.MIN_GAP_M
