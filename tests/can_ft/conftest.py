"""Fixtures for the CAN F/T tests: unique virtual channels, emulator and sensor factories, leak checks."""

from __future__ import annotations

import threading
import time
import uuid

import pytest
from can.interfaces import virtual

import lag_hw
from drivers.can_ft.emulator import AtiNetCanEmulator
from tests.can_ft import bus_off


@pytest.fixture(autouse=True)
def no_leaked_channels_or_threads():
    """Every test must close its buses (python-can's virtual channel table) and stop its threads."""
    channels_before = set(virtual.channels)
    threads_before = set(threading.enumerate())
    yield
    bus_off.clear()
    deadline = time.monotonic() + 2.0
    while True:
        leaked = [t for t in threading.enumerate() if t not in threads_before and t.is_alive()]
        if not leaked or time.monotonic() > deadline:
            break
        time.sleep(0.01)
    assert not leaked, f"threads left running: {[t.name for t in leaked]}"
    left = set(virtual.channels) - channels_before
    assert not left, f"virtual CAN channels left open: {sorted(map(str, left))}"


@pytest.fixture
def channel() -> str:
    return f"can-ft-test-{uuid.uuid4().hex[:10]}"


@pytest.fixture
def make_emulator(channel):
    made: list[AtiNetCanEmulator] = []

    def make(**kwargs) -> AtiNetCanEmulator:
        kwargs.setdefault("base_id", 0x20)
        emu = AtiNetCanEmulator(kwargs.pop("channel", channel), **kwargs)
        made.append(emu)
        return emu

    yield make
    for emu in made:
        emu.close()


@pytest.fixture
def make_sensor(channel):
    made = []

    def make(**options):
        options.setdefault("interface", "virtual")
        options.setdefault("channel", channel)
        dev = lag_hw.make_device("ft", "ati_netcan", **options)
        made.append(dev)
        return dev

    yield make
    for dev in made:
        dev.close()

