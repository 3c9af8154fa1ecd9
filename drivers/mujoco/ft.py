"""MujocoForceTorque: the simulated six-axis F/T sensor between the flange and the tool.

Sign convention: the sample is the wrench the tool applies to the sensor,
expressed in the sensor site frame, torque about the site origin. At rest that
is ``force = m g_s`` (the tool's weight, pointing down in the world) and
``torque = (m c) x g_s``, with m the mass below the sensor, c its centre of mass
in the sensor frame and g_s gravity (m/s^2) in the sensor frame. MuJoCo's
``force``/``torque`` sensors report the opposite (the wrench the parent body
exerts on the sensor's body), so the driver negates them.

One sample per control period: the sensor publishes from the simulation's step
listener, timestamped with simulation time, plus one at connect.
"""

from __future__ import annotations

import drivers.mujoco  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)

from typing import ClassVar

import mujoco
import numpy as np

from drivers.mujoco.config import MujocoForceTorqueConfig
from drivers.mujoco.sim import MujocoSimulation, SimClock, acquire, release
from lag_hw.clock import Clock
from lag_hw.errors import ConfigurationError, DeviceNotConnectedError
from lag_hw.interfaces import ForceTorqueSensor
from lag_hw.types import WrenchSample


class MujocoForceTorque(ForceTorqueSensor):
    """Simulated F/T sensor at a site with a MuJoCo ``force`` and ``torque`` sensor.

    ``clock`` is not used: every MuJoCo device reads simulation time.
    """

    config_model: ClassVar[type[MujocoForceTorqueConfig]] = MujocoForceTorqueConfig
    config: MujocoForceTorqueConfig

    def __init__(self, config: MujocoForceTorqueConfig | None = None, clock: Clock | None = None) -> None:
        super().__init__(config, None)
        self.clock = SimClock()
        self._sim: MujocoSimulation | None = None
        self._adr: tuple[int, int] = (0, 0)
        self._rng = np.random.default_rng(self.config.seed)

    @property
    def frame(self) -> str:
        return self.config.site

    @property
    def sim(self) -> MujocoSimulation:
        if self._sim is None:
            raise DeviceNotConnectedError(f"{self.name} is not connected; call connect() first")
        return self._sim

    def _connect(self) -> None:
        cfg = self.config
        sim = acquire(cfg, f"ft ({self.name})")
        try:
            site = sim.id_of("site", cfg.site)
            adr = []
            for name, kind in ((cfg.force_sensor, mujoco.mjtSensor.mjSENS_FORCE),
                               (cfg.torque_sensor, mujoco.mjtSensor.mjSENS_TORQUE)):
                i = sim.id_of("sensor", name)
                m = sim.model
                if int(m.sensor_type[i]) != int(kind) or m.sensor_objid[i] != site:
                    raise ConfigurationError(f"sensor {name!r} must be a MuJoCo {kind.name[7:].lower()} sensor "
                                             f"on site {cfg.site!r}")
                adr.append(int(m.sensor_adr[i]))
        except BaseException:
            release(sim)
            raise
        self._adr = (adr[0], adr[1])
        self._rng = np.random.default_rng(cfg.seed)
        self._sim = sim
        self.clock.sim = sim
        with sim.lock:
            self._on_step(sim)
            sim.add_step_listener(self._on_step)

    def _close(self) -> None:
        sim, self._sim = self._sim, None
        self.clock.sim = None
        if sim is not None:
            sim.remove_step_listener(self._on_step)
            release(sim)
        self._samples.clear()

    def _on_step(self, sim: MujocoSimulation) -> None:
        """Step listener (runs under the sim lock): publish the wrench of the new state."""
        cfg, (fa, ta) = self.config, self._adr
        d = sim.data.sensordata
        force = -d[fa:fa + 3] + cfg.bias_force
        torque = -d[ta:ta + 3] + cfg.bias_torque
        if cfg.noise_force_std > 0:
            force = force + self._rng.normal(0.0, cfg.noise_force_std, 3)
        if cfg.noise_torque_std > 0:
            torque = torque + self._rng.normal(0.0, cfg.noise_torque_std, 3)
        self._publish(WrenchSample(t=sim.time, force=force, torque=torque, frame=cfg.site))
