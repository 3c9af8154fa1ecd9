"""Helpers shared by the CAN F/T tests."""

from __future__ import annotations

import time

import numpy as np

TOL = 1e-3  # N and N m: the accuracy the driver must reach through the emulator's calibration


def wait_until(predicate, timeout: float = 5.0, what: str = "condition") -> None:
    """Poll ``predicate`` until true; fail after a generous ``timeout`` (never a pass criterion on speed)."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.002)


class SampleLog:
    """Listener that keeps every published sample (the driver's read() only gives the newest)."""

    def __init__(self) -> None:
        self.samples = []

    def __call__(self, sample) -> None:
        self.samples.append(sample)

    def valid(self):
        return [s for s in self.samples if s.valid]

    def assert_all_equal(self, wrench, tol: float = TOL) -> None:
        """Every valid sample equals ``wrench`` (6,): no corrupted sample reached a consumer."""
        w = np.asarray(wrench, dtype=float)
        bad = [s for s in self.valid() if np.max(np.abs(s.wrench - w)) > tol]
        assert not bad, f"{len(bad)} corrupted samples, first {bad[0].wrench} != {w}"
