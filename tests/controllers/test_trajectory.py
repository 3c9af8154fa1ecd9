"""Trajectory buffer: interpolation, dropped and rejected waypoints (faults 4 and 5)."""

from __future__ import annotations

import numpy as np
import pytest

from controllers.trajectory import TrajectoryBuffer, validate_target
from lag_hw.errors import InvalidCommandError
from lag_hw.geometry import make_transform, rotation_angle, so3_exp
from lag_hw.types import Pose


def _T(p, w=(0.0, 0.0, 0.0)):
    return make_transform(so3_exp(w), p)


def test_linear_position_and_slerp_orientation():
    buf = TrajectoryBuffer(_T([0, 0, 0]), t0=0.0)
    assert buf.push(1.0, _T([1.0, 0, 0], [0, 0, np.pi / 2]), now=0.0)
    T = buf.sample(0.25)
    np.testing.assert_allclose(T[:3, 3], [0.25, 0, 0], atol=1e-12)
    np.testing.assert_allclose(T[:3, :3], so3_exp([0, 0, np.pi / 8]), atol=1e-12)
    T = buf.sample(1.5)  # past the last waypoint: hold it
    np.testing.assert_allclose(T, _T([1.0, 0, 0], [0, 0, np.pi / 2]), atol=1e-12)


def test_waypoints_in_the_past_are_consumed_segment_by_segment():
    buf = TrajectoryBuffer(_T([0, 0, 0]), t0=0.0)
    for k in range(1, 5):
        buf.push(0.1 * k, _T([0.1 * k, 0, 0]), now=0.0)
    np.testing.assert_allclose(buf.sample(0.25)[:3, 3], [0.25, 0, 0], atol=1e-12)
    assert buf.pending == 2 and buf.stats.consumed == 2


def test_new_segment_starts_at_the_current_target_not_a_stale_anchor():
    buf = TrajectoryBuffer(_T([0, 0, 0]), t0=0.0)
    buf.sample(5.0)  # long hold
    buf.push(5.1, _T([0.1, 0, 0]), now=5.0)
    np.testing.assert_allclose(buf.sample(5.0)[:3, 3], [0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(buf.sample(5.05)[:3, 3], [0.05, 0, 0], atol=1e-12)


def test_out_of_order_and_past_waypoints_dropped_and_counted():
    buf = TrajectoryBuffer(_T([0, 0, 0]), t0=0.0)
    assert buf.push(0.2, _T([0.2, 0, 0]), now=0.0)
    assert not buf.push(0.1, _T([9, 9, 9]), now=0.0)  # older than the newest accepted
    assert not buf.push(0.2, _T([9, 9, 9]), now=0.0)  # same stamp
    assert buf.push(0.3, _T([0.3, 0, 0]), now=0.05)
    assert not buf.push(0.25, _T([9, 9, 9]), now=0.05) and buf.stats.dropped_out_of_order == 3
    assert not buf.push(0.04, _T([9, 9, 9]), now=0.05) and buf.stats.dropped_past == 1  # before now
    buf2 = TrajectoryBuffer(_T([0, 0, 0]), t0=0.0)
    assert not buf2.push(0.5, _T([9, 9, 9]), now=1.0)
    assert buf2.stats.dropped_past == 1 and buf2.pending == 0
    assert buf.stats.accepted == 2
    np.testing.assert_allclose(buf.sample(0.2)[:3, 3], [0.2, 0, 0], atol=1e-12)


BAD = {
    "nan": lambda: (lambda T: (T.__setitem__((0, 3), np.nan), T)[1])(np.eye(4)),
    "inf": lambda: (lambda T: (T.__setitem__((1, 1), np.inf), T)[1])(np.eye(4)),
    "shape": lambda: np.eye(3),
    "flat": lambda: np.zeros(16),
    "scaled": lambda: make_transform(1.1 * np.eye(3), [0, 0, 0]),
    "reflection": lambda: make_transform(np.diag([1.0, 1.0, -1.0]), [0, 0, 0]),
    "bottom_row": lambda: (lambda T: (T.__setitem__((3, 0), 1.0), T)[1])(np.eye(4)),
    "text": lambda: "not a pose",
}


@pytest.mark.parametrize("kind", sorted(BAD))
def test_invalid_targets_rejected_counted_previous_kept(kind):
    buf = TrajectoryBuffer(_T([0.3, 0, 0.5]), t0=0.0)
    buf.push(0.1, _T([0.4, 0, 0.5]), now=0.0)
    with pytest.raises(InvalidCommandError):
        buf.push(0.2, BAD[kind](), now=0.0)
    assert buf.stats.rejected_invalid == 1 and buf.pending == 1
    np.testing.assert_allclose(buf.sample(1.0), _T([0.4, 0, 0.5]), atol=1e-12)


def test_nonfinite_time_rejected_and_pose_objects_accepted():
    buf = TrajectoryBuffer(Pose.identity(), t0=0.0)
    with pytest.raises(InvalidCommandError, match="finite"):
        buf.push(float("nan"), np.eye(4), now=0.0)
    assert buf.push(0.1, Pose(np.array([0.1, 0, 0]), np.eye(3)), now=0.0)
    assert rotation_angle(buf.sample(0.1)[:3, :3]) < 1e-12
    np.testing.assert_allclose(validate_target(Pose.identity()), np.eye(4))
