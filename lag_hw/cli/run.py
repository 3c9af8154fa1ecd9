"""``lag-hw run``: the main job. The simulated robot under the 1 kHz impedance controller.

This module only parses arguments; the wiring lives in :mod:`policies.planners.task_run`
(the default: a task scene, the planner in its own process, the task's metrics),
:mod:`lag_hw.cli.sim_session` (``--task none``, no policy) and :mod:`policies.planners.process`
(``--task none --policy NAME``), all imported when the command runs so ``--help`` stays light.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from lag_hw.errors import ConfigurationError

BACKENDS = ("mujoco",)
FT_SOURCES = ("sim", "can")
#: the defaults of a plain ``lag-hw run``
DEFAULT_TASK, DEFAULT_POLICY, NO_TASK = "flip", "lag", "none"
#: s of wall time of a ``--task none`` run without --duration
NO_TASK_DURATION_S = 10.0


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run", help="run the simulated robot under the 1 kHz controller and print a summary",
        description="Run the robot. With --backend mujoco the simulated arm is driven by the Cartesian impedance "
                    "controller in its 1 kHz thread (wall clock). By default (no other argument) it runs a task: "
                    f"--task {DEFAULT_TASK} --policy {DEFAULT_POLICY} with the shipped checkpoints "
                    "checkpoints/<task>/{vision,force}, from evaluation placement 0, for the task's episode time "
                    "limit or until the task succeeds; the LAG-Fusion planner runs in its own process above the loop "
                    "and the task's metrics (Flip: Push/Flip, Polish Curve: Contact/Score) are computed from the "
                    f"simulation. --task {NO_TASK} runs the empty scene: a scripted circle, or with --policy NAME "
                    "a planner (random weights unless checkpoints are given). Prints loop timing (cycles, "
                    "overruns, wake lateness, compute), F/T range, the planner's query rates and a 'task:' section.")
    p.add_argument("--backend", default="mujoco", help=f"robot backend; valid: {', '.join(BACKENDS)} (default mujoco)")
    p.add_argument("--task", default=DEFAULT_TASK,
                   help=f"task to run: a registered task (flip, polish_curve) or '{NO_TASK}' for the empty scene "
                        f"(default {DEFAULT_TASK})")
    p.add_argument("--placement", type=int, default=0, metavar="N",
                   help="evaluation placement of the task's objects, 0..19 (default 0)")
    p.add_argument("--duration", type=float, default=None,
                   help="seconds of wall time to run (default: the task's episode time limit; 10 with --task none)")
    p.add_argument("--config", type=Path, default=None, help="system config YAML (default: the simulated robot)")
    p.add_argument("--seed", type=int, default=None, help="random seed (overrides the config's seed)")
    p.add_argument("--video", type=Path, default=None, metavar="OUT.mp4",
                   help="write an mp4 of the run from the scene camera (rendered after the run, 20 fps)")
    p.add_argument("--ft", default="sim",
                   help=f"F/T source; valid: {', '.join(FT_SOURCES)}. 'can' sends the simulated wrench through the "
                        "ATI Net CAN emulator and the ati_netcan driver on a virtual CAN bus")
    p.add_argument("--policy", default=None, metavar="NAME",
                   help="run a planner above the controller: lag, sync, vision_only, force_only, lag_no_rebase, "
                        f"lag_const_weights (default {DEFAULT_POLICY} with a task; with --task {NO_TASK}: none, "
                        "the scripted circle, and random weights unless checkpoints are given)")
    p.add_argument("--vision-checkpoint", type=Path, default=None,
                   help="vision policy checkpoint directory (default with a task: checkpoints/<task>/vision)")
    p.add_argument("--force-checkpoint", type=Path, default=None,
                   help="force policy checkpoint directory (default with a task: checkpoints/<task>/force)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.backend not in BACKENDS:
        raise ConfigurationError.unknown_name("backend", args.backend, BACKENDS)
    if args.ft not in FT_SOURCES:
        raise ConfigurationError.unknown_name("F/T source", args.ft, FT_SOURCES)
    if args.duration is not None and not (args.duration > 0 and math.isfinite(args.duration)):
        raise ConfigurationError(f"duration must be a positive number of seconds, got {args.duration}")
    if args.policy is not None:
        from policies.planners.config import PLANNER_NAMES

        if args.policy not in PLANNER_NAMES:
            raise ConfigurationError.unknown_name("policy", args.policy, PLANNER_NAMES)
    if args.task != NO_TASK:
        from policies.planners.task_run import check_task_name

        check_task_name(args.task)
    from lag_hw.config import load_config

    config = load_config(args.config)
    if args.seed is not None:
        config = config.model_copy(update={"seed": args.seed})
    policy = args.policy
    if args.task != NO_TASK:
        from policies.planners.task_run import run_task

        policy = policy or DEFAULT_POLICY
        summary = run_task(config, args.task, policy, placement=args.placement, seconds=args.duration,
                           seed=config.seed, vision_checkpoint=args.vision_checkpoint,
                           force_checkpoint=args.force_checkpoint, ft_source=args.ft, video=args.video)
    elif policy is None:
        from lag_hw.cli.sim_session import run_controlled

        summary = run_controlled(config, duration=args.duration or NO_TASK_DURATION_S, ft_source=args.ft, video=args.video)
    else:
        from policies.planners.process import run_with_planner

        summary = run_with_planner(config, policy, seconds=args.duration or NO_TASK_DURATION_S, seed=config.seed,
                                   vision_checkpoint=args.vision_checkpoint, force_checkpoint=args.force_checkpoint,
                                   ft_source=args.ft, video=args.video)
    if args.json:
        print(json.dumps(summary))
    else:
        head = f"lag-hw run --backend {args.backend}"
        if args.task != NO_TASK:
            head += f" --task {args.task} --placement {args.placement}"
        print(head + (f" --policy {policy}" if policy else "") + ": done")
        print(format_summary(summary))
    return 0


def format_summary(summary: dict, indent: str = "  ") -> str:
    """Human-readable nested summary, one 'key: value' per line."""
    lines: list[str] = []

    def walk(d: dict, depth: int) -> None:
        for k, v in d.items():
            if isinstance(v, dict):
                lines.append(f"{indent * depth}{k}:")
                walk(v, depth + 1)
            else:
                lines.append(f"{indent * depth}{k}: {v}")

    walk(summary, 1)
    return "\n".join(lines)
