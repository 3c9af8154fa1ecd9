"""One evaluation episode in virtual time: task scene + 1 kHz impedance control + a planner.

Components on one :class:`~lag_hw.executors.VirtualTimeExecutor` (in this order, so
that at equal times each sees what the previous ones did):

1. the :class:`~controllers.loop.ControlLoop` component (1 kHz): reads the arm, steps the
   impedance controller, commands torque; the MuJoCo arm is in lockstep, so each tick
   advances physics by one control period and the task's ``update`` runs after it;
2. the planner's recorder and workers at the rates of ``PlannerConfig`` (paper: vision
   2 Hz, force 25 Hz, sync 5 Hz), each worker's output delayed by its configured latency;
   waypoints go through a :class:`~policies.planners.TrajectorySink` into the controller;
3. the :class:`~policies.evaluation.monitor.EpisodeMonitor` (50 Hz): F/T + TCP trace and
   the task's done check (success, failure or time limit) that ends the episode.

Every episode gets a fresh simulation (its own name), so nothing carries over. The
virtual clock starts at the simulation time, so the devices' timestamps (simulation
time) and the executor's clock agree.
"""

from __future__ import annotations

import contextlib
import itertools
import os
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from policies.evaluation.monitor import EpisodeMonitor, Trace
from policies.evaluation.results import EpisodeResult, WorkerRates
from policies.evaluation.spec import EpisodeSpec

_sim_names = itertools.count()
_bundles: dict[str, object] = {}

#: monitor period (s): trace sampling and done checks
MONITOR_PERIOD = 0.02
#: frame rate (Hz of simulated time) of rollout videos
VIDEO_FPS = 20.0


def resolve_policies(spec: EpisodeSpec):
    """(PolicyBundle, PlannerConfig) of the spec: the joint model's branches for method 'joint'.

    Bundles are cached per process (loading and freezing the networks costs about a second).
    """
    from policies.evaluation.methods import METHODS
    from policies.planners import load_bundle

    method = METHODS[spec.method]
    bundle_cfg, planner = spec.bundle, spec.planner.model_copy(update={"name": method.planner, "seed": spec.seed})
    if method.needs_joint:
        from policies.training.joint import joint_bundle_config, read_joint

        joint = read_joint(spec.joint_checkpoint)
        bundle_cfg = joint_bundle_config(spec.joint_checkpoint, **bundle_cfg.model_dump(
            exclude={"vision_checkpoint", "force_checkpoint"}))
        planner = planner.model_copy(update={"fusion": joint.fusion})
    key = bundle_cfg.model_dump_json()
    if key not in _bundles:
        _bundles[key] = reusing_composers(load_bundle(bundle_cfg))
    return _bundles[key], planner


def reusing_composers(bundle):
    """The same bundle, whose ``composer(fusion)`` builds (and freezes) each fusion setting once.

    A LagComposer keeps no state between queries (the noise comes from each query's
    generator), so episodes may share it; freezing the two UNets costs seconds.
    """
    from dataclasses import field, fields, make_dataclass

    from policies.composer import FusionConfig
    from policies.planners import PolicyBundle

    def composer(self, fusion: FusionConfig = FusionConfig()):
        key = fusion.model_dump_json()
        if key not in self._composers:
            self._composers[key] = PolicyBundle.composer(self, fusion)
        return self._composers[key]

    cls = make_dataclass("ReusedComposerBundle", [("_composers", dict, field(default_factory=dict, repr=False))],
                         bases=(PolicyBundle,), frozen=True, namespace={"composer": composer})
    return cls(**{f.name: getattr(bundle, f.name) for f in fields(bundle)})


def run_episode(spec: EpisodeSpec, video: Path | None = None) -> tuple[EpisodeResult, Trace]:
    """Run one episode; returns its result and the monitor's trace.

    ``video``: an .mp4 path; the simulation state is recorded at ``VIDEO_FPS`` during the
    episode and rendered with the F/T trace after it (not counted in ``wall_time_s``).
    """
    import torch

    import drivers.mujoco  # noqa: F401  (MUJOCO_GL before mujoco)
    from controllers.controller import ImpedanceController
    from controllers.loop import ControlLoop
    from controllers.model import RobotModel
    from drivers.mujoco.arm import MujocoArm
    from drivers.mujoco.camera import MujocoCamera
    from drivers.mujoco.config import MujocoCameraConfig, MujocoForceTorqueConfig
    from drivers.mujoco.ft import MujocoForceTorque
    from drivers.mujoco.tasks import make_task
    from drivers.mujoco.video import StateRecorder, check_video_path
    from lag_hw.clock import VirtualClock
    from lag_hw.executors import VirtualTimeExecutor
    from policies.evaluation.methods import METHODS
    from policies.planners import Observations, TrajectorySink, build_planner

    wall0 = time.perf_counter()
    torch.set_num_threads(spec.torch_threads)
    bundle, planner_cfg = resolve_policies(spec)
    sc = spec.scene
    bundle.check_camera(sc.camera, sc.width, sc.height)
    task_options = {} if spec.time_limit_s is None else {"max_duration_s": spec.time_limit_s}
    task = make_task(spec.task, task_options)
    placement = task.evaluation_placements()[spec.placement]
    name = f"eval-{os.getpid()}-{next(_sim_names)}"
    arm = MujocoArm(task.arm_config(sim=name))
    ft = MujocoForceTorque(MujocoForceTorqueConfig(sim=name, noise_force_std=sc.ft_noise_force_std,
                                                   noise_torque_std=sc.ft_noise_torque_std, seed=spec.seed))
    camera = MujocoCamera(MujocoCameraConfig(sim=name, camera=sc.camera, width=sc.width, height=sc.height,
                                             fps=planner_cfg.camera_hz))
    with contextlib.ExitStack() as stack:
        for device in (arm, ft, camera):
            device.connect()
            stack.callback(device.close)
        sim = arm.sim
        task.apply(sim, placement)
        arm.step()  # one period at the holding torque: every sensor has a first sample
        task.attach(sim)
        stack.callback(task.detach, sim)
        recorder = None
        if video is not None:
            check_video_path(video)
            recorder = stack.enter_context(StateRecorder(sim, fps=VIDEO_FPS))

        clock = VirtualClock(start=sim.time)
        d = arm.description
        model = RobotModel(Path(d.model_path), d.joint_names, d.tcp_frame, d.ft_frame)
        controller = ImpedanceController(model, d, spec.controller, expects_ft=True)
        loop = ControlLoop(arm, controller, ft=ft, clock=clock)
        loop.start_controller()
        sink = TrajectorySink(None, clock, push_chunk=controller.push_chunk)
        delivered = [0]

        def counting_sink(waypoints) -> None:
            delivered[0] += len(waypoints)
            sink(waypoints)

        planner = build_planner(None, planner_cfg, bundle, Observations(arm, ft, camera), counting_sink)
        monitor = EpisodeMonitor(arm, ft, done=lambda: task.done(sim), mode=lambda: controller.mode.value,
                                 period=MONITOR_PERIOD)
        executor = VirtualTimeExecutor([loop.component(), *planner.components, monitor], clock)
        t0 = clock.now()
        executor.run_until(t0 + task.config.max_duration_s, stop=lambda: monitor.finished)
        sim_time = clock.now() - t0

        metrics = task.metrics(sim)
        if metrics.success:
            ended = "success"
        elif task.failed(sim):
            ended = "failure"
        else:
            ended = "time_limit"
        wall_time = time.perf_counter() - wall0
        if recorder is not None:
            from policies.evaluation.video import write_episode_video

            write_episode_video(sim, recorder.states, monitor.trace, video, camera=sc.camera, fps=VIDEO_FPS,
                                title=f"{spec.method} on {spec.task}, placement {spec.placement}, "
                                      f"{metrics_line(metrics.as_dict())}")
    fault = controller.latch.fault
    workers = {}
    for w in planner.workers:
        counters = {k: v for k, v in asdict(w.stats).items() if isinstance(v, int)}
        workers[w.name] = WorkerRates(query_hz=_rate(w.stats.queries, sim_time),
                                      delivered_hz=_rate(w.stats.delivered, sim_time),
                                      counters=counters, last_error=w.stats.last_error)
    result = EpisodeResult(
        task=spec.task, method=spec.method, placement=spec.placement, seed=spec.seed,
        metrics={k: _plain(v) for k, v in metrics.as_dict().items()}, ended=ended,
        sim_time_s=round(sim_time, 6), wall_time_s=round(wall_time, 3), workers=workers,
        waypoints_delivered=delivered[0], waypoints_pushed=sink.stats.pushed, sink=asdict(sink.stats),
        controller_mode=controller.mode.value,
        controller_fault=None if fault is None else f"{fault.kind}: {fault.message}",
        controller=asdict(controller.stats), inference_hz=METHODS[spec.method].inference_hz(planner_cfg),
        video=None if video is None else str(video))
    return result, monitor.trace


def metrics_line(metrics: dict[str, bool | int | float]) -> str:
    """``push=True flip=0.5`` style summary of the task's table metrics."""
    from policies.evaluation.results import TASK_COLUMNS

    keys = [k for cols in TASK_COLUMNS.values() for _, k in cols if k in metrics]
    return " ".join(f"{k}={metrics[k]}" for k in dict.fromkeys(keys))


def _rate(count: int, seconds: float) -> float:
    return round(count / seconds, 3) if seconds > 0 else 0.0


def _plain(v: object) -> bool | int | float:
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    return float(v)  # type: ignore[arg-type]
