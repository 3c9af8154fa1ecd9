"""Shared memory between the control process and the planner / recorder / renderer processes.

Why: GIL-heavy Python in another *thread* of the loop's process collapses a 1 kHz loop
(measured ~100 Hz). So the loop (and a lockstep simulation) run in their own process and
everything else talks to it through shared memory, with no pickling and no locks per tick:

- :class:`SeqlockBlock`: one writer publishes a fixed-size float64 record (the arm state);
  any number of readers copy it out consistently. Sequence counter: odd while writing,
  even when stable; a reader retries if it saw an odd value or the counter moved.
- :class:`WaypointRing`: single-producer / single-consumer ring of timestamped poses
  (planner -> loop). Each slot carries its own sequence number, so a reader detects a slot
  overwritten while it copied it (counted as lost, never returned torn).
- :class:`ControlChannels`: the pair (state block + waypoint ring) under one name prefix;
  the control process ``create``s it, other processes ``attach`` by name.
- :class:`LoopBridge`: plugs the channels into a :class:`~controllers.loop.ControlLoop`
  (drains waypoints into the controller before each tick, publishes the state after it).

Memory ordering: a numpy store into shared memory is a plain store; x86-64 keeps stores in
program order (TSO), which is what the seqlock relies on. On weakly ordered CPUs (ARM) this
would need explicit fences (not provided by Python); lag-hw targets x86-64 controllers.
"""

from __future__ import annotations

from dataclasses import dataclass
from multiprocessing import shared_memory

import numpy as np
from numpy.typing import ArrayLike, NDArray

from lag_hw.errors import ConfigurationError, InvalidCommandError, SafetyViolationError

Array = NDArray[np.float64]

_HEADER = 64  # bytes reserved before the payload (keeps the counter on its own cache line)


def _open(name: str, size: int, create: bool) -> shared_memory.SharedMemory:
    try:
        return shared_memory.SharedMemory(name=name, create=create, size=size if create else 0)
    except FileExistsError:
        raise ConfigurationError(f"shared memory {name!r} already exists (another control process?)") from None
    except FileNotFoundError:
        raise ConfigurationError(f"shared memory {name!r} does not exist; start the control process first") from None


class SeqlockBlock:
    """A float64 record of ``size`` values, one writer, many readers."""

    def __init__(self, name: str, size: int, create: bool) -> None:
        self.name, self.size, self._owner = name, size, create
        self.shm = _open(name, _HEADER + 8 * size, create)
        self._seq = np.ndarray((1,), dtype=np.uint64, buffer=self.shm.buf, offset=0)
        self._data = np.ndarray((size,), dtype=np.float64, buffer=self.shm.buf, offset=_HEADER)
        if create:
            self._seq[0] = 0
            self._data[:] = np.nan

    def write(self, values: ArrayLike) -> None:
        s = int(self._seq[0])
        self._seq[0] = s + 1  # odd: writing
        self._data[:] = values
        self._seq[0] = s + 2

    def read(self, retries: int = 1000) -> tuple[int, Array] | None:
        """(version, copy of the record), version 0 = never written; None if no stable copy was seen."""
        for _ in range(retries):
            s1 = int(self._seq[0])
            if s1 & 1:
                continue
            out = self._data.copy()
            if int(self._seq[0]) == s1:
                return s1 // 2, out
        return None

    def close(self) -> None:
        self._seq = self._data = None  # release the buffer views before closing
        self.shm.close()
        if self._owner:
            self.shm.unlink()


class WaypointRing:
    """SPSC ring of ``capacity`` waypoints (t [s], T (4, 4)) in shared memory."""

    SLOT = 17  # t + 16 matrix entries

    def __init__(self, name: str, capacity: int, create: bool) -> None:
        self.name, self.capacity, self._owner = name, capacity, create
        size = _HEADER + 8 * capacity + 8 * capacity * self.SLOT
        self.shm = _open(name, size, create)
        self._write = np.ndarray((1,), dtype=np.uint64, buffer=self.shm.buf, offset=0)
        self._slot_seq = np.ndarray((capacity,), dtype=np.uint64, buffer=self.shm.buf, offset=_HEADER)
        self._slots = np.ndarray((capacity, self.SLOT), dtype=np.float64, buffer=self.shm.buf,
                                 offset=_HEADER + 8 * capacity)
        if create:
            self._write[0] = 0
            self._slot_seq[:] = 0
        self._read = int(self._write[0])  # a reader starts at the present
        self.lost = 0

    def push(self, t: float, T: ArrayLike) -> None:
        """Producer: append one waypoint (the pose is checked for shape/finiteness here)."""
        M = np.asarray(T, dtype=np.float64)
        if M.shape != (4, 4) or not np.all(np.isfinite(M)) or not np.isfinite(t):
            raise InvalidCommandError(f"waypoint must be a finite time and a finite (4, 4) pose, got shape {M.shape}")
        i = int(self._write[0])
        k = i % self.capacity
        self._slot_seq[k] = 2 * i + 1
        self._slots[k, 0] = t
        self._slots[k, 1:] = M.ravel()
        self._slot_seq[k] = 2 * i + 2
        self._write[0] = i + 1

    def drain(self) -> list[tuple[float, Array]]:
        """Consumer: every waypoint pushed since the last drain (oldest first); lost ones counted."""
        w = int(self._write[0])
        if w - self._read > self.capacity:
            self.lost += w - self._read - self.capacity
            self._read = w - self.capacity
        out = []
        for i in range(self._read, w):
            k = i % self.capacity
            row = self._slots[k].copy()
            if int(self._slot_seq[k]) != 2 * i + 2:  # overwritten (or being written) meanwhile
                self.lost += 1
                continue
            out.append((float(row[0]), row[1:].reshape(4, 4)))
        self._read = w
        return out

    def close(self) -> None:
        self._write = self._slot_seq = self._slots = None
        self.shm.close()
        if self._owner:
            self.shm.unlink()


@dataclass(frozen=True)
class SharedArmState:
    """The arm state as the control process last published it (times on the loop's clock, s)."""

    version: int
    t: float
    q: Array
    dq: Array
    tau: Array
    T_base_tcp: Array
    mode: int
    faulted: bool
    cycles: int


MODE_CODES = {"track": 0, "hold": 1, "stop": 2, "fault": 3}


class ControlChannels:
    """State block + waypoint ring for an n-joint arm, named ``<prefix>_state`` / ``<prefix>_wp``."""

    def __init__(self, prefix: str, n: int = 7, capacity: int = 256, create: bool = False) -> None:
        self.prefix, self.n = prefix, n
        self._layout = (1, n, n, n, 16, 1, 1, 1)  # t, q, dq, tau, T, mode, faulted, cycles
        size = sum(self._layout)
        self.state = SeqlockBlock(f"{prefix}_state", size, create)
        try:
            self.waypoints = WaypointRing(f"{prefix}_wp", capacity, create)
        except BaseException:
            self.state.close()
            raise

    @classmethod
    def create(cls, prefix: str, n: int = 7, capacity: int = 256) -> "ControlChannels":
        return cls(prefix, n, capacity, create=True)

    @classmethod
    def attach(cls, prefix: str, n: int = 7, capacity: int = 256) -> "ControlChannels":
        return cls(prefix, n, capacity, create=False)

    def publish_state(self, t: float, q: Array, dq: Array, tau: Array, T: Array, mode: str, faulted: bool,
                      cycles: int) -> None:
        rec = np.concatenate([[t], q, dq, tau, np.asarray(T).ravel(),
                              [MODE_CODES.get(mode, -1), float(faulted), float(cycles)]])
        self.state.write(rec)

    def read_state(self) -> SharedArmState | None:
        """The newest state, or None if none was published yet (or no stable copy)."""
        got = self.state.read()
        if got is None or got[0] == 0:
            return None
        v, r = got
        n = self.n
        return SharedArmState(version=v, t=float(r[0]), q=r[1:1 + n], dq=r[1 + n:1 + 2 * n],
                              tau=r[1 + 2 * n:1 + 3 * n], T_base_tcp=r[1 + 3 * n:17 + 3 * n].reshape(4, 4),
                              mode=int(r[17 + 3 * n]), faulted=bool(r[18 + 3 * n]), cycles=int(r[19 + 3 * n]))

    def close(self) -> None:
        self.waypoints.close()
        self.state.close()


class LoopBridge:
    """Connects :class:`ControlChannels` to a control loop: ``loop.bridge = LoopBridge(channels)``."""

    def __init__(self, channels: ControlChannels) -> None:
        self.channels = channels
        self.rejected = 0

    def before_tick(self, loop, now: float) -> None:
        for t, T in self.channels.waypoints.drain():
            try:
                loop.controller.push_target(t, T, now)
            except (InvalidCommandError, SafetyViolationError):  # counted; the planner reads the mode
                self.rejected += 1

    def after_tick(self, loop, now: float, state, out) -> None:
        ctl = loop.controller
        self.channels.publish_state(now, state.joints.q, state.joints.dq, out.tau, state.tcp.matrix(),
                                    out.mode.value, ctl.latch.latched, loop.cycles)
