"""Buffer of timestamped absolute TCP targets, sampled at the control rate.

A planner pushes waypoints ``(t, T_base_tcp)`` (typically 50 Hz, stamped in the
future); the control loop samples the buffer at its own time ``now``: position
linearly, orientation by slerp (:func:`lag_hw.geometry.interpolate_transform`)
between the segment's start and the next waypoint. Waypoints whose time has passed
are consumed (the newest of them becomes the segment start); a waypoint stamped at
or before the newest accepted one (out of order) or before ``now`` (in the past) is
dropped and counted. Invalid poses raise :class:`InvalidCommandError` and are counted;
the previous target is kept.
"""

from __future__ import annotations

import threading
from collections import deque
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from lag_hw.errors import InvalidCommandError
from lag_hw.geometry import interpolate_transform, is_rotation
from lag_hw.types import Pose

Array = NDArray[np.float64]


def validate_target(T: ArrayLike | Pose) -> Array:
    """A target pose (Pose or (4, 4) homogeneous matrix) -> a checked (4, 4) float64 copy.

    Raises InvalidCommandError naming the problem: wrong shape, NaN/Inf, rotation not
    orthonormal with det +1 (tolerance 1e-6), or a bottom row other than [0 0 0 1].
    """
    if isinstance(T, Pose):
        return T.matrix()
    try:
        M = np.array(T, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidCommandError(f"target must be a (4, 4) homogeneous matrix or a Pose: {exc}") from None
    if M.shape != (4, 4):
        raise InvalidCommandError(f"target must have shape (4, 4), got {M.shape}")
    if not np.all(np.isfinite(M)):
        raise InvalidCommandError("target contains NaN or Inf")
    if not np.allclose(M[3], [0.0, 0.0, 0.0, 1.0], atol=1e-9):
        raise InvalidCommandError(f"target bottom row must be [0, 0, 0, 1], got {M[3].tolist()}")
    if not is_rotation(M[:3, :3], atol=1e-6):
        raise InvalidCommandError("target rotation is not orthonormal with det +1")
    return M


@dataclass
class TrajectoryStats:
    """Counters: accepted waypoints, and each reason for dropping one."""

    accepted: int = 0
    rejected_invalid: int = 0
    dropped_out_of_order: int = 0
    dropped_past: int = 0
    consumed: int = 0


class TrajectoryBuffer:
    """Timestamped absolute poses -> the interpolated target at any time. Thread-safe.

    Times are seconds on the control loop's clock. ``capacity`` bounds the queue
    (the oldest pending waypoints are kept; a push beyond capacity is dropped as out of order).
    """

    def __init__(self, initial: ArrayLike | Pose, t0: float = 0.0, capacity: int = 1024) -> None:
        self._lock = threading.Lock()
        self._queue: deque[tuple[float, Array]] = deque()
        self._capacity = capacity
        self._anchor_t = float(t0)
        self._anchor = validate_target(initial)
        self._last_push_t = -np.inf
        self._last_arrival = float(t0)
        self.stats = TrajectoryStats()

    def push(self, t: float, T: ArrayLike | Pose, now: float) -> bool:
        """Add a waypoint at time ``t`` (s). Returns False if it was dropped (past / out of order).

        Raises InvalidCommandError for an invalid pose or time (nothing is changed).
        """
        try:
            M = validate_target(T)
            t = float(t)
            if not np.isfinite(t):
                raise InvalidCommandError(f"waypoint time must be finite, got {t}")
        except InvalidCommandError:
            with self._lock:
                self.stats.rejected_invalid += 1
            raise
        with self._lock:
            if t < now:
                self.stats.dropped_past += 1
                return False
            if t <= self._last_push_t or len(self._queue) >= self._capacity:
                self.stats.dropped_out_of_order += 1
                return False
            if not self._queue:
                # New segment starts from where the target is now, not from a stale anchor time.
                self._anchor = self._sample_locked(now)
                self._anchor_t = float(now)
            self._queue.append((t, M))
            self._last_push_t = t
            self._last_arrival = float(now)
            self.stats.accepted += 1
            return True

    def sample(self, now: float) -> Array:
        """The target (4, 4) at time ``now``; holds the last waypoint when the queue is empty."""
        with self._lock:
            while self._queue and self._queue[0][0] <= now:
                self._anchor_t, self._anchor = self._queue.popleft()
                self.stats.consumed += 1
            return self._sample_locked(now)

    def _sample_locked(self, now: float) -> Array:
        if not self._queue:
            return self._anchor.copy()
        t1, T1 = self._queue[0]
        span = t1 - self._anchor_t
        s = 1.0 if span <= 0 else min(max((now - self._anchor_t) / span, 0.0), 1.0)
        if (T1[:3, :3] == self._anchor[:3, :3]).all():  # pure translation: skip the slerp
            out = T1.copy()
            out[:3, 3] = (1.0 - s) * self._anchor[:3, 3] + s * T1[:3, 3]
            return out
        return interpolate_transform(self._anchor, T1, s)

    def reset(self, T: ArrayLike | Pose, now: float) -> None:
        """Drop every pending waypoint and hold ``T`` from ``now`` (used by recovery and stops)."""
        M = validate_target(T)
        with self._lock:
            self._queue.clear()
            self._anchor, self._anchor_t = M, float(now)
            self._last_push_t = float(now)
            self._last_arrival = float(now)

    @property
    def pending(self) -> int:
        with self._lock:
            return len(self._queue)

    @property
    def last_arrival(self) -> float:
        """Loop time ``now`` at which the newest waypoint was accepted (or the buffer reset)."""
        with self._lock:
            return self._last_arrival

    @property
    def last_push_time(self) -> float:
        """Time stamp of the newest accepted waypoint (-inf if none)."""
        with self._lock:
            return self._last_push_t
