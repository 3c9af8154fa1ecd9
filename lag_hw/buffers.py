"""Thread-safe latest-value buffer with blocking "next fresh sample" reads."""

from __future__ import annotations

import threading
import time
from typing import Generic, TypeVar

T = TypeVar("T")


class LatestValue(Generic[T]):
    """Holds the newest published value and a sequence number.

    Producers call :meth:`publish`; consumers either take the newest value
    (:meth:`latest`) or block until a value newer than the one they last saw
    arrives (:meth:`wait_newer`). Nothing is queued: a slow consumer sees the newest
    value, never a backlog (use a recorder for lossless streams).
    """

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._value: T | None = None
        self._seq = 0

    def publish(self, value: T) -> int:
        with self._cond:
            self._value = value
            self._seq += 1
            self._cond.notify_all()
            return self._seq

    def latest(self) -> tuple[int, T | None]:
        with self._cond:
            return self._seq, self._value

    def wait_newer(self, seen_seq: int, timeout: float) -> tuple[int, T] | None:
        """Block up to ``timeout`` s (wall clock) for a value with sequence > ``seen_seq``."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while self._seq <= seen_seq or self._value is None:
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return None
                self._cond.wait(remaining)
            return self._seq, self._value

    def clear(self) -> None:
        with self._cond:
            self._value = None
