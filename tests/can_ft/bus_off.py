"""A python-can virtual bus that can go bus-off, the way a real CAN interface reports it.

Real interfaces report bus-off through ``BusABC.state == BusState.ERROR`` (e.g.
PCAN, Kvaser) or by raising ``CanOperationError`` on send (e.g. socketcan with
ENOBUFS / ENETDOWN). This subclass does either, per channel, for a given number of
times, so a driver under test meets the real python-can API and nothing of the
driver is mocked. Used as ``interface="tests.can_ft.bus_off:BusOffVirtualBus"``.
"""

from __future__ import annotations

import math
import threading

import can
from can.interfaces.virtual import VirtualBus

_lock = threading.Lock()
_state_errors: dict[str, float] = {}  # channel -> remaining state reads that report ERROR
_send_errors: dict[str, float] = {}  # channel -> remaining sends that raise


def trip_state(channel: str, times: float = 1) -> None:
    """The next ``times`` reads of ``state`` on ``channel`` report BusState.ERROR (math.inf: until cleared)."""
    with _lock:
        _state_errors[channel] = times


def trip_send(channel: str, times: float = 1) -> None:
    """The next ``times`` sends on ``channel`` raise CanOperationError (math.inf: until cleared)."""
    with _lock:
        _send_errors[channel] = times


def clear() -> None:
    with _lock:
        _state_errors.clear()
        _send_errors.clear()


def _take(table: dict[str, float], channel: str) -> bool:
    with _lock:
        left = table.get(channel, 0)
        if left <= 0:
            return False
        table[channel] = left if math.isinf(left) else left - 1
        return True


class BusOffVirtualBus(VirtualBus):
    @property
    def state(self) -> can.BusState:
        return can.BusState.ERROR if _take(_state_errors, self.channel_id) else can.BusState.ACTIVE

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if _take(_send_errors, self.channel_id):
            raise can.CanOperationError("Failed to transmit: No buffer space available [Error Code 105] (bus-off)")
        super().send(msg, timeout)
