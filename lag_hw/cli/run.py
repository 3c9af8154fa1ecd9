"""``lag-hw run``: run the robot. Today: the MuJoCo simulation with a scripted hold-and-move demo.

This module only parses arguments; the demo lives in ``drivers.mujoco.demo``
(imported when the command runs, so ``lag-hw --help`` stays light).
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
        "run", help="run the (simulated) robot and print a summary",
        description="Run the robot. With --backend mujoco the simulated arm holds its pose under gravity "
                    "compensation (joint PD) while tracking a short scripted motion, then prints duration, "
                    "simulated time, real-time factor and the F/T force range.")
    p.add_argument("--backend", default="mujoco", help=f"robot backend; valid: {', '.join(BACKENDS)} (default mujoco)")
    p.add_argument("--duration", type=float, default=10.0, help="simulated seconds to run (default 10)")
    p.add_argument("--config", type=Path, default=None, help="system config YAML (default: the simulated robot)")
    p.add_argument("--seed", type=int, default=None, help="random seed (overrides the config's seed)")
    p.add_argument("--video", type=Path, default=None, metavar="OUT.mp4",
                   help="write an mp4 rendered from the configured camera (default scene_camera)")
    p.add_argument("--realtime", action="store_true", help="pace the loop to the wall clock (default: as fast as possible)")
    p.add_argument("--ft", default="sim", help=f"F/T source; valid: {', '.join(FT_SOURCES)} (can: not available yet)")
    p.add_argument("--policy", default=None, metavar="NAME", help="policy to run (not available yet)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.backend not in BACKENDS:
        raise ConfigurationError.unknown_name("backend", args.backend, BACKENDS)
    if args.ft not in FT_SOURCES:
        raise ConfigurationError.unknown_name("F/T source", args.ft, FT_SOURCES)
    if args.ft == "can":
        raise ConfigurationError("--ft can is not available yet in 'lag-hw run'; use --ft sim")
    if args.policy is not None:
        raise ConfigurationError(f"--policy {args.policy} is not available yet in 'lag-hw run' "
                                 "(the policy stack is not wired in); run without --policy")
    from lag_hw.config import load_config

    config = load_config(args.config)
    if args.seed is not None:
        config = config.model_copy(update={"seed": args.seed})
    from drivers.mujoco.demo import run_demo

    summary = run_demo(config, duration=args.duration, video=args.video, realtime=args.realtime)
    if args.json:
        print(json.dumps(summary.as_dict()))
    else:
        print(f"lag-hw run --backend {args.backend}: done")
        for line in summary.lines():
            print(f"  {line}")
    return 0
