"""Executing a planner path: which waypoint to drive to after one has ended, and the one
executor (:class:`WaypointRun`) that the controller service and the batch policy both run.

A path is a tuple of waypoints, the goal last. Each waypoint gets its own aim-and-roll episode;
when it ends, :func:`next_waypoint` says where to go next:

* reached: the next waypoint (or done, after the goal);
* not reached (stuck or timed out: the object is still held but cannot get closer), an
  intermediate waypoint is only a means to the goal, so by default the executor goes on to the
  next waypoint (``WaypointFailure.NEXT``); ``GOAL`` drives straight to the goal from there and
  ``STOP`` ends the manipulation (the old behaviour);
* dropped (a slip: the pose jumped), the manipulation ends unless ``continue_after_drop``: a
  real object may have left the hand.

The goal's own episode decides success; the executor never retries a waypoint (a stuck episode
would stall again from the same place).

Re-planning (``max_replans``) asks the planner for a path from where the object is. A failed
episode usually ends with the object just outside the workspace box the planner samples in
(of the 41 failed planner trials of an ablation run that asked for a plan and never got one,
39 had the object outside it, most by under 10 mm): :meth:`WaypointRun.plan_start` then gives the planner the nearest pose
inside the box (same orientation) and the new path starts with that pose, a short shift back
into the box; beyond ``replan_outside_m`` the object has left the hand's reach and no plan is
asked for.

Kept outside :class:`~rg_controller.core.config.ControllerConfig` on purpose: that config names
the controller version recorded with the reachability data, which execution does not change.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from rg_common import hand
from rg_common.contact_geometry import BoxShape
from rg_common.geometry import Pose

from .config import ControllerConfig
from .controller import ControllerState, StepInfo, init_state, step
from .termination import Termination


class WaypointFailure(str, Enum):
    NEXT = "next"
    """Go on to the next waypoint."""
    GOAL = "goal"
    """Drive straight to the goal."""
    STOP = "stop"
    """End the manipulation with the failure."""


@dataclass(frozen=True)
class ExecutionConfig:
    on_waypoint_failure: WaypointFailure = WaypointFailure.NEXT
    continue_after_drop: bool = False
    max_replans: int = 0
    """Closed loop: when a waypoint (the goal included) is not reached (stuck, timed out) or
    the object slipped (dropped), ask for a new path from the current pose, at most this many
    times per run (0: never; the caller must be able to plan, see :meth:`WaypointRun.replan`).
    Without a new path the rules above apply."""
    replan_outside_m: float = 0.010
    """How far outside the workspace box (largest axis) the object may be for a re-plan: the
    planner starts from the nearest pose inside the box and the path first drives there
    (:meth:`WaypointRun.plan_start`); 0: only from inside the box."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "on_waypoint_failure", WaypointFailure(self.on_waypoint_failure))
        if not (isinstance(self.max_replans, int) and self.max_replans >= 0):
            raise ValueError(f"max_replans must be an int >= 0, got {self.max_replans!r}")
        if not (math.isfinite(self.replan_outside_m) and self.replan_outside_m >= 0):
            raise ValueError(f"replan_outside_m must be finite and >= 0, got {self.replan_outside_m!r}")


def replan_start(pose: Pose, outside_m: float) -> Pose | None:
    """Where a re-plan starts from the object's ``pose``: the pose itself inside the workspace
    box; outside it by at most ``outside_m`` on every axis, the nearest pose inside the box with
    the same orientation; farther (or non-finite), None."""
    p = np.asarray(pose.position, dtype=float)
    if not np.all(np.isfinite(p)) or not np.all(np.isfinite(pose.quat)):
        return None
    if not hand.in_workspace(p, margin_m=outside_m):
        return None
    if hand.in_workspace(p):
        return pose
    half = np.asarray(hand.WORKSPACE_HALF_EXTENT_M)
    return Pose.of(np.clip(p, -half, half), pose.quat)


def next_waypoint(config: ExecutionConfig, index: int, count: int, termination: Termination) -> int | None:
    """The index of the waypoint to drive to after waypoint ``index`` (of ``count``, the goal
    last) ended with ``termination``; None when the manipulation is over."""
    if not 0 <= index < count:
        raise ValueError(f"waypoint index {index} outside 0..{count - 1}")
    if not termination.done:
        raise ValueError("the waypoint's episode has not ended")
    last = index == count - 1
    if termination.success:
        return None if last else index + 1
    if last:
        return None
    if termination is Termination.DROPPED and not config.continue_after_drop:
        return None
    if config.on_waypoint_failure is WaypointFailure.STOP:
        return None
    return index + 1 if config.on_waypoint_failure is WaypointFailure.NEXT else count - 1


@dataclass(frozen=True)
class EpisodeEnd:
    """One waypoint's episode ended: ``next_index`` is where the run goes on (None: finished;
    with ``replan`` the run waits for :meth:`WaypointRun.replan`)."""

    index: int
    termination: Termination
    steps: int
    """Control steps commanded in this episode."""
    next_index: int | None
    replan: bool = False


class WaypointStatus(str, Enum):
    REACHED = "reached"
    PASSED = "passed"
    """Given up on (stuck, timed out) on the way to the goal."""
    REPLANNED = "replanned"
    """Not reached; a new path was planned from where the object was."""
    FAILED = "failed"
    """The episode that ended the run without reaching it."""
    NOT_DRIVEN = "not_driven"


@dataclass(frozen=True)
class RunStep:
    """What one call of :meth:`WaypointRun.step` produced."""

    targets: np.ndarray | None
    """The 12 joint targets, or None once the run has finished. With ``info.hold`` they are
    the hold command (the previous targets): a batch sim applies them, a service need not
    send them."""
    info: StepInfo | None
    """The core's diagnostics of the step that made ``targets`` (None when finished)."""
    ended: tuple[EpisodeEnd, ...] = ()
    """Episodes that ended at this observation (before ``targets`` were computed)."""
    needs_plan: bool = False
    """The run waits for a new path from this observation's pose: call
    :meth:`WaypointRun.replan`, then :meth:`WaypointRun.step` again with the same observation."""


@dataclass
class WaypointRun:
    """Drive through ``waypoints`` (the goal last), one aim-and-roll episode each.

    Pure and clock-free: the caller feeds one observation per control period to :meth:`step`
    and sends the targets it returns. When an episode ends, :func:`next_waypoint` picks where
    to go on, and the next episode starts at the same observation from ``initial_targets``
    (the hand's current targets: the grasp's squeeze carries over). The caller's own limits
    (a deadline, a stop request) end the run with :meth:`abort`. ``termination`` is that of
    the goal's episode, or the failure that ended the run before it.
    """

    waypoints: tuple[Pose, ...]
    config: ControllerConfig = field(default_factory=ControllerConfig)
    execution: ExecutionConfig = field(default_factory=ExecutionConfig)
    shape: BoxShape | None = None
    """The held object's convex parts (``rg_common.contact_geometry.object_shape``): the core's
    contact geometry with ``config.contact_model == "shape"``; None: the sphere model."""
    index: int | None = 0
    state: ControllerState | None = None
    total_steps: int = 0
    reached_waypoints: int = 0
    passed_waypoints: int = 0
    termination: Termination = Termination.RUNNING
    outcomes: list[EpisodeEnd] = field(default_factory=list)
    replans: int = 0
    awaiting_plan: bool = False
    _episode_steps: int = 0
    _recentre: Pose | None = None

    def __post_init__(self) -> None:
        self.waypoints = tuple(self.waypoints)
        if not self.waypoints:
            self.index, self.termination = None, Termination.REACHED

    @property
    def done(self) -> bool:
        return self.index is None

    @property
    def success(self) -> bool:
        return self.done and self.termination.success and self.reached_last

    @property
    def reached_last(self) -> bool:
        return not self.outcomes or (self.outcomes[-1].index == len(self.waypoints) - 1 and self.outcomes[-1].termination.success)

    @property
    def current(self) -> Pose | None:
        return None if self.index is None else self.waypoints[self.index]

    def step(self, joints: np.ndarray, pose: Pose, initial_targets: np.ndarray | None,
             contact_lost: np.ndarray | None = None) -> RunStep:
        ended: list[EpisodeEnd] = []
        while self.index is not None:
            if self.awaiting_plan:
                return RunStep(None, None, tuple(ended), needs_plan=True)
            if self.state is None:
                self.state = init_state(initial_targets)
            targets, self.state, info = step(self.config, joints, pose, self.waypoints[self.index], self.state,
                                             contact_lost=contact_lost, shape=self.shape)
            if not info.termination.done:
                self.total_steps += 1
                self._episode_steps += 1
                return RunStep(targets, info, tuple(ended))
            ended.append(self._end(info.termination))
            initial_targets = targets
        return RunStep(None, None, tuple(ended))

    def abort(self, termination: Termination = Termination.TIMEOUT) -> EpisodeEnd | None:
        """End the run now (the caller's deadline or stop): the current episode ends with
        ``termination`` and no other waypoint is driven."""
        if self.index is None:
            return None
        if self.awaiting_plan:  # the failed episode is already recorded: it ends the run
            self.awaiting_plan = False
            failed = self.outcomes[-1]
            end = self.outcomes[-1] = EpisodeEnd(failed.index, failed.termination, failed.steps, None)
            self.termination, self.index = end.termination, None
            return end
        end = EpisodeEnd(self.index, termination, self._episode_steps, None)
        self.outcomes.append(end)
        self.termination, self.index, self.state, self._episode_steps = termination, None, None, 0
        return end

    def plan_start(self, pose: Pose) -> Pose | None:
        """While the run waits for a plan: the start the planner should plan from, given the
        object's current ``pose`` (:func:`replan_start`: the pose itself, or the nearest pose
        inside the workspace box, which :meth:`replan` then drives to first); None: do not plan
        (the object is too far outside the box), answer :meth:`replan` with None."""
        if not self.awaiting_plan:
            raise RuntimeError("the run is not waiting for a plan")
        start = replan_start(pose, self.execution.replan_outside_m)
        self._recentre = None if start is None or start is pose else start
        return start

    def replan(self, path: tuple[Pose, ...] | None) -> None:
        """Answer a ``needs_plan``: ``path`` (the new waypoints from the start
        :meth:`plan_start` gave, the goal last, without that start) replaces the waypoints not
        yet driven, after the shift back into the box when the start was moved there; None (no
        path found, no planner) goes on by the rules of :func:`next_waypoint`."""
        if not self.awaiting_plan or self.index is None:
            raise RuntimeError("the run is not waiting for a plan")
        self.awaiting_plan = False
        recentre, self._recentre = self._recentre, None
        failed = self.outcomes[-1]
        if path:
            if recentre is not None:
                path = (recentre,) + tuple(path)
            self.replans += 1
            self.waypoints = self.waypoints[:self.index + 1] + tuple(path)
            self.outcomes[-1] = EpisodeEnd(failed.index, failed.termination, failed.steps, self.index + 1, replan=True)
            self.index = self.index + 1
            return
        nxt = next_waypoint(self.execution, self.index, len(self.waypoints), failed.termination)
        self.outcomes[-1] = EpisodeEnd(failed.index, failed.termination, failed.steps, nxt)
        self._go_on(failed.termination, nxt)

    def waypoint_status(self) -> tuple[WaypointStatus, ...]:
        """Per waypoint (``self.waypoints``, re-planned paths included): how it went."""
        status = [WaypointStatus.NOT_DRIVEN] * len(self.waypoints)
        for e in self.outcomes:
            if e.termination.success:
                status[e.index] = WaypointStatus.REACHED
            elif e.replan:
                status[e.index] = WaypointStatus.REPLANNED
            elif e.next_index is None:
                status[e.index] = WaypointStatus.FAILED
            else:
                status[e.index] = WaypointStatus.PASSED
        return tuple(status)

    def _end(self, termination: Termination) -> EpisodeEnd:
        assert self.index is not None
        if not termination.success and self.replans < self.execution.max_replans:
            end = EpisodeEnd(self.index, termination, self._episode_steps, self.index, replan=True)
            self.outcomes.append(end)
            self.awaiting_plan, self.state, self._episode_steps = True, None, 0
            return end
        nxt = next_waypoint(self.execution, self.index, len(self.waypoints), termination)
        end = EpisodeEnd(self.index, termination, self._episode_steps, nxt)
        self.outcomes.append(end)
        self._go_on(termination, nxt)
        return end

    def _go_on(self, termination: Termination, nxt: int | None) -> None:
        assert self.index is not None
        if termination.success:
            self.reached_waypoints += 1
        if nxt is None:
            self.termination = termination
        else:
            self.passed_waypoints += nxt - self.index - int(termination.success)
        self.index, self.state, self._episode_steps = nxt, None, 0
