"""Deterministic toy devices for the planner tests, driven by components on the executor's clock.

- ScriptedArm: TCP pose a known function of time (slow translation + yaw), read through Arm.read_state.
- ScriptedFT: a 1 kHz source component publishes a known wrench (linear in t, so resampling is exact);
  ``stop_at`` ends the stream (the real fault: no more samples).
- ScriptedCamera: a 20 Hz source component publishes a synthetic depth frame of a table plane seen
  from above; ``freeze_at`` makes it republish its last frame with the same timestamp (a frozen camera).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lag_hw.clock import Clock
from lag_hw.executors import Component, FunctionComponent
from lag_hw.geometry import make_transform, so3_exp
from lag_hw.interfaces import Arm, ArmDescription, ForceTorqueSensor, RGBDCamera
from lag_hw.types import ArmState, CameraIntrinsics, JointState, Pose, RGBDFrame, WrenchSample


def tcp_pose(t: float) -> np.ndarray:
    """T_base_tcp (4, 4) at time t (s): 2 cm/s along x, 0.1 rad/s yaw, tool pointing down."""
    R = so3_exp([0.0, 0.0, 0.1 * t]) @ np.diag([1.0, -1.0, -1.0])
    return make_transform(R, [0.45 + 0.02 * t, 0.0, 0.35])


def sensor_wrench(t: float) -> np.ndarray:
    """(6,) wrench in the sensor frame at t (s): linear in t."""
    return np.array([1.0 + t, -2.0 + 0.5 * t, -5.0 - t, 0.1 * t, -0.05, 0.02 + 0.01 * t])


class ScriptedArm(Arm):
    def __init__(self, clock: Clock) -> None:
        super().__init__(None, clock)
        self._desc = ArmDescription(Path("none.xml"), "mjcf", tuple(f"j{i}" for i in range(7)), "tcp", "ft_sensor",
                                    np.full(7, 10.0), np.full(7, -3.0), np.full(7, 3.0), np.full(7, 2.0))
        self.reads = 0

    @property
    def description(self) -> ArmDescription:
        return self._desc

    def _connect(self) -> None: ...

    def _close(self) -> None: ...

    def _read_state(self) -> ArmState:
        self.reads += 1
        t = self.clock.now()
        z = np.zeros(7)
        return ArmState(t, JointState(z, z, z), Pose.from_matrix(tcp_pose(t)))

    def _apply_torque(self, tau: np.ndarray) -> None: ...


class ScriptedFT(ForceTorqueSensor):
    def __init__(self, clock: Clock, stop_at: float = np.inf) -> None:
        super().__init__(None, clock)
        self.stop_at = stop_at

    def _connect(self) -> None: ...

    def _close(self) -> None: ...

    def source(self, rate_hz: float = 1000.0) -> Component:
        def publish(clock: Clock) -> None:
            t = clock.now()
            if t < self.stop_at:
                w = sensor_wrench(t)
                self._publish(WrenchSample(t, w[:3], w[3:], frame="ft_sensor"))
        return FunctionComponent("ft_source", 1.0 / rate_hz, publish)


class ScriptedCamera(RGBDCamera):
    W, H = 32, 24

    def __init__(self, clock: Clock, freeze_at: float = np.inf) -> None:
        super().__init__(None, clock)
        self.freeze_at = freeze_at
        self.intrinsics = CameraIntrinsics(30.0, 30.0, 15.5, 11.5, self.W, self.H)
        # Looking straight down from 1 m above the table: optical z = base -z, x = base x.
        self.T_base_camera = make_transform(np.diag([1.0, -1.0, -1.0]), [0.5, 0.0, 1.0])
        self.published = 0
        self._last: RGBDFrame | None = None

    def _connect(self) -> None: ...

    def _close(self) -> None: ...

    def frame(self, t: float, index: int) -> RGBDFrame:
        v, u = np.mgrid[0:self.H, 0:self.W]
        depth = (0.9 + 0.002 * u + 0.001 * np.sin(t + v)).astype(np.float32)
        rgb = np.stack([u * 8, v * 10, np.full_like(u, int(100 + 50 * np.sin(t)))], axis=-1).astype(np.uint8)
        return RGBDFrame(t, rgb, depth, self.intrinsics, self.T_base_camera, frame_index=index)

    def source(self, rate_hz: float = 20.0) -> Component:
        def publish(clock: Clock) -> None:
            t = clock.now()
            if t >= self.freeze_at and self._last is not None:
                self._publish(self._last)  # frozen: the same frame, the same timestamp, again
                return
            self.published += 1
            self._last = self.frame(t, self.published)
            self._publish(self._last)
        return FunctionComponent("camera_source", 1.0 / rate_hz, publish)
