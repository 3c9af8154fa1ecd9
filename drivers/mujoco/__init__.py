"""MuJoCo simulation backend: a simulated arm, F/T sensor and RGB-D camera sharing one physics.

Modules:
    config      pydantic options of the three drivers (no MuJoCo import)
    sim         MujocoSimulation (MjModel/MjData, lock, lockstep stepping) and the
                named process-level registry the devices share it through
    arm         MujocoArm (torque-controlled arm)
    ft          MujocoForceTorque (six-axis F/T at the tool flange)
    camera      MujocoCamera (offscreen RGB-D) with render (the GL thread)
    video       state recorder (step listener) and after-the-run video rendering
    tasks       contact-rich tasks (Flip, Polish Curve): scenes, placements, privileged metrics
    bench       ``lag-hw bench sim``

Assets: ``assets/panda.xml`` (the arm alone, the model for Pinocchio) and
``assets/scene.xml`` (arm + table + box + cameras, the default simulation).
"""

from __future__ import annotations

import os
from pathlib import Path

# Headless offscreen rendering. MuJoCo picks its GL backend when it is first
# imported, so this must run before any ``import mujoco`` in the process; every
# driver module imports this package first.
os.environ.setdefault("MUJOCO_GL", "egl")

ASSETS_DIR = Path(__file__).resolve().parent / "assets"
#: the default simulation: arm on a table, a box, scene and wrist cameras
SCENE_XML = ASSETS_DIR / "scene.xml"
#: the arm alone (7 joints, tool, F/T and TCP sites): the model a controller loads
ARM_XML = ASSETS_DIR / "panda.xml"

#: the Panda "ready" pose (rad), joint1..joint7
HOME_Q = (0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398)
#: Panda joint velocity limits (rad/s); also in panda.xml as the custom numeric "dq_max"
PANDA_DQ_MAX = (2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61)

__all__ = ["ARM_XML", "ASSETS_DIR", "HOME_Q", "PANDA_DQ_MAX", "SCENE_XML"]
