"""Where a planner's waypoints go.

A sink is any callable taking :class:`~policies.actions.Waypoints`. Two are provided:

- :class:`TrajectorySink` feeds the controller's trajectory buffer through a push
  function ``push(t, T_base_tcp, now) -> bool`` (``TrajectoryBuffer.push`` or
  ``ImpedanceController.push_target``). The buffer keeps the first waypoint stamped at
  a time and drops later ones at or before it, so a receding-horizon planner must not
  push a whole 1-2 s chunk: each delivery pushes only the steps from ``now`` to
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
    """Receding-horizon adapter from waypoint chunks to a timestamped pose buffer. Thread-safe."""

    def __init__(self, push: PushFn, clock: Clock, horizon_s: float) -> None:
        if not horizon_s > 0:
            raise ConfigurationError(f"execution horizon must be > 0 s, got {horizon_s}")
        self.push, self.clock, self.horizon_s = push, clock, float(horizon_s)
        self.stats = SinkStats()
        self.last_t = -np.inf
        self._lock = threading.Lock()

    def __call__(self, waypoints: Waypoints) -> None:
        with self._lock:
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
