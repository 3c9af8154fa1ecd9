"""Back-project an RGB-D frame to a point cloud (numpy only; one implementation for every camera and layer)."""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import NDArray

from lag_hw.errors import ConfigurationError
from lag_hw.geometry import transform_points
from lag_hw.types import RGBDFrame

PointFrame = Literal["camera", "base"]


def _pixels(rgbd: RGBDFrame, stride: int) -> tuple[NDArray, NDArray, NDArray]:
    if stride < 1:
        raise ConfigurationError(f"stride must be >= 1, got {stride}")
    v, u = np.mgrid[0:rgbd.intrinsics.height:stride, 0:rgbd.intrinsics.width:stride]
    z = rgbd.depth[v, u].astype(np.float64)
    keep = np.isfinite(z) & (z > 0)
    return u[keep], v[keep], z[keep]


def _to_points(rgbd: RGBDFrame, u: NDArray, v: NDArray, z: NDArray, frame: PointFrame) -> NDArray[np.float64]:
    k = rgbd.intrinsics
    P = np.stack([(u - k.cx) / k.fx * z, (v - k.cy) / k.fy * z, z], axis=-1)
    if frame == "camera":
        return P
    if frame == "base":
        return transform_points(rgbd.T_base_camera, P)
    raise ConfigurationError.unknown_name("point frame", str(frame), ("camera", "base"))


def depth_to_points(rgbd: RGBDFrame, frame: PointFrame = "camera", stride: int = 1) -> NDArray[np.float64]:
    """Points (N, 3) in m of every pixel with a finite depth > 0 (every ``stride``-th row and column).

    Pinhole model with pixel (u, v) = (column, row) index, centre of pixel at the
    integer index: X = (u - cx) / fx Z, Y = (v - cy) / fy Z. ``frame="camera"``:
    optical camera frame (x right, y down, z forward); ``"base"``: robot base
    frame through ``rgbd.T_base_camera``.
    """
    u, v, z = _pixels(rgbd, stride)
    return _to_points(rgbd, u, v, z, frame)


def colored_points(rgbd: RGBDFrame, frame: PointFrame = "camera",
                   stride: int = 1) -> tuple[NDArray[np.float64], NDArray[np.uint8]]:
    """Like :func:`depth_to_points`, plus the colour (N, 3) uint8 of each point."""
    u, v, z = _pixels(rgbd, stride)
    return _to_points(rgbd, u, v, z, frame), rgbd.rgb[v, u]
