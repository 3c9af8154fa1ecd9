"""Where a planner's waypoints go.

A sink is any callable taking :class:`~policies.actions.Waypoints`. Two are provided:

- :class:`TrajectorySink` feeds the controller's trajectory buffer, in one of two modes:

  * chunks with replace (``push_chunk=``, preferred): ``push_chunk(times, poses, now)``
    (``TrajectoryBuffer.push_chunk``, ``ImpedanceController.push_chunk``, or
    ``lambda t, T, now: channels.push_chunk(t, T)`` for a loop in another process). Each
    delivery pushes its whole future (the steps from ``now`` on, up to ``now + horizon_s``
    if a horizon is given) as one chunk, which replaces what is queued from its first step
    on: the newest plan always wins, and the arm keeps executing the last chunk if the
    planner stalls (until the controller's watchdog).
  * single waypoints (``push(t, T_base_tcp, now) -> bool``: ``TrajectoryBuffer.push`` or
    ``ImpedanceController.push_target``). The buffer drops a waypoint stamped at or before
    the newest queued one, so each delivery pushes only the steps from ``now`` to
    ``now + horizon_s`` (one worker period plus a margin, see
    :meth:`PlannerConfig.execution_horizon`) that are newer than the last pushed one. The
    next chunk then takes over after ``horizon_s``; the stream the controller receives is
    strictly increasing in time and never in the past.
- :class:`CollectingSink` keeps every delivered chunk (tests, offline evaluation).
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from lag_hw.clock import Clock
from lag_hw.errors import ConfigurationError, InvalidCommandError, SafetyViolationError
from policies.actions import Waypoints

PushFn = Callable[[float, np.ndarray, float], bool]
#: push_chunk(times (H,) s, poses (H, 4, 4), now) -> steps accepted (None: all of them)
ChunkPushFn = Callable[[np.ndarray, np.ndarray, float], "int | None"]


@dataclass
class SinkStats:
    """Waypoints pushed, and those not pushed: in the past, not newer than the last pushed,
    beyond the execution horizon, refused by the buffer (False), refused while a fault is latched, invalid."""

    chunks: int = 0
    pushed: int = 0
    past: int = 0
    overlap: int = 0
    beyond_horizon: int = 0
    refused: int = 0
    refused_fault: int = 0
    invalid: int = 0


class TrajectorySink:
    """Receding-horizon adapter from waypoint chunks to a timestamped pose buffer. Thread-safe.

    Args:
        push: single-waypoint push function (None when ``push_chunk`` is given).
        clock: the controller's clock (``now`` of every push).
        horizon_s: s ahead of ``now`` to push; required for single waypoints, optional
            with ``push_chunk`` (None: the whole chunk).
        push_chunk: chunk push function with replace semantics; when given, it is used.
    """

    def __init__(self, push: PushFn | None, clock: Clock, horizon_s: float | None = None, *,
                 push_chunk: ChunkPushFn | None = None) -> None:
        if push is None and push_chunk is None:
            raise ConfigurationError("TrajectorySink needs a push or a push_chunk function")
        if horizon_s is None and push_chunk is None:
            raise ConfigurationError("single-waypoint TrajectorySink needs an execution horizon (s)")
        if horizon_s is not None and not horizon_s > 0:
            raise ConfigurationError(f"execution horizon must be > 0 s, got {horizon_s}")
        self.push, self.push_chunk, self.clock = push, push_chunk, clock
        self.horizon_s = None if horizon_s is None else float(horizon_s)
        self.stats = SinkStats()
        self.last_t = -np.inf
        self._lock = threading.Lock()

    def __call__(self, waypoints: Waypoints) -> None:
        with self._lock:
            if self.push_chunk is not None:
                self._deliver_chunk(waypoints)
            else:
                self._deliver_singles(waypoints)

    def _deliver_chunk(self, waypoints: Waypoints) -> None:
        now = self.clock.now()
        st = self.stats
        st.chunks += 1
        t = waypoints.t
        a = int(np.searchsorted(t, now, side="left"))
        b = t.shape[0] if self.horizon_s is None else int(np.searchsorted(t, now + self.horizon_s, side="right"))
        b = max(a, b)
        st.past += a
        st.beyond_horizon += t.shape[0] - b
        if a == b:
            return
        try:
            n = self.push_chunk(t[a:b], waypoints.T_base_tcp[a:b], now)
        except InvalidCommandError:
            st.invalid += b - a
            return
        except SafetyViolationError:
            st.refused_fault += b - a  # latched fault: nothing is accepted until recover()
            return
        n = b - a if n is None else int(n)
        st.pushed += n
        st.refused += (b - a) - n
        if n:
            self.last_t = float(t[a + n - 1])

    def _deliver_singles(self, waypoints: Waypoints) -> None:
        now = self.clock.now()
        st = self.stats
        st.chunks += 1
        for t, T in zip(waypoints.t.tolist(), waypoints.T_base_tcp):
            if t < now:
                st.past += 1
            elif t <= self.last_t:
                st.overlap += 1
            elif t > now + self.horizon_s:
                st.beyond_horizon += 1
            else:
                try:
                    ok = self.push(t, T, now)
                except InvalidCommandError:
                    st.invalid += 1
                    continue
                except SafetyViolationError:
                    st.refused_fault += 1  # latched fault: nothing is accepted until recover()
                    return
                if ok:
                    st.pushed += 1
                    self.last_t = t
                else:
                    st.refused += 1


class CollectingSink:
    """Keeps every chunk it receives, with the clock time of its arrival."""

    def __init__(self, clock: Clock | None = None) -> None:
        self.clock = clock
        self.chunks: list[Waypoints] = []
        self.arrivals: list[float] = []
        self._lock = threading.Lock()

    def __call__(self, waypoints: Waypoints) -> None:
        with self._lock:
            self.chunks.append(waypoints)
            self.arrivals.append(self.clock.now() if self.clock is not None else float("nan"))
