"""``lag-hw run`` on a task: the task's scene, the 1 kHz loop, the planner in its own process, the task's metrics.

The default of ``lag-hw run --backend mujoco``: task ``flip``, planner ``lag``, the shipped
checkpoints ``checkpoints/<task>/{vision,force}`` (found like ``lag-hw eval`` finds them,
:func:`policies.evaluation.checkpoints.default_checkpoints`), evaluation placement 0, for
the task's episode time limit of wall time.

Pieces reused, not rebuilt: the task and its scene come from the task registry
(:func:`drivers.mujoco.tasks.make_task`, ``Task.arm_config``, ``evaluation_placements``); the
sensors are those of an evaluation episode (:class:`policies.evaluation.spec.SceneOptions`:
camera name and pixels, F/T noise); the run itself is a
:class:`~policies.planners.process.PlannerRun` with a :class:`TaskEpisode` plugged in.

:class:`TaskEpisode` is the task's side, in the loop's process (the planner process only
sees sensors): it places the objects before the loop starts, runs ``task.update`` after
every control period (a step listener, in the loop thread), checks for success or failure
every ``DONE_CHECK_PERIOD_S`` (which ends the run early) and reads the privileged metrics
when the loop stopped.

The planner's camera renders a mirror of the loop's simulation that receives joint positions,
mocap poses and geom colours (:mod:`controllers.ipc_sensors`), so the vision policy sees what the
task changes in the loop's model (Polish Curve's erased cells), as in ``lag-hw eval``.
"""

from __future__ import annotations

import itertools
import math
import os
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from lag_hw.config import DeviceSpec, SystemConfig
from lag_hw.errors import ConfigurationError
from policies.evaluation.checkpoints import CHECKPOINTS_DIR, CheckpointSet, default_checkpoints, with_overrides

#: ``--task`` value that runs without a task (the empty scene: scripted circle, or a planner)
NO_TASK = "none"
#: s between two success / failure checks while the loop runs (the evaluation monitor's 50 Hz)
DONE_CHECK_PERIOD_S = 0.02

_sim_names = itertools.count()


def task_names() -> tuple[str, ...]:
    """Valid ``--task`` values: the registered tasks, then ``none``."""
    from drivers.mujoco.tasks import list_tasks

    return (*list_tasks(), NO_TASK)


def check_task_name(name: str) -> None:
    if name not in task_names():
        raise ConfigurationError.unknown_name("task", name, task_names())


def resolve_checkpoints(task: str, vision: Path | None = None, force: Path | None = None,
                        root: Path = CHECKPOINTS_DIR) -> CheckpointSet:
    """The task's vision and force checkpoint directories (explicit paths override the shipped ones).

    Raises ConfigurationError naming the missing directory and how to get it: a task run
    with random weights would look like a working policy that fails, so it is refused.
    """
    found = with_overrides(default_checkpoints(task, root), vision=vision, force=force)
    missing = found.untrained
    if missing:
        dirs = ", ".join(str(root / task / kind) for kind in missing)
        flags = " / ".join(f"--{kind}-checkpoint DIR" for kind in missing)
        raise ConfigurationError(
            f"the {task} task runs trained policies, but the checkpoint directory {dirs} is missing; "
            f"get it as {root / 'README.md'} describes (lag-hw collect + lag-hw train, then copy the policy "
            f"directories there), pass {flags}, or run without a task: --task {NO_TASK}")
    return found


def task_system_config(config: SystemConfig, task, seed: int, camera_fps: float, scene=None) -> SystemConfig:
    """``config`` with its MuJoCo devices on a fresh simulation of the task's scene.

    The arm loads ``task.scene_xml`` (the controller still gets the arm-only model), the F/T
    noise and the camera (name, pixels) are those of an evaluation episode (``scene``:
    :class:`~policies.evaluation.spec.SceneOptions`, default its defaults); other options of
    ``config`` are kept.
    """
    from lag_hw.cli.sim_session import check_backend
    from policies.evaluation.spec import SceneOptions

    check_backend(config)
    sc = scene if scene is not None else SceneOptions()
    name = f"task-{task.name}-{os.getpid()}-{next(_sim_names)}"
    arm_cfg = task.arm_config(sim=name)
    overlays = {
        "arm": {"sim": name, "model": arm_cfg.model, "arm_model": arm_cfg.arm_model},
        "ft": {"sim": name, "noise_force_std": sc.ft_noise_force_std, "noise_torque_std": sc.ft_noise_torque_std,
               "seed": seed},
        "camera": {"sim": name, "camera": sc.camera, "width": sc.width, "height": sc.height, "fps": camera_fps},
    }
    robot = config.robot
    update = {kind: DeviceSpec(driver="mujoco", options={**getattr(robot, kind).options, **opts})
              for kind, opts in overlays.items() if getattr(robot, kind) is not None}
    try:
        new_robot = type(robot).model_validate({**robot.model_dump(), **{k: v.model_dump() for k, v in update.items()}})
    except ValueError as exc:
        raise ConfigurationError(f"the {task.name} task scene does not fit the robot config: {exc}") from None
    return config.model_copy(update={"robot": new_robot})


class TaskEpisode:
    """One episode of ``task`` from evaluation placement ``placement``, run for up to ``seconds`` of wall time.

    A :class:`~policies.planners.process.SceneEpisode`: ``setup`` places the objects and
    attaches ``task.update``; ``finished`` (success or failure) ends the run early;
    ``finish`` takes the final metrics and detaches. ``report()``: the JSON-ready result.
    """

    def __init__(self, task, placement: int, seconds: float) -> None:
        placements = task.evaluation_placements()
        if not 0 <= placement < len(placements):
            raise ConfigurationError(f"placement must be an evaluation placement index 0..{len(placements) - 1}, "
                                     f"got {placement}")
        self.task, self.index, self.placement, self.seconds = task, placement, placements[placement], seconds
        self._sim = None
        self._t0 = 0.0
        self._next_check = 0.0
        self.stopped_early: str | None = None  # "success" or "failure" when the done check ended the run
        self._report: dict | None = None

    def setup(self, sim) -> None:
        self.task.apply(sim, self.placement)
        self.task.attach(sim)
        self._sim, self._t0 = sim, sim.time

    def finished(self) -> bool:
        now = time.monotonic()
        if self._sim is None or now < self._next_check:
            return False
        self._next_check = now + DONE_CHECK_PERIOD_S
        with self._sim.lock:  # the loop thread steps (and updates the task) under the same lock
            if self.task.metrics(self._sim).success:
                self.stopped_early = "success"
            elif self.task.failed(self._sim):
                self.stopped_early = "failure"
        return self.stopped_early is not None

    def finish(self, sim) -> None:
        if self._report is not None or self._sim is None:
            return
        with sim.lock:
            metrics, failed = self.task.metrics(sim), self.task.failed(sim)
            objects = {n: [round(float(x), 4) for x in sim.body_transform(n)[:3, 3]] for n in self.task.objects}
            sim_time = sim.time - self._t0
        self.task.detach(sim)
        self._report = self._build_report(metrics, failed, objects, sim_time)

    def _build_report(self, metrics, failed: bool, objects: dict, sim_time: float) -> dict:
        from policies.evaluation.results import TASK_COLUMNS

        values = {k: _plain(v) for k, v in metrics.as_dict().items()}
        columns = {col: values[key] for col, key in TASK_COLUMNS.get(self.task.name, ())}
        ended = "success" if metrics.success else "failure" if failed else "time_limit"
        return {"name": self.task.name, "placement": self.index, "placement_poses": self.placement.to_json(),
                "metrics": columns, "success": bool(metrics.success), "ended": ended,
                "stopped_early": self.stopped_early is not None, "time_limit_s": self.seconds,
                "sim_time_s": round(sim_time, 3),
                "objects_final_position_m": objects, "all_metrics": values}

    def report(self) -> dict:
        if self._report is None:
            raise RuntimeError("the episode has not finished (no run, or the run failed before the loop stopped)")
        return self._report


def run_task(system_config: SystemConfig, task_name: str, planner_name: str = "lag", placement: int = 0,
             seconds: float | None = None, seed: int = 0, vision_checkpoint: Path | None = None,
             force_checkpoint: Path | None = None, ft_source: str = "sim", video: Path | None = None, *,
             task_options: Mapping[str, Any] | None = None, scene=None, planner_config=None, bundle_config=None,
             controller_config=None, checkpoints: bool = True, checkpoints_root: Path = CHECKPOINTS_DIR) -> dict:
    """Run planner ``planner_name`` on task ``task_name`` in wall clock; the planner run's summary plus ``task``.

    ``seconds``: wall time (None: the task's episode time limit); the run ends early once the
    task succeeded or failed. ``task_options``: the task's config (e.g. its thresholds);
    ``scene``: the sensors (:class:`~policies.evaluation.spec.SceneOptions`, default: as in
    evaluation). Checkpoints: the given ones, else the task's shipped ones under
    ``checkpoints_root``; ``checkpoints=False`` runs the random weights of ``bundle_config``
    instead (tests, latency studies). Raises ConfigurationError for unknown names, a bad
    placement, missing checkpoints; PlannerProcessError if the planner fails.
    """
    from drivers.mujoco.tasks import make_task
    from policies.planners.bundle import PolicyBundleConfig
    from policies.planners.config import PlannerConfig
    from policies.planners.process import PlannerRun

    check_task_name(task_name)
    if task_name == NO_TASK:
        raise ConfigurationError(f"run_task needs a task; valid: {', '.join(task_names()[:-1])}")
    task = make_task(task_name, task_options)
    if seconds is None:
        seconds = task.config.max_duration_s
    episode = TaskEpisode(task, placement, seconds)
    if not (seconds > 0 and math.isfinite(seconds)):
        raise ConfigurationError(f"duration must be a positive number of seconds, got {seconds}")
    if checkpoints:
        found = resolve_checkpoints(task_name, vision_checkpoint, force_checkpoint, checkpoints_root)
        vision_checkpoint, force_checkpoint = found.vision, found.force
    planner_config = planner_config or PlannerConfig()
    if scene is None:
        from policies.evaluation.spec import SceneOptions

        scene = SceneOptions.for_vision_checkpoint(vision_checkpoint)  # the camera the policy was trained on
    config = task_system_config(system_config, task, seed, camera_fps=planner_config.camera_hz, scene=scene)
    run = PlannerRun(config, planner_name, seconds, seed, vision_checkpoint, force_checkpoint, ft_source, video,
                     planner_config=planner_config, bundle_config=bundle_config or PolicyBundleConfig(),
                     controller_config=controller_config, episode=episode)
    with run:
        run.start()
        summary = run.wait().as_dict()
    summary["task"] = episode.report()
    return summary


def _plain(v: object) -> bool | int | float:
    """A metric value as a JSON scalar (numpy scalars included)."""
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    return round(float(v), 6)  # type: ignore[arg-type]
