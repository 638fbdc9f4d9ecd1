"""The aim-and-roll core as a control callback for batch simulation (no Zenoh).

``AimAndRollPolicy(goal)(obs)`` takes any observation with ``joint_positions``, ``targets``,
``object_pos_m``, ``object_quat_wxyz`` and optionally ``roller_forces_n`` (the sim's batch
API provides them), returns the next 12 joint targets, or ``None`` once the episode has
terminated; ``termination`` and ``steps`` then tell how it ended.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from rg_common.contact_geometry import BoxShape
from rg_common.geometry import Pose

from .core import ControllerConfig, ControllerState, Termination, init_state, step
from .core.execution import ExecutionConfig, next_waypoint

CONTACT_FORCE_MIN_N = 0.05
"""A roller pressing with less than this normal force has lost contact."""


@functools.cache
def object_shape(name: str) -> BoxShape:
    """The known object's convex parts as the core's contact-geometry data (from the sim's
    object models; the same parts the simulation collides with)."""
    from rg_sim.objects import object_model

    parts = object_model(name).parts
    return BoxShape.of([p.centre_m for p in parts], [p.half_m for p in parts], [p.round_m for p in parts])


@dataclass
class AimAndRollPolicy:
    goal: Pose
    config: ControllerConfig = ControllerConfig()
    use_contact_forces: bool = True
    object_name: str | None = None
    """The held object (its known shape feeds the controller's contact geometry)."""
    state: ControllerState | None = None
    termination: Termination = Termination.RUNNING

    @property
    def steps(self) -> int:
        return 0 if self.state is None else self.state.steps

    def __call__(self, obs) -> np.ndarray | None:
        if self.state is None:
            self.state = init_state(np.asarray(obs.targets, dtype=float))
            self._shape = object_shape(self.object_name) if self.object_name else None
        pose = Pose(tuple(obs.object_pos_m), tuple(obs.object_quat_wxyz))
        lost = None
        forces = getattr(obs, "roller_forces_n", None)
        if self.use_contact_forces and forces is not None:
            lost = np.asarray(forces) < CONTACT_FORCE_MIN_N
        targets, self.state, info = step(self.config, obs.joint_positions, pose, self.goal, self.state, contact_lost=lost,
                                              shape=self._shape)
        self.termination = info.termination
        if info.termination.done:
            return None
        return targets


@dataclass
class WaypointPolicy:
    """Drive through ``waypoints`` in turn (the planner's path without its start, the goal
    last), each with a fresh aim-and-roll episode of ``config.max_steps`` steps, choosing the
    next waypoint after each episode as the controller service does (``core.execution``).

    ``termination`` is that of the goal's episode, or the failure that ended the manipulation
    before it; ``reached_waypoints`` counts the waypoints reached, ``passed_waypoints`` those
    given up on (stuck, timed out) on the way.
    """

    waypoints: tuple[Pose, ...]
    config: ControllerConfig = ControllerConfig()
    use_contact_forces: bool = True
    execution: ExecutionConfig = ExecutionConfig()
    object_name: str | None = None
    reached_waypoints: int = 0
    passed_waypoints: int = 0
    total_steps: int = 0
    termination: Termination = Termination.RUNNING
    outcomes: list[tuple[int, Termination, int]] = field(default_factory=list)
    """(waypoint index, termination, control steps commanded) per episode driven."""
    _index: int | None = 0
    _current: AimAndRollPolicy | None = None
    _episode_start: int = 0

    def __call__(self, obs) -> np.ndarray | None:
        while self._index is not None and self._index < len(self.waypoints):
            if self._current is None:
                self._current = AimAndRollPolicy(self.waypoints[self._index], self.config, self.use_contact_forces,
                                                 self.object_name)
                self._episode_start = self.total_steps
            targets = self._current(obs)
            if targets is not None:
                self.total_steps += 1
                return targets
            ended = self._current.termination
            self.outcomes.append((self._index, ended, self.total_steps - self._episode_start))
            self._current = None
            if ended.success:
                self.reached_waypoints += 1
            nxt = next_waypoint(self.execution, self._index, len(self.waypoints), ended)
            if nxt is None:
                self.termination = ended
                self._index = None
                return None
            self.passed_waypoints += nxt - self._index - int(ended.success)
            self._index = nxt
        if self._index is not None:  # no waypoints at all
            self.termination = Termination.REACHED
            self._index = None
        return None
