import numpy as np
import pytest
from pydantic import ValidationError

from lag_hw.geometry import make_transform, so3_exp
from lag_hw.types import CameraIntrinsics, RGBDFrame
from policies.vision.pointcloud import (
    EmptyPointCloudError,
    PointCloudConfig,
    crop_workspace,
    frame_to_cloud,
    sample_fixed,
    voxel_downsample,
)

K = CameraIntrinsics(fx=100.0, fy=100.0, cx=31.5, cy=23.5, width=64, height=48)


def test_crop_voxel_and_fixed_size(rng):
    P = rng.uniform(-1, 1, (5000, 3))
    C = rng.uniform(0, 1, (5000, 3))
    Pc, Cc = crop_workspace(P, C, [-0.5, -0.5, -0.5], [0.5, 0.5, 0.5])
    assert np.all(np.abs(Pc) <= 0.5) and len(Pc) == np.sum(np.all(np.abs(P) <= 0.5, axis=1))
    Pv, _ = voxel_downsample(Pc, Cc, 0.25)
    assert len(np.unique(np.floor(Pv / 0.25), axis=0)) == len(Pv) <= 64
    for n in (10, 1000):
        Ps, Cs = sample_fixed(Pv, Cc[: len(Pv)], n, rng)
        assert Ps.shape == (n, 3) and Cs.shape == (n, 3)
    with pytest.raises(EmptyPointCloudError):
        sample_fixed(P[:0], C[:0], 10, rng)


def test_frame_to_cloud_is_in_the_tcp_frame(rng):
    depth = np.full((48, 64), 1.0, dtype=np.float32)
    rgb = np.full((48, 64, 3), 255, dtype=np.uint8)
    T_bc = make_transform(np.eye(3), [0.0, 0.0, 1.5])  # camera looking along base +z, plane at z = 2.5
    frame = RGBDFrame(t=1.0, rgb=rgb, depth=depth, intrinsics=K, T_base_camera=T_bc)
    T_btcp = make_transform(so3_exp([0, 0, 0.5]), [0.0, 0.0, 2.0])
    cfg = PointCloudConfig(workspace_lower=(-1, -1, 0), workspace_upper=(1, 1, 3), num_points=128, voxel_size=0.01)
    cloud = frame_to_cloud(frame, T_btcp, cfg, rng)
    assert cloud.shape == (128, 6) and cloud.dtype == np.float32
    assert np.allclose(cloud[:, 2], 0.5, atol=1e-6)  # 2.5 m plane seen from a TCP at z = 2.0
    assert np.allclose(cloud[:, 3:], 1.0)
    with pytest.raises(EmptyPointCloudError):
        frame_to_cloud(frame, T_btcp, PointCloudConfig(workspace_lower=(-1, -1, 0), workspace_upper=(1, 1, 2)), rng)


def test_config_validation_names_the_problem():
    with pytest.raises(ValidationError, match="workspace_upper"):
        PointCloudConfig(workspace_lower=(0, 0, 0), workspace_upper=(1, 1, 0))


def test_default_crop_keeps_objects_on_the_table_and_drops_the_table(rng):
    """A camera 0.75 m above the table (z = 0) looking down; a 5 cm high block in the middle of the view:
    the default pipeline keeps only the block's top."""
    depth = np.full((48, 64), 0.75, dtype=np.float32)
    depth[20:28, 28:36] = 0.70
    rgb = np.zeros((48, 64, 3), dtype=np.uint8)
    T_bc = make_transform(np.diag([1.0, -1.0, -1.0]), [0.5, 0.0, 0.75])
    frame = RGBDFrame(t=0.0, rgb=rgb, depth=depth, intrinsics=K, T_base_camera=T_bc)
    cloud = frame_to_cloud(frame, np.eye(4), PointCloudConfig(), rng)
    assert cloud.shape == (PointCloudConfig().num_points, 6)
    assert np.allclose(cloud[:, 2], 0.05, atol=1e-5)
    assert np.all(np.abs(cloud[:, 0] - 0.5) < 0.03) and np.all(np.abs(cloud[:, 1]) < 0.03)
