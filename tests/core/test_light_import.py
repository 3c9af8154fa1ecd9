"""Importing the core (and building the CLI parser) never pulls the heavy packages."""

from __future__ import annotations

import json
import subprocess
import sys

HEAVY = ("mujoco", "torch", "pinocchio", "can", "osqp", "zarr", "matplotlib")


def test_core_import_is_light():
    code = (
        "import sys, json\n"
        "import lag_hw, lag_hw.config, lag_hw.executors, lag_hw.registry, lag_hw.runtime, lag_hw.geometry\n"
        "from lag_hw.cli.main import build_parser\n"
        "build_parser()\n"
        f"print(json.dumps([m for m in {HEAVY!r} if m in sys.modules]))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert json.loads(out.stdout.strip().splitlines()[-1]) == []
