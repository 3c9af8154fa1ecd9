"""Frozen camera (fault 10), stopped F/T stream (fault 6), planner exceptions (fault 12)."""

from __future__ import annotations

import numpy as np

from tests.planners.conftest import make_rig, planner_config


def test_frozen_camera_is_not_acted_on_beyond_its_max_age(bundle):
    cfg = planner_config(camera_max_age=0.15)
    rig = make_rig(bundle, config=cfg, camera_freeze_at=1.2)
    rig.run(4.0)
    vision = rig.records("vision")
    w = rig.planner.worker("vision")
    # The camera keeps publishing (the same frame, the same timestamp 1.15 s) after 1.2 s.
    assert rig.camera.published == 24
    # Vision ticks at 0, 0.5, 1.0 act; 1.5 ... 4.0 see a frame older than 0.15 s and do not.
    assert [r.t_vision for r in vision] == [0.0, 0.5, 1.0]
    assert w.stats.skipped_stale == 6 and w.stats.queries == 3
    # The force worker uses the last plan while it covers its horizon, then stops acting.
    force = rig.records("force")
    assert max(r.t_query - r.t_vision for r in force) <= 1.0 + 1e-9
    assert rig.planner.worker("force").stats.skipped_vision_too_old > 0
    assert max(r.t_query for r in force) <= 1.0 + 1.0 + 1e-9


def test_repeated_frame_within_max_age_is_not_reencoded(bundle):
    """Vision faster than the camera: a tick without a new frame does not re-encode the old one."""
    cfg = planner_config(vision_hz=50.0, vision_only_latency=0.0, camera_max_age=0.2)
    rig = make_rig(bundle, "vision_only", config=cfg)
    rig.run(0.5)
    w = rig.planner.worker("vision_only")
    frame_times = [r.t_vision for r in rig.records("vision_only")]
    assert len(frame_times) == len(set(frame_times)) == 11  # one query per camera frame at 20 Hz
    assert w.stats.skipped_repeated_frame == w.stats.ticks - 11


def test_stale_ft_makes_the_force_worker_skip(bundle):
    cfg = planner_config(ft_max_age=0.01)
    rig = make_rig(bundle, config=cfg, ft_stop_at=1.0)
    rig.run(2.5)
    force = rig.planner.worker("force")
    recs = rig.records("force")
    assert max(r.t_query for r in recs) <= 1.0 + 0.01
    # every tick after the stream stopped (plus the max age) is skipped and counted
    stale_ticks = sum(1 for k in range(int(2.5 / 0.04) + 1) if k * 0.04 > 0.999 + 0.01)
    assert force.stats.skipped_stale == stale_ticks
    assert rig.planner.recorder.stats.ft_recorded == 1000


def test_stale_ft_skips_the_baselines_too(bundle):
    for name in ("sync", "force_only"):
        rig = make_rig(bundle, name, ft_stop_at=0.5)
        rig.run(1.5)
        recs = rig.records(name)
        w = rig.planner.workers[0]
        assert recs and max(r.t_query for r in recs) <= 0.5 + 0.01
        assert w.stats.skipped_stale > 0


def test_an_exception_in_a_query_is_counted_and_the_planner_lives(bundle):
    rig = make_rig(bundle, "force_only")
    w = rig.planner.worker("force_only")
    real = w.composer.force_only
    calls = {"n": 0}

    def flaky(*a, **kw):
        calls["n"] += 1
        if calls["n"] == 3:
            raise RuntimeError("injected failure in the force policy")
        return real(*a, **kw)

    w.composer.force_only = flaky
    rig.run(0.5)
    assert w.stats.errors == 1 and "injected failure" in w.stats.last_error
    t_q = np.array([r.t_query for r in rig.records("force_only")])
    assert 0.08 not in np.round(t_q, 6) and len(t_q) == w.stats.queries - 1 - 1  # failed one + in flight
