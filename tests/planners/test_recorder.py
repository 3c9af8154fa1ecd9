"""The F/T window (resampling, TCP frame), the pose look-up at frame time, the ring, the sink's bookkeeping."""

from __future__ import annotations

import numpy as np
import pytest

from lag_hw.clock import VirtualClock
from lag_hw.errors import ConfigurationError, StaleDataError
from lag_hw.executors import VirtualTimeExecutor
from lag_hw.geometry import make_transform, so3_exp, transform_wrench
from policies.actions import Waypoints
from policies.planners import FrameTransform, ObservationRecorder, Observations, TrajectorySink
from policies.planners.history import TimedRing
from tests.planners.conftest import planner_config
from tests.planners.fakes import ScriptedArm, ScriptedFT, sensor_wrench, tcp_pose


def _recording(t_end: float, ft_stop_at: float = np.inf, **cfg):
    clock = VirtualClock()
    arm, ft = ScriptedArm(clock), ScriptedFT(clock, ft_stop_at)
    arm.connect(), ft.connect()
    rec = ObservationRecorder(Observations(arm, ft), planner_config(**cfg))
    VirtualTimeExecutor([ft.source(), rec], clock).run_until(t_end)
    return rec


def test_ft_window_is_1s_at_100hz_in_the_tcp_frame():
    T_tcp_sensor = make_transform(so3_exp([0.3, -0.2, 0.9]), [0.01, -0.02, -0.115])
    rec = _recording(2.5, T_tcp_sensor=FrameTransform.from_matrix(T_tcp_sensor))
    w = rec.ft_window(2.5)
    assert w.shape == (100, 6)
    t_grid = 2.5 - (99 - np.arange(100)) / 100.0
    expected = transform_wrench(T_tcp_sensor, np.stack([sensor_wrench(t) for t in t_grid]))
    assert np.allclose(w, expected, atol=1e-9)
    assert rec.stats.ft_recorded == 2501 and rec.stats.ft_missed == 0


def test_ft_window_before_a_full_second_holds_the_oldest_sample():
    rec = _recording(0.3)
    w = rec.ft_window(0.3)
    T = planner_config().T_tcp_sensor.matrix()
    assert np.allclose(w[:70], transform_wrench(T, sensor_wrench(0.0)))
    assert np.allclose(w[-1], transform_wrench(T, sensor_wrench(0.3)))


def test_ft_window_refuses_a_stale_stream_and_counts_gaps():
    rec = _recording(1.0, ft_stop_at=0.5, ft_max_age=0.01)
    with pytest.raises(StaleDataError, match="ms old") as e:
        rec.ft_window(1.0)
    assert e.value.age == pytest.approx(0.501) and e.value.max_age == 0.01
    rec.ft_window(0.505)  # within max age
    with pytest.raises(StaleDataError, match="no F/T sample"):
        ObservationRecorder(Observations(ScriptedArm(VirtualClock())), planner_config()).ft_window(0.0)


def test_pose_at_interpolates_recorded_poses_and_refuses_outside_the_span():
    rec = _recording(3.0, pose_history_s=1.0)
    T = rec.pose_at(2.5004)
    assert np.allclose(T, tcp_pose(2.5004), atol=1e-9)  # lerp/slerp of a constant-velocity motion
    with pytest.raises(StaleDataError, match="no recorded TCP pose"):
        rec.pose_at(1.5)  # older than the 1 s kept
    with pytest.raises(StaleDataError):
        rec.pose_at(3.1)


def test_timed_ring_wraps_refuses_old_samples_and_resamples():
    ring = TimedRing(5, (2,))
    for i in range(8):
        assert ring.append(float(i), [i, -i])
    assert not ring.append(7.0, [0, 0]) and ring.refused == 1
    assert len(ring) == 5 and ring.oldest == 3.0 and ring.newest == 7.0
    assert np.allclose(ring.resample([2.0, 3.5, 6.25, 9.0]), [[3, -3], [3.5, -3.5], [6.25, -6.25], [7, -7]])
    with pytest.raises(ConfigurationError):
        TimedRing(1, (1,))


def test_trajectory_sink_pushes_one_horizon_of_new_future_steps():
    clock = VirtualClock(1.0)
    pushed = []
    sink = TrajectorySink(lambda t, T, now: pushed.append((t, now)) or True, clock, horizon_s=0.1)
    T = np.broadcast_to(np.eye(4), (50, 4, 4))
    sink(Waypoints(0.96 + (np.arange(50) + 1) / 50, T, np.zeros(50)))  # steps 0.98 ... 1.96
    assert [round(t, 6) for t, _ in pushed] == [1.0, 1.02, 1.04, 1.06, 1.08, 1.1]
    assert sink.stats.past == 1 and sink.stats.beyond_horizon == 43
    clock.advance_to(1.04)
    sink(Waypoints(1.0 + (np.arange(50) + 1) / 50, T, np.zeros(50)))  # steps 1.02 ... 2.0
    assert [round(t, 6) for t, _ in pushed[6:]] == [1.12, 1.14]
    assert sink.stats.overlap == 4 and sink.stats.past == 1 + 1
    with pytest.raises(ConfigurationError):
        TrajectorySink(lambda *a: True, clock, 0.0)
