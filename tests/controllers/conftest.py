"""Fixtures for the controller tests: the Panda model, a lockstep sim arm, a controller and its loop.

Everything runs in virtual time (VirtualClock), one physics period per control tick, so
every test is deterministic and independent of the machine's speed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from controllers.config import ControllerConfig
from controllers.controller import ImpedanceController
from controllers.loop import ControlLoop
from controllers.model import RobotModel
from controllers.simarm import PANDA_XML, SimArm, SimForceTorque
from lag_hw.clock import VirtualClock
from lag_hw.executors import FunctionComponent, VirtualTimeExecutor


@pytest.fixture(scope="session")
def panda_model() -> RobotModel:
    return RobotModel(PANDA_XML, tcp_frame="tcp", ft_frame="ft_sensor")


@dataclass
class Rig:
    """A controller driving the sim arm in virtual time."""

    arm: SimArm
    ft: SimForceTorque | None
    controller: ImpedanceController
    loop: ControlLoop
    clock: VirtualClock

    @property
    def T0(self) -> np.ndarray:
        """The TCP pose at start (4, 4)."""
        return self.controller.buffer.sample(0.0) if self._T0 is None else self._T0

    def run(self, seconds: float, planner=None, planner_period: float = 0.02, on_tick=None) -> None:
        """Run the loop (and an optional planner callback ``planner(now)``) for ``seconds`` of virtual time."""
        comps = [self.loop.component()]
        if on_tick is not None:
            comps = [FunctionComponent("probe", self.loop.period, lambda c: on_tick(c.now()))] + comps
        if planner is not None:
            comps.append(FunctionComponent("planner", planner_period, lambda c: planner(c.now())))
        t_start = self.clock.now()
        ex = VirtualTimeExecutor(comps, self.clock)
        ex.run_until(t_start + seconds - 1e-9)

    def hold_planner(self, T: np.ndarray, lead: float = 0.02):
        """A planner that re-sends the absolute target T every call (stamped ``lead`` s ahead)."""
        return lambda now: self.controller.push_target(now + lead, T, now)


@pytest.fixture
def make_rig(panda_model):
    def make(config: ControllerConfig | None = None, model=None, with_ft: bool = False, q0=None) -> Rig:
        arm = SimArm(model) if q0 is None else SimArm(model, initial_q=q0)
        arm.connect()
        ft = SimForceTorque(arm) if with_ft else None
        if ft is not None:
            ft.connect()
        ctl = ImpedanceController(panda_model, arm.description, config or ControllerConfig(), expects_ft=with_ft)
        clock = VirtualClock()
        loop = ControlLoop(arm, ctl, ft=ft, clock=clock)
        loop.start_controller()
        rig = Rig(arm, ft, ctl, loop, clock)
        rig._T0 = ctl.buffer.sample(0.0).copy()
        return rig

    return make
