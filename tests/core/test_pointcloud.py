"""Back-projection of depth to points (lag_hw.pointcloud)."""

import numpy as np

from lag_hw.geometry import invert, make_transform, so3_exp, transform_points
from lag_hw.pointcloud import colored_points, depth_to_points
from lag_hw.types import CameraIntrinsics, RGBDFrame

K = CameraIntrinsics(fx=100.0, fy=100.0, cx=31.5, cy=23.5, width=64, height=48)


def test_back_projection_of_a_plane_skips_missing_depth():
    depth = np.full((48, 64), 2.0, dtype=np.float32)
    depth[0, 0] = 0.0  # no return
    depth[1, 1] = np.nan
    T = make_transform(so3_exp([0.3, 0.1, -0.2]), [0.1, 0.2, 1.0])
    f = RGBDFrame(t=0.0, rgb=np.zeros((48, 64, 3), np.uint8), depth=depth, intrinsics=K, T_base_camera=T)
    P = depth_to_points(f, frame="base")
    assert P.shape == (48 * 64 - 2, 3)
    P_cam = transform_points(invert(T), P)
    np.testing.assert_allclose(P_cam, depth_to_points(f, frame="camera"), atol=1e-12)
    assert np.allclose(P_cam[:, 2], 2.0)
    # pixel (u=63, v=47) lies at x = (63 - 31.5) * 2 / 100
    assert np.isclose(P_cam[:, 0].max(), 31.5 * 2 / 100) and np.isclose(P_cam[:, 1].min(), -23.5 * 2 / 100)
    P2, rgb = colored_points(f, frame="base", stride=2)
    assert len(P2) == len(rgb) and rgb.dtype == np.uint8
