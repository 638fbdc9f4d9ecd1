"""The MJCF model: compiles, matches the hand specification, steps cleanly."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from rg_common import hand
from rg_common.geometry import Pose
from rg_common.objects import OBJECT_NAMES
from rg_sim import mjcf
from rg_sim.sim import HandSim

TOL_M = 1e-4


def test_generated_files_up_to_date():
    assert mjcf.stale() == [], "run `uv run python -m rg_sim.mjcf write`"


def test_scene_file_compiles_from_disk():
    m = mujoco.MjModel.from_xml_path(str(mjcf.MODEL_DIR / mjcf.SCENE_FILE))
    assert m.njnt == hand.N_JOINTS + 1
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST


@pytest.mark.parametrize("name", OBJECT_NAMES)
def test_every_object_scene_compiles(name):
    m = mjcf.build_model(name)
    assert m.body("object").id > 0


def test_joint_names_order_and_limits_match_spec():
    m = mjcf.build_model()
    names = [m.joint(i).name for i in range(m.njnt) if m.jnt_type[i] != mujoco.mjtJoint.mjJNT_FREE]
    assert tuple(names) == hand.JOINT_NAMES
    assert tuple(m.actuator(i).name for i in range(m.nu)) == hand.JOINT_NAMES
    for j in hand.JOINTS:
        mj = m.joint(j.name)
        want_type = mujoco.mjtJoint.mjJNT_SLIDE if j.unit == "m" else mujoco.mjtJoint.mjJNT_HINGE
        assert m.jnt_type[mj.id] == want_type
        if np.isfinite(j.lower):
            assert m.jnt_limited[mj.id]
            np.testing.assert_allclose(m.jnt_range[mj.id], [j.lower, j.upper], atol=1e-6)
            np.testing.assert_allclose(m.actuator_ctrlrange[m.actuator(j.name).id], [j.lower, j.upper], atol=1e-6)
        else:
            assert not m.jnt_limited[mj.id], f"{j.name} must be unbounded"
            assert not m.actuator_ctrllimited[m.actuator(j.name).id]


def _random_q(rng: np.random.Generator) -> np.ndarray:
    lo = np.where(np.isfinite(hand.JOINT_LOWER), hand.JOINT_LOWER, -4 * np.pi)
    hi = np.where(np.isfinite(hand.JOINT_UPPER), hand.JOINT_UPPER, 4 * np.pi)
    return rng.uniform(lo, hi)


def test_kinematics_match_hand_specification():
    m = mjcf.build_model()
    d = mujoco.MjData(m)
    rng = np.random.default_rng(7)
    qadr = [m.jnt_qposadr[m.joint(n).id] for n in hand.JOINT_NAMES]
    for _ in range(50):
        q = _random_q(rng)
        d.qpos[qadr] = q
        mujoco.mj_kinematics(m, d)
        for f in hand.FINGERS:
            base, pivot, roller = (q[hand.JOINT_INDEX[n]] for n in f.joint_names)
            centre, z2, _ = hand.finger_frames(f, base)
            assert np.linalg.norm(d.site(f"{f.name}_roller_centre").xpos - centre) < TOL_M
            assert np.linalg.norm(d.body(f"{f.name}_roller").xpos - centre) < TOL_M
            np.testing.assert_allclose(d.joint(f"{f.name}_base").xaxis, f.base_axis, atol=1e-9)
            np.testing.assert_allclose(d.joint(f"{f.name}_pivot").xaxis, z2, atol=1e-6)
            np.testing.assert_allclose(d.joint(f"{f.name}_roller").xaxis, hand.roller_axis(f, base, pivot), atol=1e-6)
            # the pivot axis passes through the roller centre
            assert np.linalg.norm(np.cross(d.joint(f"{f.name}_pivot").xanchor - centre, z2)) < TOL_M


def test_roller_geoms_are_spheres_of_the_spec_radius():
    m = mjcf.build_model()
    for f in hand.FINGERS:
        g = m.geom(f"{f.name}_roller")
        assert m.geom_type[g.id] == mujoco.mjtGeom.mjGEOM_SPHERE
        assert m.geom_size[g.id][0] == pytest.approx(hand.ROLLER_RADIUS_M)
        assert m.geom_condim[g.id] == mjcf.CONDIM


def test_steps_ten_seconds_under_random_targets_without_warnings():
    sim = HandSim("cube")
    res = sim.reset("cube", Pose.identity(), seed=1)
    assert res.ok, res.reason
    rng = np.random.default_rng(3)
    hold_steps = int(round(0.2 / sim.timestep_s))
    t_end = sim.time_s + 10.0
    while sim.time_s < t_end:
        q = _random_q(rng)
        q[[hand.JOINT_INDEX[f"{f.name}_roller"] for f in hand.FINGERS]] = rng.uniform(-20, 20, 4)
        sim.set_targets(q)
        sim.step(hold_steps)
        assert np.all(np.isfinite(sim.data.qpos)) and np.all(np.isfinite(sim.data.qvel))
    assert sim.warnings() == {}
    assert sim.healthy()
