import numpy as np
import pytest

from lag_hw.geometry import compose, invert, is_rotation
from policies.actions import (
    ACTION_RATE_HZ,
    Waypoints,
    absolute_to_relative,
    actions_to_relative_poses,
    relative_to_absolute,
    step_times,
)
from tests.policies.conftest import random_transform


def _chunk(rng, H=50):
    T_rel = np.stack([random_transform(rng, 0.1) for _ in range(H)])
    from policies.actions import relative_poses_to_actions

    return relative_poses_to_actions(T_rel, rng.uniform(0, 1, H)), T_rel


def test_relative_absolute_round_trip(rng):
    a, T_rel = _chunk(rng)
    T_bq = random_transform(rng)
    T_abs, g = relative_to_absolute(a, T_bq)
    assert np.allclose(T_abs, compose(T_bq, T_rel))
    assert np.allclose(absolute_to_relative(T_abs, g, T_bq), a)


def test_batch_of_chunks(rng):
    a = np.stack([_chunk(rng, 5)[0] for _ in range(3)])
    T_bq = np.stack([random_transform(rng) for _ in range(3)])
    T_abs, g = relative_to_absolute(a, T_bq)
    assert T_abs.shape == (3, 5, 4, 4) and g.shape == (3, 5)
    assert np.allclose(T_abs[1], relative_to_absolute(a[1], T_bq[1])[0])


def test_non_orthonormal_r6d_is_projected_to_a_rotation(rng):
    a = rng.normal(0, 1, (4, 10))
    T = actions_to_relative_poses(a)
    assert all(is_rotation(R) for R in T[:, :3, :3])
    assert np.allclose(T[:, :3, 0], a[:, 3:6] / np.linalg.norm(a[:, 3:6], axis=1, keepdims=True))


def test_identity_action_is_the_query_pose(rng):
    T_bq = random_transform(rng)
    a = np.array([[0, 0, 0, 1, 0, 0, 0, 1, 0, 0.5]])
    T_abs, g = relative_to_absolute(a, T_bq)
    assert np.allclose(T_abs[0], T_bq) and g[0] == 0.5


def test_step_times_cover_the_future_at_50hz():
    t = step_times(10.0, 50)
    assert ACTION_RATE_HZ == 50.0
    assert np.isclose(t[0], 10.02) and np.isclose(t[-1], 11.0) and np.allclose(np.diff(t), 0.02)


def test_waypoints_from_actions_and_validation(rng):
    a, _ = _chunk(rng, 10)
    T_bq = random_transform(rng)
    wp = Waypoints.from_actions(a, T_bq, 3.0)
    assert len(wp) == 10 and np.isclose(wp.t[0], 3.02)
    assert np.allclose(absolute_to_relative(wp.T_base_tcp, wp.gripper, T_bq), a)
    with pytest.raises(ValueError):
        wp.t[0] = 0.0
    with pytest.raises(ValueError, match="increasing"):
        Waypoints(np.array([0.0, 0.0]), np.stack([np.eye(4)] * 2), np.zeros(2))
    with pytest.raises(ValueError, match="NaN"):
        Waypoints(np.array([0.0]), np.full((1, 4, 4), np.nan), np.zeros(1))
    with pytest.raises(ValueError, match="shape"):
        relative_to_absolute(np.zeros((5, 9)), np.eye(4))
    assert np.allclose(invert(invert(T_bq)), T_bq)
