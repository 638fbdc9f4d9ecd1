"""Executing a planner path: which waypoint to drive to after one has ended.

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

Kept outside :class:`~rg_controller.core.config.ControllerConfig` on purpose: that config names
the controller version recorded with the reachability data, which execution does not change.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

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

    def __post_init__(self) -> None:
        object.__setattr__(self, "on_waypoint_failure", WaypointFailure(self.on_waypoint_failure))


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
