"""Sort received frames and pair the two strain-gauge frames into readings (pure logic, no I/O).

A reading is frame 0x0 (status, sg0, sg2, sg4) followed by frame 0x1 (sg1, sg3,
sg5) from the sensor's base id. A frame that cannot belong to a reading is
discarded and counted by reason; no frame is ever paired with one from another
request: the driver calls :meth:`ReadingAssembler.new_request` before each request,
which discards a half-received reading.

A real sensor sends 0x0 before 0x1 (one node, in order, and 0x0 also wins
arbitration). The protocol has no sequence number, so two readings that both
arrive swapped *and* late (after the next request went out) could still pair
across readings; the emulator can inject each fault alone, and each alone is safe.
"""

from __future__ import annotations

from drivers.can_ft import protocol as p
from drivers.can_ft.stats import Counters

_KIND_COUNTER = {
    p.ProtocolErrorKind.WRONG_DLC: "wrong_dlc",
    p.ProtocolErrorKind.UNKNOWN_OPCODE: "unknown_opcode",
    p.ProtocolErrorKind.WRONG_BASE_ID: "foreign_id",
    p.ProtocolErrorKind.BAD_VALUE: "bad_value",
}


def classify(base_id: int, frame: p.Frame, counters: Counters) -> p.Response | None:
    """The decoded response, or None after counting why ``frame`` was discarded."""
    try:
        return p.decode_response(base_id, frame)
    except p.ProtocolError as exc:
        counters.add(_KIND_COUNTER[exc.kind])
        return None


class ReadingAssembler:
    """Turns a stream of decoded responses into complete :class:`~drivers.can_ft.protocol.StrainGaugeReading`."""

    def __init__(self, counters: Counters) -> None:
        self._counters = counters
        self._pending: p.StrainGaugesA | None = None

    @property
    def half_received(self) -> bool:
        """A frame 0x0 is waiting for its 0x1."""
        return self._pending is not None

    def new_request(self) -> None:
        """A new request goes out: a half-received reading can no longer be completed safely."""
        if self._pending is not None:
            self._counters.add("unmatched")
            self._pending = None

    def feed(self, response: p.Response) -> p.StrainGaugeReading | None:
        """The completed reading if ``response`` completes one, else None (frame kept or discarded)."""
        if isinstance(response, p.StrainGaugesA):
            self.new_request()  # a second 0x0 replaces the first, which lost its 0x1
            self._pending = response
            return None
        if isinstance(response, p.StrainGaugesB):
            if self._pending is None:
                self._counters.add("out_of_order")
                return None
            reading = p.combine_strain_gauges(self._pending, response)
            self._pending = None
            return reading
        self._counters.add("unexpected")
        return None
