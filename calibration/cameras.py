"""Camera calibration files: pinhole intrinsics and the camera's mounting pose.

A file (YAML, read with ``yaml.safe_load``) lists cameras::

    cameras:
      - name: wrist_camera
        width: 320
        height: 240
        fx: 171.4
        fy: 171.4
        cx: 159.5
        cy: 119.5
        parent: link7              # "base" for a camera fixed in the robot base frame
        T_parent_camera:           # (4, 4), optical convention: x right, y down, z forward
          - [1.0, 0.0, 0.0, 0.065]
          - ...

``T_parent_camera`` maps camera coordinates to the parent frame; the camera pose in
the base frame is ``T_base_parent @ T_parent_camera`` where ``T_base_parent`` comes
from the arm's kinematics (:meth:`CameraCalibration.T_base_camera`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml
from numpy.typing import ArrayLike, NDArray
from pydantic import BaseModel, Field, ValidationError, field_validator, model_validator

from lag_hw.config import read_yaml
from lag_hw.errors import ConfigurationError
from lag_hw.geometry import is_rotation
from lag_hw.registry import format_validation_error
from lag_hw.types import CameraIntrinsics

#: the parent frame name of cameras fixed in the robot base frame
BASE = "base"

Row = tuple[float, float, float, float]


class CameraCalibration(BaseModel):
    """One camera: image size (px), focal lengths and principal point (px), and its mounting pose."""

    model_config = {"extra": "forbid", "frozen": True}

    name: str = Field(min_length=1)
    width: int = Field(gt=0)
    height: int = Field(gt=0)
    fx: float = Field(gt=0, allow_inf_nan=False)
    fy: float = Field(gt=0, allow_inf_nan=False)
    cx: float = Field(allow_inf_nan=False)
    cy: float = Field(allow_inf_nan=False)
    parent: str = Field(BASE, min_length=1, description="'base' or the link/frame the camera is mounted on")
    T_parent_camera: tuple[Row, Row, Row, Row]

    @field_validator("T_parent_camera")
    @classmethod
    def _rigid(cls, v: tuple[Row, Row, Row, Row]) -> tuple[Row, Row, Row, Row]:
        T = np.asarray(v, dtype=np.float64)
        if not np.all(np.isfinite(T)):
            raise ValueError("contains NaN or Inf")
        if not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0], atol=1e-12):
            raise ValueError(f"bottom row must be [0, 0, 0, 1], got {T[3].tolist()}")
        if not is_rotation(T[:3, :3], atol=1e-6):
            raise ValueError("rotation block is not orthonormal with det +1 (tolerance 1e-6)")
        return v

    def intrinsics(self) -> CameraIntrinsics:
        """The lag-hw :class:`~lag_hw.types.CameraIntrinsics` of this camera."""
        return CameraIntrinsics(fx=self.fx, fy=self.fy, cx=self.cx, cy=self.cy, width=self.width, height=self.height)

    def T_base_camera(self, T_base_parent: ArrayLike | None = None) -> NDArray[np.float64]:
        """Camera pose (4, 4) in the base frame, given the parent's pose ``T_base_parent`` (4, 4).

        ``T_base_parent`` may be left out only for cameras whose parent is ``"base"``.
        """
        T_pc = np.asarray(self.T_parent_camera, dtype=np.float64)
        if T_base_parent is None:
            if self.parent != BASE:
                raise ConfigurationError(f"camera {self.name!r} is mounted on {self.parent!r}: pass T_base_parent, "
                                         f"the pose of {self.parent!r} in the base frame")
            return T_pc
        T_bp = np.asarray(T_base_parent, dtype=np.float64)
        if T_bp.shape != (4, 4) or not np.all(np.isfinite(T_bp)):
            raise ConfigurationError(f"T_base_parent must be a finite (4, 4) matrix, got shape {T_bp.shape}")
        return T_bp @ T_pc


class CameraCalibrationFile(BaseModel):
    """The whole file: a list of cameras with distinct names."""

    model_config = {"extra": "forbid", "frozen": True}

    source: str = ""
    cameras: tuple[CameraCalibration, ...] = Field(min_length=1)

    @model_validator(mode="after")
    def _unique_names(self) -> "CameraCalibrationFile":
        names = [c.name for c in self.cameras]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"camera names must be unique; repeated: {', '.join(dup)}")
        return self


def parse_camera_calibration(data: object, source: str = "camera calibration") -> dict[str, CameraCalibration]:
    """Validate an already-parsed mapping; ConfigurationError names the file and each field path."""
    if not isinstance(data, dict):
        raise ConfigurationError(f"{source}: top level must be a mapping with a 'cameras' list, "
                                 f"got {type(data).__name__}")
    try:
        f = CameraCalibrationFile.model_validate(data)
    except ValidationError as exc:
        raise ConfigurationError(f"{source}: " + format_validation_error("", exc)) from None
    return {c.name: c for c in f.cameras}


def load_camera_calibration(path: str | Path) -> dict[str, CameraCalibration]:
    """Read a camera calibration file -> {camera name: CameraCalibration}."""
    p = Path(path)
    data = read_yaml(p, "camera calibration file")
    return parse_camera_calibration(data, source=str(p))


def save_camera_calibration(cameras: list[CameraCalibration] | tuple[CameraCalibration, ...], path: str | Path,
                            source: str = "") -> Path:
    """Write cameras to ``path`` (YAML; floats round-trip exactly)."""
    f = CameraCalibrationFile(source=source, cameras=tuple(cameras))
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    body = yaml.safe_dump(f.model_dump(mode="json"), sort_keys=False, default_flow_style=None)
    p.write_text("# Camera calibration written by lag-hw (calibration/cameras.py).\n"
                 "# T_parent_camera: optical convention (x right, y down, z forward); parent 'base' = robot base.\n"
                 + body)
    return p
