"""EpisodeSpec: everything that determines one evaluation episode (pydantic, picklable for worker processes).

An episode is fixed by (task, placement index, method, seed) plus the settings below;
the same spec gives the same metrics and the same waypoints (virtual time, seeded noise,
seeded sensor noise, fresh simulation per episode).
"""

from __future__ import annotations

from pathlib import Path

from pydantic import BaseModel, Field, field_validator, model_validator

from controllers.config import ControllerConfig, QPConfig
from drivers.mujoco.tasks import TASKS
from drivers.mujoco.tasks.base import EVAL_COUNT
from policies.evaluation.methods import METHODS
from policies.planners.bundle import PolicyBundleConfig
from policies.planners.config import PlannerConfig

#: the controller used in evaluation: the defaults, except that the QP's wall-clock time
#: limit is raised to its maximum so a loaded machine cannot cut solves short (only
#: ``max_iter`` ends a solve, which keeps episodes reproducible)
EVAL_CONTROLLER = ControllerConfig(qp=QPConfig(time_limit=0.01))


class SceneOptions(BaseModel):
    """The simulated sensors of an episode: camera (name, pixels) and F/T noise (N, N m, Gaussian std)."""

    model_config = {"extra": "forbid", "frozen": True}

    camera: str = "scene_camera"
    width: int = Field(320, gt=0, le=1280)
    height: int = Field(240, gt=0, le=960)
    ft_noise_force_std: float = Field(0.05, ge=0)
    ft_noise_torque_std: float = Field(0.002, ge=0)

    @classmethod
    def for_vision_checkpoint(cls, path: Path | None, **options: object) -> "SceneOptions":
        """The defaults, with the camera (name, pixels) the vision checkpoint at ``path`` was trained on
        when it records one. A path without a checkpoint is left to the policy loader, which names the
        problem when the episode starts (and refuses a camera other than the recorded one)."""
        from policies.checkpoint import recorded_camera

        cam = recorded_camera(path)
        if cam is not None:
            options = {"camera": cam.name, "width": cam.width, "height": cam.height, **options}
        return cls(**options)


class EpisodeSpec(BaseModel):
    """One episode: task, evaluation placement index, method, seed and the settings that shape it.

    time_limit_s: seconds of simulated time (None: the task's own limit). torch_threads: intra-op
    threads of the process running it (1 when several episodes run in parallel on few cores).
    """

    model_config = {"extra": "forbid", "frozen": True}

    task: str
    placement: int = Field(ge=0, lt=EVAL_COUNT)
    method: str
    seed: int = Field(0, ge=0)
    time_limit_s: float | None = Field(None, gt=0)
    planner: PlannerConfig = PlannerConfig()
    bundle: PolicyBundleConfig = PolicyBundleConfig()
    joint_checkpoint: Path | None = Field(None, description="joint model directory (method 'joint')")
    scene: SceneOptions = SceneOptions()
    controller: ControllerConfig = EVAL_CONTROLLER
    torch_threads: int = Field(1, ge=1)

    @field_validator("task")
    @classmethod
    def _task(cls, v: str) -> str:
        if v not in TASKS:
            raise ValueError(f"unknown task {v!r}; valid choices: {', '.join(sorted(TASKS))}")
        return v

    @field_validator("method")
    @classmethod
    def _method(cls, v: str) -> str:
        if v not in METHODS:
            raise ValueError(f"unknown policy {v!r}; valid choices: {', '.join(METHODS)}")
        return v

    @model_validator(mode="after")
    def _joint(self) -> "EpisodeSpec":
        if METHODS[self.method].needs_joint and self.joint_checkpoint is None:
            raise ValueError(f"policy {self.method!r} needs a joint checkpoint (--joint-checkpoint)")
        return self

    @property
    def key(self) -> str:
        """A short unique name of the episode within a run: ``task/method/p07``."""
        return f"{self.task}/{self.method}/p{self.placement:02d}"
