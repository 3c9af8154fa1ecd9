"""``lag-hw run``: the main job. The simulated robot under the 1 kHz impedance controller.

This module only parses arguments; the wiring lives in :mod:`lag_hw.cli.sim_session`
(no policy) and :mod:`policies.planners.process` (``--policy``: the planner in its own
process above the loop), both imported when the command runs so ``--help`` stays light.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from lag_hw.errors import ConfigurationError

BACKENDS = ("mujoco",)
FT_SOURCES = ("sim", "can")


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run", help="run the simulated robot under the 1 kHz controller and print a summary",
        description="Run the robot. With --backend mujoco the simulated arm is driven by the Cartesian impedance "
                    "controller in its 1 kHz thread (wall clock). Without --policy it tracks a scripted circle; with "
                    "--policy NAME the LAG-Fusion planner (or a baseline) runs in its own process above the loop. "
                    "Prints loop timing (cycles, overruns, wake lateness, compute), tracking, F/T range and, with "
                    "--policy, the planner's query rates.")
    p.add_argument("--backend", default="mujoco", help=f"robot backend; valid: {', '.join(BACKENDS)} (default mujoco)")
    p.add_argument("--duration", type=float, default=10.0, help="seconds of wall time to run (default 10)")
    p.add_argument("--config", type=Path, default=None, help="system config YAML (default: the simulated robot)")
    p.add_argument("--seed", type=int, default=None, help="random seed (overrides the config's seed)")
    p.add_argument("--video", type=Path, default=None, metavar="OUT.mp4",
                   help="write an mp4 of the run from the scene camera (rendered after the run, 20 fps)")
    p.add_argument("--ft", default="sim",
                   help=f"F/T source; valid: {', '.join(FT_SOURCES)}. 'can' sends the simulated wrench through the "
                        "ATI Net CAN emulator and the ati_netcan driver on a virtual CAN bus")
    p.add_argument("--policy", default=None, metavar="NAME",
                   help="run a planner above the controller: lag, sync, vision_only, force_only, lag_no_rebase, "
                        "lag_const_weights (random weights unless checkpoints are given)")
    p.add_argument("--vision-checkpoint", type=Path, default=None, help="vision policy checkpoint directory")
    p.add_argument("--force-checkpoint", type=Path, default=None, help="force policy checkpoint directory")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.backend not in BACKENDS:
        raise ConfigurationError.unknown_name("backend", args.backend, BACKENDS)
    if args.ft not in FT_SOURCES:
        raise ConfigurationError.unknown_name("F/T source", args.ft, FT_SOURCES)
    from lag_hw.config import load_config

    config = load_config(args.config)
    if args.seed is not None:
        config = config.model_copy(update={"seed": args.seed})
    if args.policy is None:
        from lag_hw.cli.sim_session import run_controlled

        summary = run_controlled(config, duration=args.duration, ft_source=args.ft, video=args.video)
    else:
        from policies.planners.config import PLANNER_NAMES

        if args.policy not in PLANNER_NAMES:
            raise ConfigurationError.unknown_name("policy", args.policy, PLANNER_NAMES)
        from policies.planners.process import run_with_planner

        summary = run_with_planner(config, args.policy, seconds=args.duration, seed=config.seed,
                                   vision_checkpoint=args.vision_checkpoint, force_checkpoint=args.force_checkpoint,
                                   ft_source=args.ft, video=args.video)
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"lag-hw run --backend {args.backend}" + (f" --policy {args.policy}" if args.policy else "") + ": done")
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
