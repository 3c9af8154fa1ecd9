"""One demonstration episode in virtual time: task scene, 1 kHz impedance control, expert, recorder.

:class:`EpisodeRunner` wires, for each episode, fresh MuJoCo devices on a private simulation
of the task's scene (arm in lockstep, F/T, RGB-D cameras), the Cartesian impedance
controller (:class:`controllers.loop.ControlLoop` as a virtual-time component) and the
task's expert, and runs them on a :class:`~lag_hw.executors.VirtualTimeExecutor`.
Deterministic given (task, placement, seed); faster than real time where compute allows.

Components, in tick order at equal times (so every recorded sample of time t shows the state
the controller acts on at t, and simulation time equals the executor's clock):

    expert        50 Hz   reads arm + F/T, pushes the next target (recorded as the ``target`` stream)
    recorder      1 kHz   appends the arm state and the newest F/T sample
    camera:<name> 20 Hz   appends each new RGB-D frame
    control_loop  1 kHz   controller step + torque command (advances physics by 1 ms)
    monitor       20 Hz   ends the episode: expert finished, task failed, or the time limit

The episode's privileged look (object poses for the expert's plan) happens once, before
the first tick. Success and metrics are the task's privileged metrics at the end.
"""

from __future__ import annotations

import drivers.mujoco  # noqa: F401  (MUJOCO_GL before mujoco is imported)

import itertools
import math
import time
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydantic import BaseModel, Field

from calibration.compensated import CompensatedForceTorque, arm_orientation_source
from controllers.config import ControllerConfig
from controllers.controller import ImpedanceController
from controllers.loop import ControlLoop
from controllers.model import RobotModel
from drivers.mujoco.arm import MujocoArm
from drivers.mujoco.camera import MujocoCamera
from drivers.mujoco.config import MujocoCameraConfig, MujocoForceTorqueConfig
from drivers.mujoco.ft import MujocoForceTorque
from drivers.mujoco.tasks.base import Task
from drivers.mujoco.tasks.placement import Placement
from lag_hw.clock import Clock, VirtualClock
from lag_hw.errors import DeviceError, SensorFaultError, StaleDataError
from lag_hw.executors import Component, FunctionComponent, VirtualTimeExecutor
from lag_hw.geometry import invert
from lag_hw.interfaces import Arm, ForceTorqueSensor, RGBDCamera
from policies.data.writer import EpisodeWriter
from policies.experts.base import ExpertConfig
from policies.experts.registry import build_expert, expert_config_for

#: the shipped simulated arm's tool calibration (mass, centre of mass, bias), used by the experts' F/T view
SIM_FT_CALIBRATION = Path(__file__).resolve().parents[2] / "calibration" / "sim_ft_payload.yaml"
_sim_names = itertools.count()
#: spawn key of the expert's randomness within an episode seed (placements use the task's training stream)
EXPERT_STREAM = 7


class EpisodeConfig(BaseModel):
    """How an episode is run and recorded (s, px, Hz, N)."""

    model_config = {"extra": "forbid", "frozen": True}

    max_seconds: float = Field(20.0, gt=0, description="time limit (s of simulation time)")
    cameras: tuple[str, ...] = Field(("scene_camera",), description="MJCF cameras recorded as RGB-D streams")
    camera_width: int = Field(160, gt=0, le=4096)
    camera_height: int = Field(120, gt=0, le=4096)
    camera_fps: float = Field(20.0, gt=0, le=1000)
    ft_noise_force_std: float = Field(0.05, ge=0, description="simulated F/T force noise (N)")
    ft_noise_torque_std: float = Field(0.002, ge=0, description="simulated F/T torque noise (N m)")
    controller: ControllerConfig = Field(default_factory=ControllerConfig)
    expert: ExpertConfig | None = Field(None, description="expert options; None = the task expert's defaults")


@dataclass
class EpisodeResult:
    """What one episode did: outcome, why it ended, durations (s), samples recorded, expert and loop figures."""

    task: str
    seed: int
    placement: dict[str, dict[str, float]]
    success: bool
    metrics: dict[str, float]
    termination: str
    sim_seconds: float
    wall_seconds: float
    counts: dict[str, int] = field(default_factory=dict)
    expert: dict[str, object] = field(default_factory=dict)
    controller: dict[str, object] = field(default_factory=dict)


class StreamRecorder(Component[None]):
    """Appends the arm state and every new F/T sample to an episode, at the control rate."""

    def __init__(self, arm: Arm, ft: ForceTorqueSensor, episode: EpisodeWriter, period: float) -> None:
        self.name, self.period = "recorder", period
        self.arm, self.ft, self.episode = arm, ft, episode
        self._last_ft = -math.inf
        self.ft_unavailable = 0

    def step(self, clock: Clock) -> None:
        self.episode.append_arm(self.arm.read_state())
        try:
            w = self.ft.read_latest(math.inf)
        except (StaleDataError, SensorFaultError, DeviceError):
            self.ft_unavailable += 1
            return None
        if w.t > self._last_ft:
            self._last_ft = w.t
            self.episode.append_ft(w)
        return None


class CameraRecorder(Component[None]):
    """Appends each new frame of one camera (read at the camera's rate)."""

    def __init__(self, camera: RGBDCamera, episode: EpisodeWriter, period: float, name: str) -> None:
        self.name, self.period = f"camera:{name}", period
        self.camera, self.episode = camera, episode
        self._last = -math.inf

    def step(self, clock: Clock) -> None:
        try:
            frame = self.camera.read_latest(self.period)
        except StaleDataError:
            return None
        if frame.t > self._last:
            self._last = frame.t
            self.episode.append_rgbd(frame)
        return None


def _metric_floats(metrics: object) -> dict[str, float]:
    out = {}
    for k, v in metrics.as_dict().items():
        if k == "success":
            continue  # stored as the episode's success flag
        if isinstance(v, (bool, int, float, np.floating)) and math.isfinite(float(v)):
            out[k] = float(v)
    return out


class EpisodeRunner:
    """Runs episodes of one task (the arm's Pinocchio model is built once and reused)."""

    def __init__(self, task: Task, config: EpisodeConfig | None = None) -> None:
        self.task = task
        self.config = config if config is not None else EpisodeConfig()
        self.expert_config = self.config.expert if self.config.expert is not None else expert_config_for(task.name)
        probe = MujocoArm(task.arm_config(sim=f"expert-probe-{next(_sim_names)}"))
        d = probe.description
        self.description = d
        self.model = RobotModel(Path(d.model_path), d.joint_names, d.tcp_frame, d.ft_frame)

    def _devices(self, seed: int, record: bool) -> tuple[MujocoArm, MujocoForceTorque, list[MujocoCamera]]:
        c, name = self.config, f"expert-episode-{next(_sim_names)}"
        arm = MujocoArm(self.task.arm_config(sim=name))
        ft = MujocoForceTorque(MujocoForceTorqueConfig(sim=name, noise_force_std=c.ft_noise_force_std,
                                                       noise_torque_std=c.ft_noise_torque_std, seed=seed))
        cams = [MujocoCamera(MujocoCameraConfig(sim=name, camera=cam, width=c.camera_width, height=c.camera_height,
                                                fps=c.camera_fps)) for cam in c.cameras] if record else []
        return arm, ft, cams

    def run(self, placement: Placement, seed: int, episode: EpisodeWriter | None = None) -> EpisodeResult:
        """One episode on ``placement``; expert randomness and sensor noise from ``seed``.

        With ``episode`` every stream is recorded into it (and its result set); without, nothing is
        recorded and no camera is rendered (quick success checks).
        """
        wall0 = time.perf_counter()
        task, cfg = self.task, self.config
        arm, ft, cams = self._devices(seed, episode is not None)
        with ExitStack() as stack:
            for dev in (arm, ft, *cams):
                dev.connect()
                stack.callback(dev.close)
            sim = arm.sim
            task.apply(sim, placement)
            task.attach(sim)
            stack.callback(task.detach, sim)
            clock = VirtualClock(sim.time)
            ctl = ImpedanceController(self.model, self.description, cfg.controller, expects_ft=True)
            loop = ControlLoop(arm, ctl, ft=ft, clock=clock)
            loop.start_controller()

            def push(t: float, T: np.ndarray, now: float) -> bool:
                ok = ctl.push_target(t, T, now)
                if ok and episode is not None:
                    episode.append_target(t, T, 0.0)
                return ok

            q0 = arm.read_state().joints.q
            T_tcp_sensor = invert(self.model.forward_kinematics(q0)) @ self.model.forward_kinematics(
                q0, self.description.ft_frame)
            rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(EXPERT_STREAM,)))
            # the expert feels the external wrench: the raw sensor minus the calibrated tool weight and bias
            ft_expert = CompensatedForceTorque.from_file(ft, SIM_FT_CALIBRATION,
                                                         arm_orientation_source(arm, T_tcp_sensor[:3, :3]))
            ft_expert.connect()
            stack.callback(ft_expert.close)
            expert = build_expert(task, sim, arm, ft_expert, push, self.expert_config, rng, T_tcp_sensor[:3, :3])

            ended: list[str] = []

            def monitor(clock: Clock) -> None:
                if expert.finished:
                    ended.append("expert_finished")
                elif task.failed(sim):
                    ended.append("task_failed")
                elif sim.time >= cfg.max_seconds - 1e-9:
                    ended.append("time_limit")
                elif ctl.latch.latched:
                    ended.append(f"fault:{ctl.latch.fault.kind}")

            comps: list[Component] = [expert]
            recorder = None
            if episode is not None:
                recorder = StreamRecorder(arm, ft, episode, loop.period)
                comps.append(recorder)
                comps += [CameraRecorder(cam, episode, 1.0 / cfg.camera_fps, cam.config.camera) for cam in cams]
            comps += [loop.component(), FunctionComponent("monitor", 0.05, monitor)]
            VirtualTimeExecutor(comps, clock).run_until(cfg.max_seconds + 1.0, stop=lambda: bool(ended))

            metrics = task.metrics(sim)
            success = bool(metrics.success)
            numbers = _metric_floats(metrics)
            fault = ctl.latch.fault
            controller = {"mode": ctl.mode.value, "fault": None if fault is None else f"{fault.kind}: {fault.message}",
                          "cycles": loop.cycles, "overruns": loop.overruns,
                          "targets_dropped": ctl.buffer.stats.dropped_past + ctl.buffer.stats.dropped_out_of_order}
            result = EpisodeResult(task=task.name, seed=seed, placement=placement.to_json(), success=success,
                                   metrics=numbers, termination=ended[0] if ended else "time_limit",
                                   sim_seconds=sim.time, wall_seconds=0.0,
                                   counts=dict(episode.counts) if episode is not None else {},
                                   expert=expert.summary(), controller=controller)
            if episode is not None:
                episode.meta = episode.meta.model_copy(update={"notes": {
                    **episode.meta.notes, "termination": result.termination, "expert": result.expert,
                    "controller": controller, "sim_seconds": result.sim_seconds}})
                episode.set_result(success=success, **numbers)
        result.wall_seconds = time.perf_counter() - wall0
        return result
