"""CompensatedForceTorque: a F/T sensor that reports the external wrench (payload gravity and bias removed).

It wraps another :class:`~lag_hw.interfaces.ForceTorqueSensor` and an orientation
source ``t -> R_base_sensor`` (3, 3); every sample it returns is the wrapped
sensor's sample minus the bias and the payload's weight at that orientation
(:func:`calibration.payload.compensate`). ``read`` and ``read_latest`` keep the
wrapped sensor's semantics (fresh-sample waits, timeouts, staleness on the wrapped
sensor's clock, SensorFaultError for samples it flags invalid), so a consumer
cannot tell the two apart except by the numbers.

Typical use with a calibration file and the arm's TCP pose as orientation::

    ft = CompensatedForceTorque.from_file(raw_ft, "calibration/sim_ft_payload.yaml", arm_orientation_source(arm))
    robot = with_compensated_ft(Robot.from_config(cfg.robot), "calibration/sim_ft_payload.yaml")
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from lag_hw.errors import ConfigurationError
from lag_hw.geometry import is_rotation
from lag_hw.interfaces import Arm, ForceTorqueSensor
from lag_hw.runtime import Robot
from lag_hw.types import WrenchSample

from calibration.ft_procedure import OrientationSource
from calibration.payload import PayloadCalibration, compensate


def arm_orientation_source(arm: Arm, R_tcp_sensor: ArrayLike = np.eye(3)) -> OrientationSource:
    """``t -> R_base_sensor = R_base_tcp R_tcp_sensor`` from the arm's current state.

    ``R_tcp_sensor`` (3, 3) is the fixed sensor orientation in the TCP frame (identity on the
    shipped arm, whose tcp and ft_sensor sites share axes). The arm's *current* orientation is
    returned whatever ``t`` is: right for a static or slowly turning wrist, and in lockstep
    simulation, where the newest sample belongs to the current state.
    """
    R_ts = np.asarray(R_tcp_sensor, dtype=np.float64)
    if not is_rotation(R_ts):
        raise ConfigurationError("R_tcp_sensor must be a (3, 3) rotation matrix")

    def R_base_sensor(t: float) -> NDArray[np.float64]:
        return arm.read_state().tcp.rotation @ R_ts

    return R_base_sensor


class CompensatedForceTorque(ForceTorqueSensor):
    """Gravity- and bias-compensated view of another F/T sensor.

    ``connect()`` connects the wrapped sensor if it is not connected yet, and ``close()``
    closes it only in that case. Samples keep their timestamp, frame and validity flags.
    """

    def __init__(self, sensor: ForceTorqueSensor, calibration: PayloadCalibration,
                 orientation: OrientationSource) -> None:
        super().__init__(sensor.config, sensor.clock)
        if calibration.frame != sensor.frame:
            raise ConfigurationError(f"calibration is for frame {calibration.frame!r} but the sensor reports in "
                                     f"{sensor.frame!r}; calibrate this sensor or fix 'frame' in the file")
        if not callable(orientation):
            raise ConfigurationError("orientation must be a callable t -> R_base_sensor (3, 3)")
        self.sensor = sensor
        self.calibration = calibration
        self.orientation = orientation
        self.default_timeout = sensor.default_timeout
        self._owns_sensor = False

    @classmethod
    def from_file(cls, sensor: ForceTorqueSensor, path: str | Path,
                  orientation: OrientationSource) -> "CompensatedForceTorque":
        """Wrap ``sensor`` with the calibration stored at ``path`` (ConfigurationError if unreadable)."""
        return cls(sensor, PayloadCalibration.load(path), orientation)

    @property
    def name(self) -> str:
        return f"Compensated({self.sensor.name})"

    @property
    def frame(self) -> str:
        return self.sensor.frame

    def _connect(self) -> None:
        self._owns_sensor = not self.sensor.is_connected
        self.sensor.connect()
        self.clock = self.sensor.clock

    def _close(self) -> None:
        if self._owns_sensor:
            self.sensor.close()
        self._owns_sensor = False
        self._samples.clear()

    def _compensated(self, raw: WrenchSample) -> WrenchSample:
        R = np.asarray(self.orientation(raw.t), dtype=np.float64)
        if not is_rotation(R, atol=1e-5):
            raise ConfigurationError(f"{self.name}: the orientation source returned a non-rotation at t={raw.t:.6f} s")
        sample = compensate(raw, self.calibration, R)
        self._publish(sample)
        return sample

    def read(self, timeout: float | None = None) -> WrenchSample:
        """The wrapped sensor's next fresh sample, compensated (same timeout and fault semantics)."""
        self._require_connected()
        return self._check(self._compensated(self.sensor.read(timeout)))

    def read_latest(self, max_age: float) -> WrenchSample:
        """The wrapped sensor's newest sample if at most ``max_age`` s old, compensated."""
        self._require_connected()
        return self._check(self._compensated(self.sensor.read_latest(max_age)))


def with_compensated_ft(robot: Robot, calibration: str | Path | PayloadCalibration,
                        R_tcp_sensor: ArrayLike = np.eye(3)) -> Robot:
    """The same robot with its F/T sensor replaced by the compensated view (orientation from the arm's TCP).

    ``calibration`` is a PayloadCalibration or the path of its YAML file. Call before connecting.
    """
    if robot.ft is None:
        raise ConfigurationError("the robot has no F/T sensor to compensate (robot.ft is null in the config)")
    cal = calibration if isinstance(calibration, PayloadCalibration) else PayloadCalibration.load(calibration)
    ft = CompensatedForceTorque(robot.ft, cal, arm_orientation_source(robot.arm, R_tcp_sensor))
    return dataclasses.replace(robot, ft=ft)
