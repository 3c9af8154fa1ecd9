"""The MuJoCo driver devices the controller tests run on: scenes, lockstep arm options, an F/T
sensor whose frames can be stopped (fault injection)."""

from __future__ import annotations

import itertools
from pathlib import Path

from drivers.mujoco import ARM_XML
from drivers.mujoco.arm import MujocoArm
from drivers.mujoco.config import MujocoArmConfig
from drivers.mujoco.ft import MujocoForceTorque
from drivers.mujoco.sim import MujocoSimulation

ASSETS = Path(__file__).resolve().parent / "assets"
#: the arm alone, 1 ms physics
FREE_XML = ASSETS / "free.xml"
#: the arm and a rigid wall 3 cm in front of the home TCP (see the file)
WALL_XML = ASSETS / "wall.xml"

_sim_names = itertools.count()


def arm_config(scene: Path = FREE_XML, q0=None, **kw) -> MujocoArmConfig:
    """Lockstep arm on its own simulation (a fresh name per call), Pinocchio model = panda.xml."""
    return MujocoArmConfig(sim=f"ctl_test_{next(_sim_names)}", model=scene, arm_model=ARM_XML,
                           step_on_command=True, initial_q=None if q0 is None else tuple(q0), **kw)


def hold_gravity(arm: MujocoArm) -> None:
    """Set the motors to the arm's bias torque without stepping: it starts at rest under gravity
    compensation (the controller's rate limit then starts from there, like a real arm's last torque)."""
    sim = arm.sim
    with sim.lock:
        sim.data.ctrl[:arm.dof] = arm.bias_torque()  # motor1..7 are actuators 0..6, gear 1


class FreezableForceTorque(MujocoForceTorque):
    """The MuJoCo F/T driver with fault injection: while ``frozen`` it publishes no new sample
    (its frames stop; the last sample ages on the simulation clock)."""

    frozen = False

    def _on_step(self, sim: MujocoSimulation) -> None:
        if not self.frozen:
            super()._on_step(sim)
