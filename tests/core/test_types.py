"""Typed samples validate shapes and values and are immutable."""

from __future__ import annotations

import numpy as np
import pytest

from lag_hw import CameraIntrinsics, JointState, Pose, RGBDFrame, WrenchSample
from lag_hw.geometry import so3_exp


def test_wrench_sample_shapes_and_immutability():
    w = WrenchSample(t=1.0, force=[1, 2, 3], torque=[4, 5, 6], frame="ft")
    assert w.force.dtype == np.float64 and w.wrench.shape == (6,)
    with pytest.raises(ValueError):
        w.force[0] = 3.0
    with pytest.raises(ValueError, match=r"force must have shape \(3\)"):
        WrenchSample(t=0.0, force=[1, 2], torque=[0, 0, 0], frame="ft")
    with pytest.raises(ValueError, match="NaN"):
        WrenchSample(t=0.0, force=[np.nan, 0, 0], torque=[0, 0, 0], frame="ft")


def test_joint_state_consistent_lengths():
    JointState(np.zeros(7), np.zeros(7), np.zeros(7))
    with pytest.raises(ValueError, match=r"dq must have shape \(7\)"):
        JointState(np.zeros(7), np.zeros(6), np.zeros(7))


def test_pose_validates_rotation_and_round_trips():
    R = so3_exp([0.1, -0.2, 0.3])
    p = Pose([0.1, 0.2, 0.3], R)
    np.testing.assert_allclose(Pose.from_matrix(p.matrix()).rotation, R)
    with pytest.raises(ValueError, match="orthonormal"):
        Pose(np.zeros(3), 1.1 * np.eye(3))
    with pytest.raises(ValueError, match=r"\(4, 4\)"):
        Pose.from_matrix(np.eye(3))


def test_rgbd_frame_checks_against_intrinsics():
    K = CameraIntrinsics(fx=100, fy=100, cx=16, cy=12, width=32, height=24)
    f = RGBDFrame(t=0.0, rgb=np.zeros((24, 32, 3), np.uint8), depth=np.ones((24, 32), np.float32),
                  intrinsics=K, T_base_camera=np.eye(4))
    assert f.depth.dtype == np.float32
    with pytest.raises(ValueError, match="rgb must have shape"):
        RGBDFrame(t=0.0, rgb=np.zeros((24, 31, 3), np.uint8), depth=np.ones((24, 32), np.float32),
                  intrinsics=K, T_base_camera=np.eye(4))
    with pytest.raises(ValueError):
        CameraIntrinsics(fx=0, fy=100, cx=1, cy=1, width=2, height=2)
