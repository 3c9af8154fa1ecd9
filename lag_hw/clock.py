"""Clocks. Components never call ``time.time()``: they read the clock they are handed."""

from __future__ import annotations

import threading
import time
from typing import Protocol, runtime_checkable


@runtime_checkable
class Clock(Protocol):
    """Anything with ``now() -> float`` (seconds, monotonic)."""

    def now(self) -> float: ...


class MonotonicClock:
    """Wall clock: ``time.monotonic()`` in seconds."""

    def now(self) -> float:
        return time.monotonic()


class VirtualClock:
    """A clock that only moves when told to (virtual-time executor, simulation).

    ``advance_to`` refuses to go backwards, so every reader sees a monotonic time.
    """

    def __init__(self, start: float = 0.0) -> None:
        self._t = float(start)
        self._lock = threading.Lock()

    def now(self) -> float:
        return self._t

    def advance_to(self, t: float) -> None:
        with self._lock:
            if t < self._t:
                raise ValueError(f"virtual clock cannot go backwards ({t} < {self._t})")
            self._t = float(t)
