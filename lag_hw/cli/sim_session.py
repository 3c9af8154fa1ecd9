"""``lag-hw run --backend mujoco`` without a policy: the simulated robot under the 1 kHz impedance controller.

Wiring (every heavy import happens inside :func:`run_controlled`):

- the robot from the config (MuJoCo arm in lockstep: each torque command advances one
  control period, so the 1 kHz loop thread *is* the simulation clock);
- the F/T path: the MuJoCo sensor directly (``--ft sim``), or the MuJoCo wrench sent
  through the ATI Net CAN emulator -> python-can virtual bus -> ``ati_netcan`` driver
  (``--ft can``), so the real driver and protocol run end to end;
- ``controllers.runner.run_scripted_motion``: the ControlLoop thread plus 50 Hz waypoints
  of a scripted circle;
- a 50 Hz F/T statistics poller, and with ``--video`` a state recorder whose frames are
  rendered after the run (no GL work in the loop's process while it runs).
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lag_hw.config import SystemConfig
from lag_hw.errors import ConfigurationError, LagHwError
from lag_hw.interfaces import ForceTorqueSensor


@dataclass
class ForceStats:
    """Range of the F/T force seen by a poller (N)."""

    samples: int = 0
    f_min: np.ndarray = field(default_factory=lambda: np.full(3, np.inf))
    f_max: np.ndarray = field(default_factory=lambda: np.full(3, -np.inf))
    norm_lo: float = math.inf
    norm_hi: float = -math.inf
    errors: dict[str, int] = field(default_factory=dict)

    def add(self, force: np.ndarray) -> None:
        self.samples += 1
        self.f_min, self.f_max = np.minimum(self.f_min, force), np.maximum(self.f_max, force)
        n = float(np.linalg.norm(force))
        self.norm_lo, self.norm_hi = min(self.norm_lo, n), max(self.norm_hi, n)

    def as_dict(self) -> dict:
        if self.samples == 0:
            return {"samples": 0, "errors": self.errors}
        return {"samples": self.samples, "force_min_N": [round(float(x), 3) for x in self.f_min],
                "force_max_N": [round(float(x), 3) for x in self.f_max],
                "force_norm_range_N": [round(self.norm_lo, 3), round(self.norm_hi, 3)], "errors": self.errors}


class ForcePoller:
    """Reads ``sensor.read_latest`` at ``rate`` Hz in a thread and keeps :class:`ForceStats`."""

    def __init__(self, sensor: ForceTorqueSensor, rate: float = 50.0, max_age: float = 0.05) -> None:
        self.sensor, self.period, self.max_age = sensor, 1.0 / rate, max_age
        self.stats = ForceStats()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="lag-hw:ft-stats", daemon=True)

    def _run(self) -> None:
        while not self._stop.wait(self.period):
            try:
                self.stats.add(self.sensor.read_latest(self.max_age).force)
            except LagHwError as exc:
                name = type(exc).__name__
                self.stats.errors[name] = self.stats.errors.get(name, 0) + 1

    def __enter__(self) -> "ForcePoller":
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()


def check_backend(config: SystemConfig) -> None:
    """The simulation session needs MuJoCo devices."""
    for kind in ("arm", "ft", "camera"):
        spec = getattr(config.robot, kind)
        if spec is not None and spec.driver != "mujoco":
            raise ConfigurationError(f"--backend mujoco needs MuJoCo devices; robot.{kind}.driver is "
                                     f"{spec.driver!r} (set it to 'mujoco' or remove the section)")


def open_can_ft(sim_ft: ForceTorqueSensor):
    """Route the simulated F/T through emulator -> virtual CAN bus -> ati_netcan; returns (driver, emulator)."""
    import lag_hw
    from drivers.can_ft.sim_bridge import SIM_BASE_ID, start_emulated_sensor

    def wrench(t: float) -> np.ndarray:
        return sim_ft.read_latest(max_age=math.inf).wrench

    emulator, channel = start_emulated_sensor(wrench)
    try:
        driver = lag_hw.make_device("ft", "ati_netcan", interface="virtual", channel=channel, base_id=SIM_BASE_ID)
        driver.connect()
    except BaseException:
        emulator.close()
        raise
    return driver, emulator


def run_controlled(config: SystemConfig, duration: float, ft_source: str = "sim",
                   video: Path | None = None) -> dict:
    """Run the scripted motion under the controller for ``duration`` s of wall time; returns a JSON-able summary."""
    from controllers.runner import run_scripted_motion
    from drivers.mujoco.arm import MujocoArm
    from drivers.mujoco.video import StateRecorder, check_video_path, write_video
    from lag_hw.runtime import Robot

    if not (duration > 0 and math.isfinite(duration)):
        raise ConfigurationError(f"duration must be a positive number of seconds, got {duration}")
    check_backend(config)
    if video is not None:
        check_video_path(video)
    if ft_source == "can" and config.robot.ft is None:
        raise ConfigurationError("--ft can needs the simulated F/T sensor; the config has robot.ft: null")
    robot = Robot.from_config(config.robot)
    arm = robot.arm
    if not isinstance(arm, MujocoArm) or not arm.config.step_on_command:
        raise ConfigurationError("the simulated run needs the MuJoCo arm with step_on_command: true")
    emulator = can_ft = None
    with robot:
        arm.step()  # one period so every sensor has a first sample
        ft = robot.ft
        if ft_source == "can":
            can_ft, emulator = open_can_ft(robot.ft)
            ft = can_ft
        recorder = StateRecorder(arm.sim, fps=20.0) if video is not None else None
        w0, s0 = time.monotonic(), arm.sim.time
        try:
            with ForcePoller(ft) if ft is not None else _nothing() as poller:
                if recorder is not None:
                    with recorder:
                        run = run_scripted_motion(arm, seconds=duration, ft=ft)
                else:
                    run = run_scripted_motion(arm, seconds=duration, ft=ft)
        finally:
            if can_ft is not None:
                can_stats = _can_stats(can_ft)
                can_ft.close()
                emulator.close()
        wall, sim_t = time.monotonic() - w0, arm.sim.time - s0
        frames = 0
        if recorder is not None:
            frames = write_video(arm.sim, recorder.states, video)
    summary = {
        "backend": "mujoco", "ft_source": ft_source, "wall_time_s": round(wall, 3), "sim_time_s": round(sim_t, 3),
        "real_time_factor": round(sim_t / wall, 3) if wall > 0 else None,
        **run.as_dict(),
        "ft": poller.stats.as_dict() if poller is not None else None,
    }
    if can_ft is not None:
        summary["can"] = can_stats
    if video is not None:
        summary["video"] = {"path": str(video), "frames": frames}
    return summary


class _nothing:
    def __enter__(self):
        return None

    def __exit__(self, *exc: object) -> None:
        pass


def _can_stats(driver) -> dict:
    from dataclasses import asdict

    return asdict(driver.stats)
