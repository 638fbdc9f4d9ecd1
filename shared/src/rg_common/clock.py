"""The stack's one clock (DESIGN 3b, "one clock").

Rule: **the hand backend's clock is the stack's clock.** The sim (simulated time, mapped once to
wall time at its start) or the hand_io (wall time) stamps every ``state/rollers`` sample; every
other service stamps what it publishes on that clock, extrapolated from the newest state sample
it holds by its own monotonic clock:

    now = newest_state.stamp_s + (monotonic now - monotonic arrival of that sample)

So a command is stamped within a transport latency (~1 ms) of the state it answers, and a
recording's ``stamp`` timeline lines commands, states and events up even when the sim runs
slower or faster than wall time. A service that has seen no state yet falls back to wall time.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Protocol


class _Stamped(Protocol):
    stamp_s: float


class _LatestState(Protocol):
    def get(self) -> tuple[_Stamped, float] | None: ...


def hand_time(latest_state: _LatestState, fallback: Callable[[], float] = time.time) -> float:
    """The stack's time now, from the newest hand state held by ``latest_state`` (a
    :class:`~rg_common.latest.Latest` of ``RollerState``: value and age in seconds)."""
    got = latest_state.get()
    if got is None:
        return fallback()
    state, age_s = got
    return float(state.stamp_s) + float(age_s)
