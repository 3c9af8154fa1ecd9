"""Device interfaces: ``Arm``, ``ForceTorqueSensor``, ``RGBDCamera``.

The base classes own the lifecycle, command validation, freshness and staleness
rules; a driver fills a few small hooks (``_connect``, ``_close``, ``_read_state``,
``_apply_torque``...) and publishes samples with ``_publish``. This is the pattern
python-can uses for its buses: behaviour every driver must share lives here once.

Every driver class sets ``config_model`` to a pydantic model of its options and is
constructed as ``Driver(config, clock=None)``; use :func:`lag_hw.make_device`.
"""

from __future__ import annotations

import abc
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar, Generic, Literal, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydantic import BaseModel

from lag_hw.buffers import LatestValue
from lag_hw.clock import Clock, MonotonicClock
from lag_hw.errors import (
    DeviceNotConnectedError,
    DeviceTimeoutError,
    InvalidCommandError,
    SensorFaultError,
    StaleDataError,
)
from lag_hw.types import ArmState, RGBDFrame, WrenchSample

DeviceKind = Literal["arm", "ft", "camera"]
DEVICE_KINDS: tuple[DeviceKind, ...] = ("arm", "ft", "camera")

S = TypeVar("S", WrenchSample, RGBDFrame)


class DriverConfig(BaseModel):
    """Base of every driver's options model. Unknown options are errors, not ignored."""

    model_config = {"extra": "forbid", "frozen": True}


class Device(abc.ABC):
    """Lifecycle shared by every device: ``connect()``, idempotent ``close()``, context manager."""

    kind: ClassVar[DeviceKind]
    config_model: ClassVar[type[DriverConfig]] = DriverConfig

    def __init__(self, config: DriverConfig | None = None, clock: Clock | None = None) -> None:
        self.config = config if config is not None else self.config_model()
        self.clock: Clock = clock if clock is not None else MonotonicClock()
        self._connected = False
        self._life_lock = threading.RLock()

    @property
    def name(self) -> str:
        return type(self).__name__

    @property
    def is_connected(self) -> bool:
        return self._connected

    def connect(self) -> None:
        """Open the device. Connecting an open device does nothing."""
        with self._life_lock:
            if self._connected:
                return
            self._connect()
            self._connected = True

    def close(self) -> None:
        """Release the device. Safe to call any number of times."""
        with self._life_lock:
            if not self._connected:
                return
            self._connected = False
            self._close()

    def __enter__(self):
        self.connect()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _require_connected(self) -> None:
        if not self._connected:
            raise DeviceNotConnectedError(f"{self.name} is not connected; call connect() first (or use it as a context manager)")

    @abc.abstractmethod
    def _connect(self) -> None: ...

    @abc.abstractmethod
    def _close(self) -> None: ...


class _SampledDevice(Device, Generic[S]):
    """A device that publishes timestamped samples (F/T sensor, camera)."""

    #: default seconds to wait for a fresh sample in :meth:`read`
    default_timeout: float = 1.0

    def __init__(self, config: DriverConfig | None = None, clock: Clock | None = None) -> None:
        super().__init__(config, clock)
        self._samples: LatestValue[S] = LatestValue()
        self._read_seq = 0

    def _publish(self, sample: S) -> None:
        """Drivers call this with every new sample (from any thread)."""
        self._samples.publish(sample)

    def _check(self, sample: S) -> S:
        if isinstance(sample, WrenchSample) and not sample.valid:
            flags = ", ".join(sample.flags) or "unspecified"
            raise SensorFaultError(f"{self.name}: sample at t={sample.t:.6f} s is not valid (status 0x{sample.status:04x}: {flags})",
                                   flags=sample.flags, status=sample.status)
        return sample

    def _before_read(self) -> None:
        """Hook: drivers that produce samples on demand (simulation) do it here."""

    #: wait for a fresh sample in slices of this many seconds, running ``_before_read`` and
    #: ``_early_timeout`` between slices (drivers that drain a queue or watch a link); None: one wait
    read_slice: float | None = None

    def _early_timeout(self) -> DeviceTimeoutError | None:
        """Hook: an error to raise before the full timeout (e.g. the device stopped answering)."""
        return None

    def read(self, timeout: float | None = None) -> S:
        """Block until a sample newer than the last one returned by ``read`` arrives.

        Raises DeviceNotConnectedError when closed, DeviceTimeoutError when no fresh
        sample arrives within ``timeout`` seconds (default: the driver's), and
        SensorFaultError when the fresh sample is flagged invalid.
        """
        self._require_connected()
        timeout = self.default_timeout if timeout is None else timeout
        deadline = time.monotonic() + timeout
        while True:
            self._before_read()
            remaining = deadline - time.monotonic()
            wait = remaining if self.read_slice is None else min(remaining, self.read_slice)
            got = self._samples.wait_newer(self._read_seq, max(0.0, wait))
            if got is not None:
                self._read_seq, sample = got
                return self._check(sample)
            early = self._early_timeout()
            if early is not None:
                raise early
            if self.read_slice is None or remaining <= self.read_slice:
                raise DeviceTimeoutError(f"{self.name}: no fresh sample within {timeout:.3f} s")

    def read_latest(self, max_age: float) -> S:
        """Return the newest sample if it is at most ``max_age`` seconds old, else raise StaleDataError."""
        self._require_connected()
        self._before_read()
        _, sample = self._samples.latest()
        now = self.clock.now()
        if sample is None:
            raise StaleDataError(f"{self.name}: no sample received yet", age=float("inf"), max_age=max_age)
        age = now - sample.t
        if age > max_age:
            raise StaleDataError(f"{self.name}: newest sample is {age * 1e3:.1f} ms old (max {max_age * 1e3:.1f} ms)",
                                 age=age, max_age=max_age)
        return self._check(sample)


class ForceTorqueSensor(_SampledDevice[WrenchSample]):
    """A six-axis force/torque sensor publishing :class:`WrenchSample` in its sensor frame."""

    kind: ClassVar[DeviceKind] = "ft"

    @property
    def frame(self) -> str:
        """Name of the frame the wrench is expressed in (the arm model's F/T frame for mounted sensors)."""
        return "ft_sensor"


class RGBDCamera(_SampledDevice[RGBDFrame]):
    """An RGB-D camera publishing :class:`RGBDFrame`."""

    kind: ClassVar[DeviceKind] = "camera"


@dataclass(frozen=True)
class ArmDescription:
    """What a controller needs to know about an arm.

    model_path: MJCF or URDF file. joint_names: the n actuated joints in command
    order. tcp_frame / ft_frame: frame (site/link) names in the model. Limits per
    joint (n,): torque_limits N m, q_min/q_max rad, dq_max rad/s.
    """

    model_path: Path
    model_format: Literal["mjcf", "urdf"]
    joint_names: tuple[str, ...]
    tcp_frame: str
    ft_frame: str | None
    torque_limits: NDArray[np.float64]
    q_min: NDArray[np.float64]
    q_max: NDArray[np.float64]
    dq_max: NDArray[np.float64]
    has_gripper: bool = False
    compensates_gravity: bool = False

    @property
    def dof(self) -> int:
        return len(self.joint_names)


class Arm(Device):
    """A torque-controlled arm. The 1 kHz controller reads state and commands joint torques."""

    kind: ClassVar[DeviceKind] = "arm"

    @property
    @abc.abstractmethod
    def description(self) -> ArmDescription: ...

    @property
    def dof(self) -> int:
        return self.description.dof

    def read_state(self) -> ArmState:
        """Current joint state, TCP pose in the base frame and gripper opening."""
        self._require_connected()
        return self._read_state()

    def command_torque(self, tau: ArrayLike) -> NDArray[np.float64]:
        """Command joint torques (n,) in N m; returns what was actually applied (clipped to limits).

        A command with the wrong shape or any NaN/Inf is rejected with
        InvalidCommandError and nothing is applied.
        """
        self._require_connected()
        try:
            a = np.asarray(tau, dtype=np.float64)
        except (TypeError, ValueError):
            raise InvalidCommandError(f"torque command must be {self.dof} numbers, got {tau!r}; nothing applied") from None
        if a.shape != (self.dof,):
            raise InvalidCommandError(f"torque command must have shape ({self.dof},), got {a.shape}; nothing applied")
        if not np.all(np.isfinite(a)):
            raise InvalidCommandError("torque command contains NaN or Inf; nothing applied")
        lim = self.description.torque_limits
        applied = np.clip(a, -lim, lim)
        self._apply_torque(applied)
        return applied

    def command_gripper(self, width: float) -> float:
        """Command the gripper opening in metres; returns the (clipped) applied width."""
        self._require_connected()
        if not self.description.has_gripper:
            raise InvalidCommandError(f"{self.name} has no gripper")
        w = float(width)
        if not np.isfinite(w):
            raise InvalidCommandError("gripper command is NaN or Inf; nothing applied")
        return self._apply_gripper(w)

    @abc.abstractmethod
    def _read_state(self) -> ArmState: ...

    @abc.abstractmethod
    def _apply_torque(self, tau: NDArray[np.float64]) -> None: ...

    def _apply_gripper(self, width: float) -> float:
        raise InvalidCommandError(f"{self.name} has no gripper")
