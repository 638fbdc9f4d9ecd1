"""The newest sample of a stream, with its age, so consumers can refuse stale data."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Generic, TypeVar

T = TypeVar("T")


@dataclass(frozen=True)
class Stamped(Generic[T]):
    value: T
    received_s: float
    """Receive time on the consumer's monotonic clock."""


class Latest(Generic[T]):
    """Thread-safe holder of the newest value; older values are simply replaced.

    ``clock`` is injected (monotonic seconds) so tests can drive time.
    """

    def __init__(self, clock: Callable[[], float] = time.monotonic):
        self._clock = clock
        self._lock = threading.Lock()
        self._item: Stamped[T] | None = None
        self._count = 0
        self._changed = threading.Condition(self._lock)

    def put(self, value: T) -> None:
        with self._lock:
            self._item = Stamped(value, self._clock())
            self._count += 1
            self._changed.notify_all()

    @property
    def count(self) -> int:
        """How many values were ever put."""
        with self._lock:
            return self._count

    def get(self) -> tuple[T, float] | None:
        """(value, age in seconds), or None when nothing arrived yet."""
        with self._lock:
            item = self._item
        if item is None:
            return None
        return item.value, self._clock() - item.received_s

    def fresh(self, max_age_s: float) -> T | None:
        """The value if it is at most ``max_age_s`` old, else None."""
        got = self.get()
        if got is None or got[1] > max_age_s:
            return None
        return got[0]

    def age_s(self) -> float:
        """Age of the newest value (infinite when none arrived)."""
        got = self.get()
        return float("inf") if got is None else got[1]

    def wait_newer(self, count: int, timeout_s: float) -> bool:
        """Block until more than ``count`` values were put or the timeout passes."""
        with self._changed:
            return self._changed.wait_for(lambda: self._count > count, timeout=timeout_s)

    def clear(self) -> None:
        with self._lock:
            self._item = None
