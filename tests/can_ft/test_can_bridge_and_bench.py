"""The simulation bridge (wrench source -> emulator -> virtual bus -> driver) and the bench's figures."""

from __future__ import annotations

import argparse

import numpy as np

import lag_hw
from drivers.can_ft.bench import bench_ft
from drivers.can_ft.sim_bridge import SIM_BASE_ID, start_emulated_sensor
from tests.can_ft.helpers import wait_until


def test_bridge_routes_a_time_varying_wrench_through_the_driver():
    def source(t: float) -> np.ndarray:
        return np.array([80.0, -60.0, 100.0 * np.sin(t), 15.0, -10.0, 5.0])

    sent = []
    emulator, channel = start_emulated_sensor(source, on_reading=lambda i, t, w: sent.append(w))
    ft = lag_hw.make_device("ft", "ati_netcan", interface="virtual", channel=channel, base_id=SIM_BASE_ID)
    try:
        ft.connect()
        samples = []
        ft.add_listener(samples.append)
        wait_until(lambda: len(samples) >= 50, what="50 samples")
    finally:
        ft.close()
        emulator.close()
    tol = ft.info.calibration.resolution() + 1e-9
    assert emulator.stats.saturated_readings == 0  # +-100 N is inside the simulated sensor's range
    last = {tuple(np.round(s.wrench, 6)) for s in samples}
    assert len(last) > 1  # the wrench varied over time
    for s in samples:
        assert np.any(np.all(np.abs(np.asarray(sent) - s.wrench) <= tol, axis=1)), s.wrench


def test_bench_reports_rates_and_latency_percentiles():
    figures = bench_ft(argparse.Namespace(seconds=0.3))
    for key in ("at_1khz", "max_rate"):
        f = figures[key]
        assert f["samples_per_s"] > 0 and f["latency_us"]["reads"] > 0
        assert f["latency_us"]["p50"] <= f["latency_us"]["p99"]
        assert f["dropped_frames"] == 0
