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


@dataclass
class WaypointPolicy:
    """Drive through ``waypoints`` in turn (the planner's path without its start), each with
    a fresh aim-and-roll episode of ``config.max_steps`` steps, as the controller service does.

    ``termination`` is REACHED once the last waypoint is reached, else the first failure;
    ``reached_waypoints`` counts the waypoints reached.
    """

    waypoints: tuple[Pose, ...]
    config: ControllerConfig = ControllerConfig()
    use_contact_forces: bool = True
    reached_waypoints: int = 0
    total_steps: int = 0
    termination: Termination = Termination.RUNNING
    _current: AimAndRollPolicy | None = None

    def __call__(self, obs) -> np.ndarray | None:
        while self.reached_waypoints < len(self.waypoints):
            if self._current is None:
                self._current = AimAndRollPolicy(self.waypoints[self.reached_waypoints], self.config, self.use_contact_forces)
            targets = self._current(obs)
            if targets is not None:
                self.total_steps += 1
                return targets
            if not self._current.termination.success:
                self.termination = self._current.termination
                return None
            self.reached_waypoints += 1
            self._current = None
        self.termination = Termination.REACHED
        return None
