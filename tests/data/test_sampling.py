"""Resampling helpers: previous/nearest lookups, F/T windows, relative action chunks from recorded streams."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from lag_hw.geometry import make_transform, rotation_angle, so3_exp, transform_wrench
from policies.actions import actions_to_relative_poses, relative_to_absolute
from policies.data import ArmStream, Dataset, DatasetError, action_chunk, ft_window, sample_indices, stream_at
from tests.data import synthetic


@pytest.fixture(scope="module")
def episode(recorded: Path):
    return Dataset(recorded).episode(1)


def test_lookups_match_brute_force() -> None:
    rng = np.random.default_rng(0)
    ts = np.sort(rng.choice(np.arange(0.0, 5.0, 0.01), size=200))  # sorted, with repeats possible
    ts = np.concatenate([ts, ts[50:55]])
    ts.sort()
    queries = rng.uniform(-1.0, 6.0, size=500)
    prev = sample_indices(ts, queries, "previous", tol_s=0.0)
    near = sample_indices(ts, queries, "nearest")
    for q, ip, iN in zip(queries, prev, near):
        before = np.flatnonzero(ts <= q)
        assert ip == (before[-1] if before.size else 0)
        assert abs(ts[iN] - q) == pytest.approx(np.min(np.abs(ts - q)))


def test_previous_lookup_absorbs_float_rounding() -> None:
    ts = np.arange(200) * 1e-3
    assert 0.1 + 0.02 != 0.12 and sample_indices(ts, 0.1 + 0.02) == 120
    assert sample_indices(ts, 0.12 - 1e-12) == 120
    assert sample_indices(ts, 0.1205) == 120 and sample_indices(ts, 0.1205, "nearest") == 120


def test_lookup_errors() -> None:
    with pytest.raises(DatasetError, match="valid choices: previous, nearest"):
        sample_indices([0.0, 1.0], 0.5, "linear")  # type: ignore[arg-type]
    with pytest.raises(DatasetError, match="empty stream"):
        sample_indices([], 0.5)


def test_stream_at_picks_rows(episode) -> None:
    arm = stream_at(episode.arm, [0.0005, 0.0101, 99.0])
    assert isinstance(arm, ArmStream) and len(arm) == 3
    np.testing.assert_array_equal(arm.t, episode.arm.t[[0, 10, -1]])
    np.testing.assert_array_equal(arm.q, episode.arm.q[[0, 10, -1]])
    ft = stream_at(episode.ft, [0.0102], mode="nearest")
    assert ft.frame == "ft_sensor" and ft.t[0] == pytest.approx(0.0102)


def test_ft_window_shape_times_and_invalid_samples(episode) -> None:
    t_end = 1.0002  # tick 1000's F/T sample
    w = ft_window(episode.ft, t_end)
    assert w.shape == (100, 6)
    ticks = [int(k) for k in 1000 - 10 * np.arange(99, -1, -1)]  # 100 Hz back from tick 1000
    valid_ticks = [k if synthetic.wrench(1, k).valid else k - 1 for k in ticks]  # tick 490 is an invalid reading
    assert valid_ticks != ticks
    np.testing.assert_array_equal(w, [synthetic.wrench(1, k).wrench for k in valid_ticks])
    bad = next(k for k in range(1000) if not synthetic.wrench(1, k).valid)  # an invalid reading is never used
    w_bad = ft_window(episode.ft, bad * 1e-3 + 2e-4, duration_s=0.01)
    np.testing.assert_array_equal(w_bad[-1], synthetic.wrench(1, bad - 1).wrench)
    raw = ft_window(episode.ft, bad * 1e-3 + 2e-4, duration_s=0.01, valid_only=False)
    np.testing.assert_array_equal(raw[-1], synthetic.wrench(1, bad).wrench)


def test_ft_window_pads_at_the_start_batches_and_changes_frame(episode) -> None:
    w = ft_window(episode.ft, 0.3002)
    np.testing.assert_array_equal(w[:70], np.broadcast_to(synthetic.wrench(1, 0).wrench, (70, 6)))
    ends = np.array([0.3002, 0.8, 1.2])
    batch = ft_window(episode.ft, ends)
    assert batch.shape == (3, 100, 6)
    for b, t in enumerate(ends):
        np.testing.assert_array_equal(batch[b], ft_window(episode.ft, t))
    T_tcp_ft = make_transform(so3_exp([0.3, -0.2, 1.0]), [0.0, 0.01, 0.1])
    np.testing.assert_allclose(ft_window(episode.ft, 0.8, T_out_ft=T_tcp_ft),
                               transform_wrench(T_tcp_ft, ft_window(episode.ft, 0.8)), atol=1e-12)


def test_action_chunk_from_targets_recovers_the_commanded_poses(episode) -> None:
    tq = 0.5003
    a = action_chunk(episode, tq)
    assert a.shape == (50, 10)
    T_base_query = synthetic.tcp(1, 500).matrix()  # arm sample at or before 0.5003 s
    T, g = relative_to_absolute(a, T_base_query)
    for i in range(50):
        t_step = tq + (i + 1) / 50.0
        k_target = int(np.floor((t_step - 5e-4) / 0.02 + 1e-9))  # the target in force at t_step
        t_k, T_k, g_k = synthetic.target(1, min(k_target, len(episode.target) - 1))
        assert t_k <= t_step + 1e-9
        np.testing.assert_allclose(T[i], T_k, atol=1e-12)
        assert g[i] == g_k


def test_action_chunk_from_the_measured_tcp(episode) -> None:
    a = action_chunk(episode, 0.2, horizon=10, source="arm")
    rel = actions_to_relative_poses(a)
    # synthetic TCP: yaw 1e-3 rad per ms, x +0.1 mm per ms: step i is 20 (i + 1) ms ahead
    for i in range(10):
        assert rotation_angle(rel[i, :3, :3]) == pytest.approx(0.02 * (i + 1), abs=1e-9)
        assert np.linalg.norm(rel[i, :3, 3]) == pytest.approx(2e-3 * (i + 1), abs=1e-9)
    assert np.isnan(a[0, 9]) == (synthetic.arm_state(1, 220).gripper is None)


def test_action_chunk_holds_the_last_target_and_batches(episode) -> None:
    end = episode.target.t[-1]
    a = action_chunk(episode, end - 0.1)
    np.testing.assert_array_equal(a[5:], np.broadcast_to(a[5], (45, 10)))  # past the end: last target held
    tq = np.array([0.1, 0.7, end - 0.1])
    batch = action_chunk(episode, tq, horizon=20)
    assert batch.shape == (3, 20, 10)
    for b, t in enumerate(tq):
        np.testing.assert_array_equal(batch[b], action_chunk(episode, t, horizon=20))
    with pytest.raises(DatasetError, match="valid choices: target, arm"):
        action_chunk(episode, 0.1, source="vision")  # type: ignore[arg-type]
