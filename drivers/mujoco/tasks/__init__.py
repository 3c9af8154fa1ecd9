"""Contact-rich simulation tasks of the paper (Sec. 4): Flip and Polish Curve.

Modules:
    placement  typed randomized placements, regions, seed streams, JSON files (no MuJoCo)
    base       the Task base: scene, placements, evaluation set, episode state, metrics
    contacts   privileged contact queries (normal forces, geom distances)
    flip       FlipTask: push a box to a fixed target block, then tip it over the block
    polish     PolishCurveTask: erase a marked strip on a curved surface by pressing along it
    generate   ``python -m drivers.mujoco.tasks.generate``: write the evaluation placement files

Assets (``assets/``): ``workcell.xml`` (arm + table + cameras, shared), ``flip.xml``,
``polish_curve.xml``, and the committed evaluation placements ``<task>_eval.json``.

Tasks are found by name: :func:`make_task`, :func:`list_tasks`. Importing this
package does not import MuJoCo (the task modules load on first use).
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from lag_hw.errors import ConfigurationError

if TYPE_CHECKING:
    from drivers.mujoco.tasks.base import Task, TaskConfig

#: task name -> "module:Class"
TASKS: dict[str, str] = {
    "flip": "drivers.mujoco.tasks.flip:FlipTask",
    "polish_curve": "drivers.mujoco.tasks.polish:PolishCurveTask",
}


def list_tasks() -> list[str]:
    """The names of the registered tasks, sorted."""
    return sorted(TASKS)


def task_class(name: str) -> type[Task]:
    """The Task class registered under ``name``; ConfigurationError listing the valid names."""
    if name not in TASKS:
        raise ConfigurationError.unknown_name("task", name, TASKS)
    module, cls = TASKS[name].split(":")
    return getattr(importlib.import_module(module), cls)


def make_task(name: str, config: TaskConfig | Mapping[str, Any] | None = None) -> Task:
    """A task by name, with its typed config (a config model, a mapping validated into one, or defaults)."""
    return task_class(name)(config)


__all__ = ["TASKS", "list_tasks", "make_task", "task_class"]
