"""Device sections of the configuration: which driver for each device, and its options."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, Field, model_validator

from lag_hw.interfaces import DriverConfig


class DeviceSpec(BaseModel):
    """One device: a registered driver name and the options for its config model.

    ``options`` is validated by the driver's own pydantic model when the robot
    config is validated; the validated model is kept in ``config``.
    """

    model_config = {"extra": "forbid"}

    driver: str = "mujoco"
    options: dict[str, Any] = Field(default_factory=dict)


class RobotConfig(BaseModel):
    """The devices of one robot. Switching sim -> hardware is one ``driver:`` line per device."""

    model_config = {"extra": "forbid"}

    arm: DeviceSpec = Field(default_factory=DeviceSpec)
    ft: DeviceSpec | None = Field(default_factory=DeviceSpec)
    camera: DeviceSpec | None = Field(default_factory=DeviceSpec)

    @model_validator(mode="after")
    def _validate_driver_options(self) -> "RobotConfig":
        # Imported here: the registry imports interfaces, which this module also uses.
        from lag_hw.registry import validate_options

        for kind in ("arm", "ft", "camera"):
            spec = getattr(self, kind)
            if spec is not None:
                validate_options(kind, spec.driver, spec.options)
        return self

    def driver_config(self, kind: str) -> DriverConfig:
        """The validated options model of device ``kind``."""
        from lag_hw.registry import validate_options

        spec = getattr(self, kind)
        return validate_options(kind, spec.driver, spec.options)
