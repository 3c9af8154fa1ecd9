"""Run a scripted motion under the impedance controller in the 1 kHz thread.

For ``lag-hw run`` (and scripts): :func:`run_scripted_motion` takes a connected arm (any
:class:`~lag_hw.interfaces.Arm`, e.g. ``drivers.mujoco.arm.MujocoArm`` in lockstep), starts
the :class:`~controllers.loop.ControlLoop` thread and, from the calling thread, streams
50 Hz waypoints of a scripted motion (a horizontal circle around the start pose, then back
to it). The planner side is a few numpy operations every 20 ms, light enough to share the
loop's process; real planners run in their own process (see :mod:`controllers.ipc`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from controllers.config import ControllerConfig, controller_config_for
from controllers.controller import ImpedanceController
from controllers.loop import ControlLoop, LoopStats
from controllers.model import RobotModel
from lag_hw.errors import SafetyViolationError
from lag_hw.interfaces import Arm, ForceTorqueSensor

Array = NDArray[np.float64]


def circle_motion(T0: Array, radius: float = 0.03, period: float = 4.0) -> Callable[[float], Array]:
    """T(t) (4, 4): the start pose moved on a horizontal circle of ``radius`` (m), starting at T0."""

    def T(t: float) -> Array:
        a = 2.0 * math.pi * t / period
        out = T0.copy()
        out[0, 3] += radius * (math.cos(a) - 1.0)
        out[1, 3] += radius * math.sin(a)
        return out

    return T


@dataclass(frozen=True)
class RunSummary:
    """What a scripted run did: loop figures, the worst TCP tracking error (m), the final mode/fault."""

    loop: LoopStats
    max_tracking_error: float
    final_mode: str
    fault: str | None

    def as_dict(self) -> dict:
        return {"loop": self.loop.as_dict(), "max_tracking_error_m": round(self.max_tracking_error, 5),
                "final_mode": self.final_mode, "fault": self.fault}


def run_scripted_motion(arm: Arm, seconds: float = 8.0, ft: ForceTorqueSensor | None = None,
                        config: ControllerConfig | None = None,
                        motion: Callable[[Array], Callable[[float], Array]] = circle_motion,
                        waypoint_rate: float = 50.0, lead: float = 0.04) -> RunSummary:
    """Drive ``arm`` (connected) for ``seconds`` of wall time along ``motion(T0)(t)``.

    Waypoints are sent at ``waypoint_rate`` Hz, each stamped ``lead`` s ahead. Returns a
    :class:`RunSummary`; the arm is left holding (the loop stops, the last torque stays applied
    on hardware that latches it, so call this with a hold-capable arm or stop the arm after).
    """
    d = arm.description
    model = RobotModel(Path(d.model_path), d.joint_names, d.tcp_frame, d.ft_frame)
    ctl = ImpedanceController(model, d, controller_config_for(arm, config), expects_ft=ft is not None)
    loop = ControlLoop(arm, ctl, ft=ft)
    loop.start()
    try:
        t0 = loop.clock.now()
        T0 = ctl.buffer.sample(t0)
        path = motion(T0)
        worst = 0.0
        dt = 1.0 / waypoint_rate
        k = 0
        while loop.clock.now() - t0 < seconds and loop.error is None:
            now = loop.clock.now()
            try:
                ctl.push_target(now + lead, path(now + lead - t0), now)
            except SafetyViolationError:
                break  # a latched fault ends the motion; it is reported in the summary
            out = loop.last_output
            if out is not None:
                worst = max(worst, float(np.linalg.norm(ctl.impedance.last.error[:3]))
                            if ctl.impedance.last is not None else 0.0)
            k += 1
            time.sleep(max(0.0, t0 + k * dt - loop.clock.now()))
    finally:
        loop.stop()
    f = ctl.latch.fault
    return RunSummary(loop=loop.stats(), max_tracking_error=worst, final_mode=ctl.mode.value,
                      fault=None if f is None else f"{f.kind}: {f.message}")
