"""Counters of the ATI Net CAN driver: samples, discarded frames by reason, retries, bus errors."""

from __future__ import annotations

from dataclasses import dataclass, fields


@dataclass(frozen=True)
class DroppedFrames:
    """Frames the driver discarded, by reason.

    wrong_dlc: payload length not the one the protocol gives for that opcode (also truncated frames).
    unknown_opcode: an opcode with no response in the protocol (0xA, 0xB, 0xC).
    foreign_id: a data frame from another base id (another device on the bus).
    not_data: remote frames and extended (29-bit) ids.
    bad_value: right length but an invalid value (NaN matrix element, unknown unit code...).
    unmatched: a strain-gauge frame 0x0 whose 0x1 never came (or was replaced by a newer 0x0).
    out_of_order: a strain-gauge frame 0x1 without a pending 0x0 before it.
    unexpected: a well-formed response the driver did not ask for at that moment.
    """

    wrong_dlc: int = 0
    unknown_opcode: int = 0
    foreign_id: int = 0
    not_data: int = 0
    bad_value: int = 0
    unmatched: int = 0
    out_of_order: int = 0
    unexpected: int = 0

    @property
    def total(self) -> int:
        return sum(getattr(self, f.name) for f in fields(self))


@dataclass(frozen=True)
class AtiNetCanStats:
    """A snapshot of the driver's counters since :meth:`connect`.

    samples: samples published (valid and flagged). invalid_samples: of those, with a
    non-zero status word. requests: strain-gauge requests sent. retries: requests
    re-sent after no reading came within the poll timeout (handshake retries too).
    missed_polls: polls left unanswered after all retries. error_frames: CAN error
    frames received. bus_errors: bus-off or interface errors seen. reconnects: bus
    re-opened after a bus error.
    """

    samples: int = 0
    invalid_samples: int = 0
    requests: int = 0
    retries: int = 0
    missed_polls: int = 0
    error_frames: int = 0
    bus_errors: int = 0
    reconnects: int = 0
    dropped: DroppedFrames = DroppedFrames()


_DROP_NAMES = tuple(f.name for f in fields(DroppedFrames))
_STAT_NAMES = tuple(f.name for f in fields(AtiNetCanStats) if f.name != "dropped")


class Counters:
    """The counters behind :class:`AtiNetCanStats`; ``add("wrong_dlc")`` counts a dropped frame.

    One writer at a time (the connecting thread, then the polling thread), any number
    of readers: plain integer updates, so counting costs well under a microsecond.
    """

    def __init__(self) -> None:
        self._n: dict[str, int] = dict.fromkeys(_DROP_NAMES + _STAT_NAMES, 0)

    def add(self, name: str, n: int = 1) -> None:
        self._n[name] += n

    def get(self, name: str) -> int:
        return self._n[name]

    def snapshot(self) -> AtiNetCanStats:
        n = dict(self._n)
        return AtiNetCanStats(**{k: n[k] for k in _STAT_NAMES},
                              dropped=DroppedFrames(**{k: n[k] for k in _DROP_NAMES}))

    def reset(self) -> None:
        self._n = dict.fromkeys(self._n, 0)
