"""Rates, latencies and the age of the vision plan, counted in virtual time."""

from __future__ import annotations

import numpy as np
import pytest

from tests.planners.conftest import make_rig, planner_config


def test_lag_outputs_at_configured_rates_and_latencies(bundle):
    cfg = planner_config(force_hz=25.0, force_latency=0.04, vision_hz=2.0, vision_latency=0.15)
    rig = make_rig(bundle, config=cfg)
    T = 3.0
    rig.run(T)
    vision, force = rig.records("vision"), rig.records("force")

    # Vision: ticks at k * 0.5 s, each delivered 0.15 s later; frames are read at the tick (20 Hz camera).
    v_ticks = np.arange(0.0, T + 1e-9, 0.5)
    assert [r.t_delivered for r in vision] == pytest.approx(list(v_ticks[v_ticks + 0.15 <= T] + 0.15))
    assert all(r.t_delivered - r.t_vision == pytest.approx(0.15) for r in vision)

    # Force: ticks every 40 ms; no vision before 0.15 s -> the first 4 ticks skip; latency 40 ms each.
    w = rig.planner.worker("force")
    n_ticks = int(np.floor(T / 0.04 + 1e-9)) + 1
    assert w.stats.ticks == n_ticks and w.stats.skipped_no_vision == 4
    t_q = np.array([r.t_query for r in force])
    assert np.allclose(np.diff(t_q), 0.04)
    assert t_q[0] == pytest.approx(0.16)
    assert all(r.t_delivered - r.t_query == pytest.approx(0.04) for r in force)
    assert len(force) == w.stats.delivered == w.stats.queries - 1  # the last query is still in flight at T
    # Every chunk: 50 steps, step i at t2 + (i + 1) / 50.
    for chunk, rec in zip(rig.sink.chunks, force):
        assert np.allclose(chunk.t, rec.t_query + (np.arange(50) + 1) / 50)
    assert rig.sink.arrivals == pytest.approx([r.t_delivered for r in force])


def test_busy_worker_skips_ticks_it_cannot_start(bundle):
    """A force latency longer than its period: the next query starts at the first tick after delivery."""
    rig = make_rig(bundle, "force_only", config=planner_config(force_only_hz=25.0, force_latency=0.1))
    rig.run(2.0)
    t_q = np.array([r.t_query for r in rig.records("force_only")])
    assert np.allclose(np.diff(t_q), 0.12)  # ceil(0.1 / 0.04) = 3 periods
    assert all(r.t_delivered - r.t_query == pytest.approx(0.1) for r in rig.records("force_only"))


def test_force_queries_use_the_stale_vision_plan_with_its_age(bundle):
    rig = make_rig(bundle)
    rig.run(3.0)
    vision = rig.records("vision")
    force = rig.records("force")
    assert force
    for r in force:
        visible = [v for v in vision if v.t_delivered <= r.t_query + 1e-12]
        assert visible, "a force query ran before any vision plan was delivered"
        t1 = visible[-1].t_vision
        assert r.t_vision == pytest.approx(t1)
        assert r.segment_start == round((r.t_query - t1) * 50)
    starts = {r.segment_start for r in force}
    # ages from 0.15 + frame age to 0.65 s: starts 8 .. 32 over a vision period
    assert min(starts) == 8 and max(starts) == 32


@pytest.mark.parametrize("name,worker,period,latency", [
    ("sync", "sync", 0.2, 0.15),
    ("vision_only", "vision_only", 0.5, 0.2),
    ("force_only", "force_only", 0.04, 0.04),
])
def test_baselines_run_at_their_rates(bundle, name, worker, period, latency):
    rig = make_rig(bundle, name)
    rig.run(2.0)
    recs = rig.records(worker)
    t_q = np.array([r.t_query for r in recs])
    assert len(recs) == int(np.floor((2.0 - latency) / period + 1e-9)) + 1
    assert np.allclose(np.diff(t_q), period) and t_q[0] == 0.0
    assert all(r.t_delivered - r.t_query == pytest.approx(latency) for r in recs)
    if name == "sync":
        assert all(r.segment_start == 0 and r.t_vision == r.t_query for r in recs)
        assert all(len(c) == 50 for c in rig.sink.chunks)
    if name == "vision_only":
        assert all(len(c) == 100 for c in rig.sink.chunks)
        assert all(np.isclose(c.t[0], r.t_vision + 0.02) for c, r in zip(rig.sink.chunks, recs))
