"""TimedRing: a fixed-capacity ring of timestamped arrays with interpolated look-ups.

Samples must arrive in increasing time order (a sample not newer than the newest
one is refused and counted). Look-ups interpolate linearly between neighbours and
hold the end values outside the recorded span; callers decide what span is
acceptable (``oldest``, ``newest``). Thread-safe: one writer (the recorder) and
any number of readers (the workers).
"""

from __future__ import annotations

import threading

import numpy as np
from numpy.typing import ArrayLike, NDArray

from lag_hw.errors import ConfigurationError


class TimedRing:
    """Up to ``capacity`` samples of shape ``shape`` (float64) with times (s)."""

    def __init__(self, capacity: int, shape: tuple[int, ...]) -> None:
        if capacity < 2:
            raise ConfigurationError(f"ring capacity must be >= 2, got {capacity}")
        self._t = np.zeros(capacity)
        self._x = np.zeros((capacity, *shape))
        self._cap = capacity
        self._head = 0  # next write index
        self._count = 0
        self._lock = threading.Lock()
        self.refused = 0

    def __len__(self) -> int:
        return self._count

    @property
    def newest(self) -> float:
        """Time (s) of the newest sample; -inf when empty."""
        with self._lock:
            return float(self._t[(self._head - 1) % self._cap]) if self._count else -np.inf

    @property
    def oldest(self) -> float:
        """Time (s) of the oldest sample kept; +inf when empty."""
        with self._lock:
            return float(self._t[(self._head - self._count) % self._cap]) if self._count else np.inf

    def append(self, t: float, x: ArrayLike) -> bool:
        """Add a sample; False (counted in ``refused``) when ``t`` is not newer than the newest."""
        with self._lock:
            if self._count and t <= self._t[(self._head - 1) % self._cap]:
                self.refused += 1
                return False
            self._t[self._head] = t
            self._x[self._head] = x
            self._head = (self._head + 1) % self._cap
            self._count = min(self._count + 1, self._cap)
            return True

    def span(self, t_from: float, t_to: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Copies of the samples covering [t_from, t_to] plus one neighbour each side: times (M,), values (M, ...)."""
        with self._lock:
            if not self._count:
                return np.zeros(0), np.zeros((0, *self._x.shape[1:]))
            idx = (self._head - self._count + np.arange(self._count)) % self._cap
            t = self._t[idx]
            lo = max(int(np.searchsorted(t, t_from, side="right")) - 1, 0)
            hi = min(int(np.searchsorted(t, t_to, side="left")) + 1, self._count)
            sel = idx[lo:hi]
            return self._t[sel].copy(), self._x[sel].copy()

    def resample(self, times: ArrayLike) -> NDArray[np.float64]:
        """Values (len(times), ...) linearly interpolated at increasing ``times``; ends held outside the span."""
        tq = np.asarray(times, dtype=np.float64)
        t, x = self.span(float(tq[0]), float(tq[-1]))
        if t.shape[0] == 0:
            raise ValueError("cannot resample an empty ring")
        flat = x.reshape(t.shape[0], -1)
        out = np.stack([np.interp(tq, t, flat[:, j]) for j in range(flat.shape[1])], axis=-1)
        return out.reshape((tq.shape[0], *x.shape[1:]))

    def bracket(self, t_query: float) -> tuple[float, NDArray[np.float64], float, NDArray[np.float64]]:
        """The samples just before/at and just after ``t_query``: (t0, x0, t1, x1) (equal at the ends)."""
        t, x = self.span(t_query, t_query)
        if t.shape[0] == 0:
            raise ValueError("empty ring")
        j = int(np.searchsorted(t, t_query, side="right"))
        i0, i1 = max(j - 1, 0), min(j, t.shape[0] - 1)
        return float(t[i0]), x[i0], float(t[i1]), x[i1]
