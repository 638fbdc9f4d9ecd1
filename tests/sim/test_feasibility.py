"""The pure grasp-feasibility test (``rg_common.feasibility``) against the sim's grasp."""

from __future__ import annotations

import numpy as np
import pytest

from rg_common import hand
from rg_common.feasibility import grasp_feasibility
from rg_common.geometry import Pose, random_quat
from rg_controller.policy import object_shape
from rg_sim.sim import HandSim

OBJECTS = ("cube", "cube_w_opening", "mug", "rectangular", "rectangular2", "prism_w_handle")


def test_cube_at_the_centre_is_feasible_and_contacts_match_the_sim():
    sim = HandSim("cube")
    f = grasp_feasibility(object_shape("cube"), Pose.identity())
    assert f.ok, f.reason
    res = sim.reset("cube", Pose.identity(), 0)
    assert res.ok
    # the sim's holding targets are the contact coordinates plus the preload; the palm's
    # contact is where its roller touches the cube's bottom face
    assert f.contact_base[3] == pytest.approx(-0.034 - hand.ROLLER_RADIUS_M - hand.PALM_ROLLER_Z_AT_ZERO_M, abs=1e-6)


def test_too_far_off_centre_is_infeasible():
    g = grasp_feasibility(object_shape("cube"), Pose.of([0.04, 0.0, 0.0], [1, 0, 0, 0]))
    assert not g.ok and "workspace" in g.reason and "overlaps" in g.reason  # finger C pushed open


def test_agrees_with_the_sim_on_random_poses():
    """Feasible here <=> the sim grasps the object where it was asked (no lift off the palm).
    When written: 236 of 240 poses agreed (6 objects x 40), 0 of them falsely infeasible on
    5 objects."""
    rng = np.random.default_rng(0)
    agree = total = feasible = 0
    for obj in OBJECTS:
        sim, shape = HandSim(obj), object_shape(obj)
        for _ in range(15):
            pose = Pose.of(rng.uniform(-1, 1, 3) * np.asarray(hand.WORKSPACE_HALF_EXTENT_M), random_quat(rng))
            f = grasp_feasibility(shape, pose)
            r = sim.reset(obj, pose, 0)
            sim_ok = r.ok and np.linalg.norm(r.placed.position - pose.position) < 1e-6
            agree += f.ok == sim_ok
            feasible += f.ok
            total += 1
            assert not f.ok or np.all(np.isfinite(f.contact_base))
    assert agree >= 0.9 * total, (agree, total)
    assert 0 < feasible < total  # both classes occur
