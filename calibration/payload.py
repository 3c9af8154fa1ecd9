"""Static payload identification and gravity compensation of F/T readings.

Model (DESIGN.md): for a static pose with gravity ``g_s`` (3,) m/s^2 expressed in
the sensor frame, the sensor reads the wrench the payload applies to it plus a bias:

    F   = m g_s + F0
    tau = (m c) x g_s + T0 = -[g_s]x (m c) + T0

Both are linear in x = [m, m c (3), F0 (3), T0 (3)] (10 unknowns). N >= 6 well
spread orientations are stacked and solved by least squares; the fit reports its
residuals and the condition number of the regressor, and refuses pose sets that
cannot identify every unknown.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml
from numpy.typing import ArrayLike, NDArray
from pydantic import BaseModel, Field, field_validator

from lag_hw.config import read_yaml
from lag_hw.errors import ConfigurationError
from lag_hw.geometry import skew
from lag_hw.types import WrenchSample

STANDARD_GRAVITY = 9.80665
#: regressor condition numbers above this mean the pose set does not excite every unknown
MAX_CONDITION = 1e3


class PayloadCalibration(BaseModel):
    """An identified payload: mass (kg), centre of mass (m, sensor frame), force bias (N), torque bias (N m)."""

    model_config = {"extra": "forbid", "frozen": True}

    frame: str = "ft_sensor"
    mass: float = Field(ge=0.0)
    com: tuple[float, float, float]
    force_bias: tuple[float, float, float]
    torque_bias: tuple[float, float, float]
    gravity: tuple[float, float, float] = (0.0, 0.0, -STANDARD_GRAVITY)
    n_poses: int = 0
    force_residual_rms: float = 0.0
    torque_residual_rms: float = 0.0
    condition_number: float = 0.0

    @field_validator("com", "force_bias", "torque_bias", "gravity")
    @classmethod
    def _finite(cls, v):
        if not np.all(np.isfinite(v)):
            raise ValueError("must be finite")
        return v

    def save(self, path: str | Path) -> Path:
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text("# F/T payload calibration written by lag-hw (calibration/payload.py)\n"
                     + yaml.safe_dump(self.model_dump(mode="json"), sort_keys=False))
        return p

    @classmethod
    def load(cls, path: str | Path) -> "PayloadCalibration":
        p = Path(path)
        data = read_yaml(p, "calibration file")
        try:
            return cls.model_validate(data)
        except ValueError as exc:
            raise ConfigurationError(f"{p}: not a valid payload calibration: {exc}") from None


def regressor(g_s: ArrayLike) -> NDArray[np.float64]:
    """(6, 10) rows mapping x = [m, mc, F0, T0] to the wrench [F; tau] for gravity g_s (3,) in the sensor frame."""
    g = np.asarray(g_s, dtype=np.float64)
    Y = np.zeros((6, 10))
    Y[:3, 0] = g
    Y[:3, 4:7] = np.eye(3)
    Y[3:, 1:4] = -skew(g)
    Y[3:, 7:10] = np.eye(3)
    return Y


@dataclass(frozen=True)
class PayloadFit:
    """A least-squares fit and its diagnostics (residuals per pose (N, 6))."""

    calibration: PayloadCalibration
    residuals: NDArray[np.float64]


def identify_payload(wrenches: ArrayLike, R_base_sensor: ArrayLike,
                     gravity_base: ArrayLike = (0.0, 0.0, -STANDARD_GRAVITY), frame: str = "ft_sensor",
                     max_condition: float = MAX_CONDITION) -> PayloadFit:
    """Fit the payload from static readings.

    Args:
        wrenches: (N, 6) mean static readings [F (N); tau (N m)] in the sensor frame.
        R_base_sensor: (N, 3, 3) sensor orientations in the base frame at those readings.
        gravity_base: (3,) gravity in the base frame, m/s^2.

    Raises ConfigurationError for fewer than 6 poses or a pose set whose regressor is
    rank deficient / worse conditioned than ``max_condition`` (e.g. every rotation
    about one axis), saying what to change.
    """
    W = np.asarray(wrenches, dtype=np.float64)
    R = np.asarray(R_base_sensor, dtype=np.float64)
    if W.ndim != 2 or W.shape[1] != 6 or R.shape != (W.shape[0], 3, 3):
        raise ConfigurationError(f"expected wrenches (N, 6) and rotations (N, 3, 3), got {W.shape} and {R.shape}")
    n = W.shape[0]
    if n < 6:
        raise ConfigurationError(f"payload identification needs at least 6 static poses, got {n}")
    if not (np.all(np.isfinite(W)) and np.all(np.isfinite(R))):
        raise ConfigurationError("payload identification got NaN/Inf readings or rotations")
    g_base = np.asarray(gravity_base, dtype=np.float64)
    g_s = np.einsum("nji,j->ni", R, g_base)  # R^T g per pose
    Y = np.concatenate([regressor(g) for g in g_s])
    # Scale columns so the condition number compares excitation, not units.
    scale = np.linalg.norm(Y, axis=0)
    scale[scale == 0] = 1.0
    sv = np.linalg.svd(Y / scale, compute_uv=False)
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")
    if not cond <= max_condition:
        raise ConfigurationError(
            f"pose set is degenerate (condition number {cond:.3g} > {max_condition:g}): the orientations do not "
            "separate mass, centre of mass and bias. Use at least 6 orientations that tilt the sensor about "
            "two or more different axes (e.g. tool down, up, and along each horizontal direction).")
    x, *_ = np.linalg.lstsq(Y, W.reshape(-1), rcond=None)
    res = (W.reshape(-1) - Y @ x).reshape(n, 6)
    m = float(x[0])
    com = x[1:4] / m if abs(m) > 1e-9 else np.zeros(3)
    cal = PayloadCalibration(
        frame=frame, mass=max(m, 0.0), com=tuple(com), force_bias=tuple(x[4:7]), torque_bias=tuple(x[7:10]),
        gravity=tuple(g_base), n_poses=n, force_residual_rms=float(np.sqrt(np.mean(res[:, :3] ** 2))),
        torque_residual_rms=float(np.sqrt(np.mean(res[:, 3:] ** 2))), condition_number=cond)
    return PayloadFit(cal, res)


def payload_wrench(cal: PayloadCalibration, R_base_sensor: ArrayLike) -> NDArray[np.float64]:
    """(6,) wrench the payload's weight plus the bias produce at orientation R_base_sensor (3, 3)."""
    g_s = np.asarray(R_base_sensor, dtype=np.float64).T @ np.asarray(cal.gravity)
    x = np.r_[cal.mass, cal.mass * np.asarray(cal.com), cal.force_bias, cal.torque_bias]
    return regressor(g_s) @ x


def compensate(sample: WrenchSample, cal: PayloadCalibration, R_base_sensor: ArrayLike) -> WrenchSample:
    """The external wrench: the reading minus the bias and the payload's gravity wrench at this orientation."""
    if sample.frame != cal.frame:
        raise ConfigurationError(f"calibration is for frame {cal.frame!r}, sample is in {sample.frame!r}")
    w = sample.wrench - payload_wrench(cal, R_base_sensor)
    return WrenchSample(t=sample.t, force=w[:3], torque=w[3:], frame=sample.frame, valid=sample.valid,
                        status=sample.status, flags=sample.flags)


def calibration_poses(n: int = 12) -> NDArray[np.float64]:
    """(n, 3) desired tool-axis directions (unit vectors, base frame) well spread over the sphere.

    A Fibonacci spiral restricted to directions a wrist can reach easily (not straight up).
    """
    i = np.arange(n) + 0.5
    z = 1 - 2 * i / n  # from near +1 to near -1
    z = -0.15 - 0.85 * (1 - z) / 2  # map to [-1, -0.15]: tool pointing down to sideways
    phi = np.pi * (3 - np.sqrt(5)) * i
    r = np.sqrt(1 - z**2)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)
