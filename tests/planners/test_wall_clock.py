"""The same planner components under the wall-clock executor (threads, real compute as latency).

Nothing here depends on how fast the machine is: the checks count errors and order, and
need only one delivery in a generous window.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from lag_hw.executors import WallClockExecutor
from policies.planners import CollectingSink, Observations, build_planner
from tests.planners.conftest import planner_config
from tests.planners.fakes import ScriptedArm, ScriptedCamera, ScriptedFT


class _SinceStart:
    """Monotonic seconds since construction (keeps the scripted motion near its start)."""

    def __init__(self) -> None:
        self._t0 = time.monotonic()

    def now(self) -> float:
        return time.monotonic() - self._t0


@pytest.mark.parametrize("name", ["lag", "force_only"])
def test_planner_runs_under_the_wall_clock_executor(bundle, name):
    clock = _SinceStart()
    arm, ft, cam = ScriptedArm(clock), ScriptedFT(clock), ScriptedCamera(clock)
    for d in (arm, ft, cam):
        d.connect()
    sink = CollectingSink(clock)
    # A loose F/T max age: on a loaded 2-core machine the 1 kHz threads may be late.
    planner = build_planner(name, planner_config(ft_max_age=0.2, camera_max_age=0.3), bundle,
                            Observations(arm, ft, cam), sink)
    ex = WallClockExecutor([ft.source(), cam.source(), *planner.components], clock)
    ex.start()
    deadline = clock.now() + 20.0
    try:
        while not sink.chunks and clock.now() < deadline and not ex.errors:
            time.sleep(0.05)
        time.sleep(0.3)
    finally:
        ex.stop()  # re-raises a component's exception
    summary = planner.summary()
    assert sink.chunks, summary
    assert all(s.get("errors", 0) == 0 for s in summary.values()), summary
    # each chunk starts after its query time and after the previous chunk's query
    starts = np.array([c.t[0] for c in sink.chunks])
    assert np.all(np.diff(starts) > 0)
    assert all(a >= c.t[0] - 0.02 for a, c in zip(sink.arrivals, sink.chunks))
