"""Wire a robot from its configuration: create, connect and close its devices."""

from __future__ import annotations

from dataclasses import dataclass

from lag_hw.clock import Clock
from lag_hw.config import RobotConfig
from lag_hw.interfaces import Arm, ForceTorqueSensor, RGBDCamera
from lag_hw.registry import load_driver


@dataclass
class Robot:
    """The devices of one robot. Use as a context manager: connects all, closes all (in reverse)."""

    arm: Arm
    ft: ForceTorqueSensor | None = None
    camera: RGBDCamera | None = None

    @classmethod
    def from_config(cls, config: RobotConfig, clock: Clock | None = None) -> "Robot":
        devices = {}
        for kind in ("arm", "ft", "camera"):
            spec = getattr(config, kind)
            if spec is None:
                devices[kind] = None
                continue
            driver_cls = load_driver(kind, spec.driver)
            devices[kind] = driver_cls(config.driver_config(kind), clock=clock)
        return cls(**devices)

    def devices(self) -> list:
        return [d for d in (self.arm, self.ft, self.camera) if d is not None]

    def connect(self) -> None:
        done = []
        try:
            for d in self.devices():
                d.connect()
                done.append(d)
        except BaseException:
            for d in reversed(done):
                d.close()
            raise

    def close(self) -> None:
        for d in reversed(self.devices()):
            d.close()

    def __enter__(self) -> "Robot":
        self.connect()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
