"""The aim-and-roll core as a control callback for batch simulation (no Zenoh).

``AimAndRollPolicy(goal)(obs)`` takes any observation with ``joint_positions``, ``targets``,
``object_pos_m``, ``object_quat_wxyz`` and optionally ``roller_forces_n`` (the sim's batch
API provides them), returns the next 12 joint targets, or ``None`` once the episode has
terminated; ``termination`` and ``steps`` then tell how it ended.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rg_common.contact_geometry import object_shape
from rg_common.geometry import Pose

from .core import ControllerConfig, ControllerState, StepInfo, Termination, init_state, step
from .core.execution import ExecutionConfig, WaypointRun

CONTACT_FORCE_MIN_N = 0.05
"""A roller pressing with less than this normal force has lost contact."""


def contact_lost_flags(obs, use_contact_forces: bool = True) -> np.ndarray | None:
    """Per-finger "lost contact" flags from the observation's roller forces (None: no forces)."""
    forces = getattr(obs, "roller_forces_n", None)
    if not use_contact_forces or forces is None:
        return None
    return np.asarray(forces) < CONTACT_FORCE_MIN_N


@dataclass
class AimAndRollPolicy:
    goal: Pose
    config: ControllerConfig = ControllerConfig()
    use_contact_forces: bool = True
    object_name: str | None = None
    """The held object (its known shape feeds the controller's contact geometry)."""
    state: ControllerState | None = None
    termination: Termination = Termination.RUNNING
    info: StepInfo | None = None
    """The last step's diagnostics (contacts, flags)."""

    @property
    def steps(self) -> int:
        return 0 if self.state is None else self.state.steps

    def __call__(self, obs) -> np.ndarray | None:
        if self.state is None:
            self.state = init_state(np.asarray(obs.targets, dtype=float))
            self._shape = object_shape(self.object_name) if self.object_name else None
        pose = Pose(tuple(obs.object_pos_m), tuple(obs.object_quat_wxyz))
        lost = contact_lost_flags(obs, self.use_contact_forces)
        targets, self.state, info = step(self.config, obs.joint_positions, pose, self.goal, self.state, contact_lost=lost,
                                              shape=self._shape)
        self.info, self.termination = info, info.termination
        if info.termination.done:
            return None
        return targets


class WaypointPolicy:
    """Drive through ``waypoints`` in turn (the planner's path without its start, the goal
    last): the controller service's executor (``core.execution.WaypointRun``) as a batch
    policy, so evaluations run the logic the service runs.

    ``termination`` is that of the goal's episode, or the failure that ended the manipulation
    before it; ``reached_waypoints`` counts the waypoints reached, ``passed_waypoints`` those
    given up on (stuck, timed out) on the way.
    """

    def __init__(self, waypoints: tuple[Pose, ...], config: ControllerConfig = ControllerConfig(),
                 use_contact_forces: bool = True, execution: ExecutionConfig = ExecutionConfig(),
                 object_name: str | None = None, planner=None) -> None:
        """``planner(start) -> tuple[Pose, ...] | None``: a new path from ``start`` to the goal
        (without ``start``, the goal last) when the run re-plans (``execution.max_replans``);
        ``start`` is the object's pose, or the nearest pose inside the workspace box
        (``WaypointRun.plan_start``)."""
        self.run = WaypointRun(tuple(waypoints), config, execution, shape=object_shape(object_name) if object_name else None)
        self.use_contact_forces = use_contact_forces
        self.planner = planner

    @property
    def termination(self) -> Termination:
        return self.run.termination

    @property
    def total_steps(self) -> int:
        return self.run.total_steps

    @property
    def reached_waypoints(self) -> int:
        return self.run.reached_waypoints

    @property
    def passed_waypoints(self) -> int:
        return self.run.passed_waypoints

    @property
    def outcomes(self) -> list[tuple[int, Termination, int]]:
        """(waypoint index, termination, control steps commanded) per episode driven."""
        return [(e.index, e.termination, e.steps) for e in self.run.outcomes]

    def __call__(self, obs) -> np.ndarray | None:
        pose = Pose(tuple(obs.object_pos_m), tuple(obs.object_quat_wxyz))
        args = (obs.joint_positions, pose, np.asarray(obs.targets, dtype=float), contact_lost_flags(obs, self.use_contact_forces))
        out = self.run.step(*args)
        if out.needs_plan:
            start = self.run.plan_start(pose)
            self.run.replan(self.planner(start) if self.planner is not None and start is not None else None)
            out = self.run.step(*args)
        return out.targets
