"""The evaluation's friction randomisation really changes the roller-object pair's friction."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from rg_common.geometry import Pose
from rg_sim.sim import HandSim
from rg_lab.eval.protocol import apply_friction_scale


def _pair_friction(sim: HandSim) -> list[float]:
    obj, rollers = set(sim.object_geoms), set(sim.roller_geoms)
    out = []
    for i in range(sim.data.ncon):
        c = sim.data.contact[i]
        if {int(c.geom1), int(c.geom2)} & obj and {int(c.geom1), int(c.geom2)} & rollers:
            out.append(float(c.friction[0]))
    return out


@pytest.mark.parametrize("scale", [0.8, 1.2])
def test_scale_sets_the_pair_friction_and_restores(scale):
    sim = HandSim("cube")
    base = float(sim.model.geom_friction[sim.object_geoms[0], 0])
    restore = apply_friction_scale(sim, scale)
    try:
        assert sim.reset("cube", Pose.identity(), 0).ok
        mujoco.mj_forward(sim.model, sim.data)
        got = _pair_friction(sim)
        assert got and np.allclose(got, scale * base)  # below 1 too: not the roller's 1.0
    finally:
        restore()
    assert sim.reset("cube", Pose.identity(), 0).ok
    mujoco.mj_forward(sim.model, sim.data)
    assert np.allclose(_pair_friction(sim), base)


def test_a_lower_friction_changes_the_outcome():
    sim = HandSim("cube")
    poses = {}
    for scale in (1.0, 0.5):
        restore = apply_friction_scale(sim, scale)
        try:
            sim.reset("cube", Pose.of([0.0, 0.0, 0.01], [0.9, 0.3, 0.2, 0.1]), 0)
            t = sim.targets()
            t[[2, 5, 8, 11]] += 0.5  # spin every roller
            sim.set_targets(t)
            sim.step_control(20)
            poses[scale] = sim.object_pose().position
        finally:
            restore()
    assert np.linalg.norm(poses[1.0] - poses[0.5]) > 1e-5
