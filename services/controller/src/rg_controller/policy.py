"""The aim-and-roll core as a control callback for batch simulation (no Zenoh).

``AimAndRollPolicy(goal)(obs)`` takes any observation with ``joint_positions``, ``targets``,
``object_pos_m``, ``object_quat_wxyz`` and optionally ``roller_forces_n`` (the sim's batch
API provides them), returns the next 12 joint targets, or ``None`` once the episode has
terminated; ``termination`` and ``steps`` then tell how it ended.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rg_common.geometry import Pose

from .core import ControllerConfig, ControllerState, Termination, init_state, step

CONTACT_FORCE_MIN_N = 0.05
"""A roller pressing with less than this normal force has lost contact."""


@dataclass
class AimAndRollPolicy:
    goal: Pose
    config: ControllerConfig = ControllerConfig()
    use_contact_forces: bool = True
    state: ControllerState | None = None
    termination: Termination = Termination.RUNNING

    @property
    def steps(self) -> int:
        return 0 if self.state is None else self.state.steps

    def __call__(self, obs) -> np.ndarray | None:
        if self.state is None:
            self.state = init_state(np.asarray(obs.targets, dtype=float))
        pose = Pose(tuple(obs.object_pos_m), tuple(obs.object_quat_wxyz))
        lost = None
        forces = getattr(obs, "roller_forces_n", None)
        if self.use_contact_forces and forces is not None:
            lost = np.asarray(forces) < CONTACT_FORCE_MIN_N
        targets, self.state, info = step(self.config, obs.joint_positions, pose, self.goal, self.state, contact_lost=lost)
        self.termination = info.termination
        if info.termination.done:
            return None
        return targets
