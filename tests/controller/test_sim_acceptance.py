"""Acceptance in the real MuJoCo simulation (in-process, no Zenoh): the cube grasped at the
workspace centre reaches each of the six acceptance goals (90 deg about +x, +y, +z; 1 cm along
+x, +y, +z) within the 600-step budget, with each command arriving half a control period late
as over Zenoh: the hand keeps its previous targets for the first half of every period (5 of
10 substeps at a 1 ms physics step, 25 of 50 at the default 0.2 ms).

Regression guard for the causes found in the aim-and-roll core: pivot swings dragging the
object (fingers B and C touch the cube's x faces ~20 deg off their pivot axes), the squeeze
drifting between fingers under accumulated base targets, the exponential crawl to the
tolerance, and a stuck test that ended a recovering translation at step 100.
"""

from __future__ import annotations

import pytest
from rg_common.geometry import Pose, pose_errors
from rg_controller.core import ControllerConfig, Termination, init_state, step

from tests.controller_goals import ACCEPTANCE_GOALS

CFG = ControllerConfig()
DELAY_FRACTION = 0.5
"""Command latency as a fraction of the control period."""

GOALS = ACCEPTANCE_GOALS


def _episode(sim, goal: Pose, delay: int):
    grasp = sim.reset("cube", Pose.identity(), seed=0)
    assert grasp.ok, grasp.reason
    state = init_state(sim.targets())
    for _ in range(CFG.max_steps + 1):
        q, pose = sim.joint_positions(), sim.object_pose()
        sim.step(delay)  # the previous targets still act while this command is in flight
        targets, state, info = step(CFG, q, pose, goal, state)
        if info.termination.done:
            return info, pose, state
        sim.set_targets(targets)
        sim.step(sim.substeps - delay)
    raise AssertionError("the controller never terminated")


@pytest.mark.slow
@pytest.mark.parametrize("name", list(GOALS))
def test_cube_reaches_the_acceptance_goal_with_delayed_commands(sim, name):
    delay = int(round(DELAY_FRACTION * sim.substeps))
    assert 0 < delay < sim.substeps
    goal = GOALS[name]
    info, pose, state = _episode(sim, goal, delay)
    e_p, e_q = pose_errors(goal, pose)
    assert info.termination is Termination.REACHED, f"{name}: {info.termination.value} at step {state.steps}, e_p {e_p * 1e3:.2f} mm, e_q {e_q:.3f}"
    assert e_p < CFG.reach_pos_tol_m and e_q < CFG.reach_ori_tol
    # with margin on the budget (the slowest, the x turn, takes ~300 of the 600 steps)
    assert state.steps < 0.75 * CFG.max_steps, f"{name}: {state.steps} steps"
