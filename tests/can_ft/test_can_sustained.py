"""Sustained 1 kHz polling for 10 s on the virtual bus: no reading is lost, duplicated, reordered or corrupted.

Counted, not timed: the emulator records every reading it sends (index and wrench);
the driver's listener records every sample it publishes. The two sequences must be
the same, element by element.
"""

from __future__ import annotations

import time

import numpy as np

from tests.can_ft.helpers import TOL, wait_until

SECONDS = 10.0


def test_ten_seconds_at_1khz_lose_no_reading(make_emulator, make_sensor):
    sent: list[tuple[int, np.ndarray]] = []
    k = 0

    def varying(t: float) -> np.ndarray:
        # a new, different wrench for every reading, so an off-by-one pairing cannot pass
        nonlocal k
        k += 1
        x = (k * 7919 % 1000) / 1000.0 - 0.5
        return np.array([20 * x, -15 * x, 10 * x, 4 * x, -3 * x, 2 * x])

    emu = make_emulator(wrench=varying, on_reading=lambda i, t, w: sent.append((i, w)))
    # A generous poll timeout: a loaded shared machine must not turn slowness into retries. With 50 ms a
    # fresh-clone CI run once timed out waiting for a sent reading (a stall of the in-process emulator thread
    # between the two frames of one reading outlasting the timeout and its grace, so the driver correctly
    # refused to pair the halves); 0.5 s makes that need a stall of over a second.
    s = make_sensor(rate_hz=1000.0, poll_timeout=0.5)
    samples = []
    s.add_listener(samples.append)
    s.connect()
    time.sleep(SECONDS)
    emu.go_silent()
    wait_until(lambda: s.stats.missed_polls >= 1, timeout=10.0, what="the driver to notice the silence")
    # A reading the emulator sent just before the silence may still be on its way on a loaded machine
    # (the emulator thread descheduled between counting it and sending its frames): let it arrive, so
    # closing the sensor cannot masquerade as a lost sample. A really lost reading still fails here.
    try:
        wait_until(lambda: len(samples) >= emu.stats.readings_sent, timeout=5.0,
                   what="every reading the emulator sent to reach the driver")
    except AssertionError as exc:
        raise AssertionError(f"{exc}: sent {emu.stats.readings_sent}, published {len(samples)}, "
                             f"driver stats {s.stats}") from None
    s.close()

    st = s.stats
    assert [i for i, _ in sent] == list(range(1, len(sent) + 1))
    assert len(samples) == len(sent) == st.samples == emu.stats.readings_sent
    assert st.dropped.total == 0 and st.invalid_samples == 0
    got = np.array([x.wrench for x in samples])
    want = np.array([w for _, w in sent])
    assert np.max(np.abs(got - want)) < TOL
    assert np.all(np.diff([x.t for x in samples]) > 0)
    # the rate is reported, not asserted (shared, noisy machine); it shows what the run exercised
    print(f"\n{len(samples)} samples in {SECONDS:.0f} s = {len(samples) / SECONDS:.0f} Hz, retries {st.retries}")
    assert len(samples) > 0.2 * SECONDS * 1000  # the run did poll (far below 1 kHz only if the machine stalls)
