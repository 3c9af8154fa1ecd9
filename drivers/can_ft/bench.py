"""``lag-hw bench ft``: CAN F/T samples per second on the virtual bus and emulator-to-reader latency.

For each polling rate (1 kHz, and 20 kHz, i.e. as fast as the driver goes), an
emulator and a driver talk over a fresh python-can virtual channel in this process.
The emulator stamps each reading as it sends it and encodes the reading's index in
Fx; a reader thread calling ``read()`` decodes the index of what it got and
measures send -> readable latency. Figures, not pass/fail.
"""

from __future__ import annotations

import threading
import time
import uuid

import numpy as np

import lag_hw
from drivers.can_ft.emulator import AtiNetCanEmulator
from lag_hw.errors import LagHwError

_STEP = 0.01  # N per index step encoded in Fx
_MODULUS = 2000  # indices repeat every 2000 readings (2 s at 1 kHz), far longer than any latency


def _run(rate_hz: float, seconds: float) -> dict:
    channel = f"lag-hw-bench-ft-{uuid.uuid4().hex[:10]}"
    sent_at: dict[int, float] = {}
    count = 0

    def source(t: float) -> np.ndarray:
        nonlocal count
        count += 1
        return np.array([(count % _MODULUS) * _STEP - 10.0, 0.0, 0.0, 0.0, 0.0, 0.0])

    def on_reading(index: int, t: float, wrench: np.ndarray) -> None:
        sent_at[index % _MODULUS] = t

    latencies: list[float] = []
    stop = threading.Event()
    emu = AtiNetCanEmulator(channel, wrench=source, on_reading=on_reading)
    sensor = lag_hw.make_device("ft", "ati_netcan", interface="virtual", channel=channel, rate_hz=rate_hz,
                                poll_timeout=0.05)

    def reader() -> None:
        while not stop.is_set():
            try:
                s = sensor.read(timeout=0.5)
            except LagHwError:
                continue
            t_read = time.monotonic()
            t_sent = sent_at.get(int(round((s.force[0] + 10.0) / _STEP)) % _MODULUS)
            if t_sent is not None:
                latencies.append(t_read - t_sent)

    try:
        sensor.connect()
        thread = threading.Thread(target=reader, name="bench-ft-reader", daemon=True)
        thread.start()
        time.sleep(0.2)  # warm-up
        n0, t0 = sensor.stats.samples, time.monotonic()
        latencies.clear()
        time.sleep(seconds)
        n1, t1 = sensor.stats.samples, time.monotonic()
        stop.set()
        thread.join()
        st = sensor.stats
    finally:
        stop.set()
        sensor.close()
        emu.close()
    lat_us = np.asarray(latencies) * 1e6
    return {
        "requested_hz": rate_hz,
        "samples_per_s": round((n1 - n0) / (t1 - t0), 1),
        "latency_us": {"p50": round(float(np.percentile(lat_us, 50)), 1) if lat_us.size else None,
                       "p99": round(float(np.percentile(lat_us, 99)), 1) if lat_us.size else None,
                       "reads": int(lat_us.size)},
        "retries": st.retries, "missed_polls": st.missed_polls, "dropped_frames": st.dropped.total,
    }


def bench_ft(args) -> dict:
    seconds = getattr(args, "seconds", None) or 3.0
    return {
        "bus": "python-can virtual (in-process), emulator and driver threads sharing one Python process",
        "seconds_per_rate": seconds,
        "at_1khz": _run(1000.0, seconds),
        "max_rate": _run(20_000.0, seconds),
    }
