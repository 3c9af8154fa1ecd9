"""Minimal lag_hw devices for the expert logic tests: a still arm and an F/T sensor whose force a test sets."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lag_hw.clock import VirtualClock
from lag_hw.interfaces import Arm, ArmDescription, ForceTorqueSensor
from lag_hw.types import ArmState, JointState, Pose, WrenchSample

R_DOWN = np.diag([1.0, -1.0, -1.0])


class StillArm(Arm):
    """An arm whose TCP is wherever the test puts it (``position``), tool pointing down."""

    def __init__(self, clock: VirtualClock) -> None:
        super().__init__(None, clock)
        self.position = np.array([0.3, 0.0, 0.3])

    @property
    def description(self) -> ArmDescription:
        n = 7
        return ArmDescription(Path("none.xml"), "mjcf", tuple(f"j{i}" for i in range(n)), "tcp", "ft_sensor",
                              np.full(n, 10.0), np.full(n, -3.0), np.full(n, 3.0), np.full(n, 2.0))

    def _connect(self) -> None: ...

    def _close(self) -> None: ...

    def _read_state(self) -> ArmState:
        z = np.zeros(7)
        return ArmState(t=self.clock.now(), joints=JointState(z, z, z), tcp=Pose(self.position.copy(), R_DOWN))

    def _apply_torque(self, tau) -> None: ...


class SetForce(ForceTorqueSensor):
    """Publishes ``force`` (sensor frame = TCP frame, N) at the clock's time on every read, unless ``silent``."""

    def __init__(self, clock: VirtualClock) -> None:
        super().__init__(None, clock)
        self.force = np.zeros(3)
        self.silent = False

    def _connect(self) -> None: ...

    def _close(self) -> None: ...

    def _before_read(self) -> None:
        if not self.silent:
            self._publish(WrenchSample(t=self.clock.now(), force=self.force, torque=np.zeros(3), frame="ft_sensor"))
