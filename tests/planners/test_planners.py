"""Planner names, determinism, and the waypoint stream the controller's trajectory buffer receives."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from controllers.trajectory import TrajectoryBuffer
from lag_hw.clock import VirtualClock
from lag_hw.errors import ConfigurationError
from policies.planners import PLANNER_NAMES, Observations, TrajectorySink, build_planner, execution_horizon
from tests.planners.conftest import make_rig, planner_config
from tests.planners.fakes import ScriptedArm, tcp_pose


@pytest.mark.parametrize("name", PLANNER_NAMES)
def test_each_planner_runs_and_delivers_valid_waypoints(bundle, name):
    rig = make_rig(bundle, name)
    rig.run(1.2)
    summary = rig.planner.summary()
    assert all(s.get("errors", 0) == 0 for s in summary.values()), summary
    assert rig.sink.chunks, summary
    for c in rig.sink.chunks:
        assert np.all(np.isfinite(c.T_base_tcp)) and np.all(np.diff(c.t) > 0)
        # actions are small relative motions of the TCP: targets stay near the arm
        assert np.all(np.linalg.norm(c.T_base_tcp[:, :3, 3] - tcp_pose(c.t[0])[:3, 3], axis=-1) < 2.0)


def test_unknown_planner_name_lists_the_valid_ones(bundle):
    rig = make_rig(bundle, "force_only")
    with pytest.raises(ConfigurationError, match="unknown planner 'lagg'; valid choices: force_only, lag, "):
        build_planner("lagg", planner_config(), bundle, Observations(rig.arm, rig.ft, rig.camera), rig.sink)
    with pytest.raises(ValidationError, match="valid choices: lag, sync, vision_only"):
        planner_config(name="fusion")
    with pytest.raises(ConfigurationError, match="unknown planner"):
        execution_horizon(planner_config(), "nope")


def test_missing_devices_are_named(bundle):
    arm = ScriptedArm(VirtualClock())
    arm.connect()
    with pytest.raises(ConfigurationError, match="planner 'lag' needs an F/T sensor and a camera"):
        build_planner("lag", planner_config(), bundle, Observations(arm), lambda wp: None)


def test_vision_plan_too_short_for_the_rates_is_refused(bundle):
    rig = make_rig(bundle, "force_only")
    slow = planner_config(vision_hz=0.5, vision_latency=0.4)  # plans up to 2.6 s old vs a 2 s vision horizon
    with pytest.raises(ConfigurationError, match="would leave the vision horizon"):
        build_planner("lag", slow, bundle, Observations(rig.arm, rig.ft, rig.camera), rig.sink)


def _waypoint_stream(bundle, name: str, seed: int, t_end: float = 1.0) -> np.ndarray:
    rig = make_rig(bundle, name, config=planner_config(seed=seed))
    rig.run(t_end)
    return np.stack([c.T_base_tcp for c in rig.sink.chunks])


@pytest.mark.parametrize("name", ["lag", "sync", "vision_only"])
def test_same_seed_same_waypoints_different_seed_different(bundle, name):
    a, b = _waypoint_stream(bundle, name, 7), _waypoint_stream(bundle, name, 7)
    c = _waypoint_stream(bundle, name, 8)
    assert np.array_equal(a, b)
    assert a.shape == c.shape and np.max(np.abs(a - c)) > 1e-4


def test_controller_buffer_receives_strictly_increasing_future_waypoints(bundle):
    cfg = planner_config()
    pushes: list[tuple[float, float]] = []
    holder: dict = {}

    def push(t, T, now):
        pushes.append((t, now))
        return holder["buffer"].push(t, T, now)

    clock = VirtualClock()
    holder["buffer"] = buf = TrajectoryBuffer(tcp_pose(0.0), t0=0.0)
    sink = TrajectorySink(push, clock, execution_horizon(cfg))
    rig = make_rig(bundle, config=cfg, sink=sink, clock=clock)
    rig.run(3.0)

    t = np.array([p[0] for p in pushes])
    now = np.array([p[1] for p in pushes])
    assert len(t) > 100
    assert np.all(np.diff(t) > 0) and np.all(t >= now)
    assert np.all(t <= now + execution_horizon(cfg) + 1e-9)
    assert buf.stats.accepted == len(t) == sink.stats.pushed
    assert buf.stats.dropped_out_of_order == buf.stats.dropped_past == buf.stats.rejected_invalid == 0
    # consecutive 50 Hz steps: the stream has no gap longer than one step once the first plan arrives
    assert np.max(np.diff(t)) <= 0.02 + 1e-9
    # each chunk contributes only up to one force period + margin ahead; the rest is counted, not pushed
    assert sink.stats.beyond_horizon > 0 and sink.stats.past > 0 and sink.stats.overlap > 0
    # the buffer's target follows the waypoints (interpolated between them)
    T_mid = buf.sample(2.0)
    assert np.all(np.isfinite(T_mid))
