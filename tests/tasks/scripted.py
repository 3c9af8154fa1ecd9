"""Scripted, privileged solutions of the tasks under the plain impedance law of ``helpers``.

They show that the scenes are solvable by the ball-tipped tool under Cartesian
impedance control (feasibility of the task design). They read object poses and
contacts from the simulator, so they are not the scripted experts for data
collection (those use the controller package and the F/T sensor).
"""

from __future__ import annotations

from drivers.mujoco.arm import MujocoArm
from drivers.mujoco.tasks.flip import FlipTask
from drivers.mujoco.tasks.polish import PolishCurveTask
from tests.tasks.helpers import TIP_RADIUS, follow, hold, impedance_torque, move_to, tcp_position

#: tcp height (m) for the low push: ball centre at 1.8 cm, below the 2 cm step's edge (cannot tip the box)
LOW_Z = 0.003
#: tcp height (m) for the flipping push: ball centre at 5.5 cm, 3.5 cm above the step's edge
HIGH_Z = 0.04


def push_low_to_target(arm: MujocoArm, task: FlipTask, speed: float = 0.08, timeout: float = 8.0) -> None:
    """Push the box through its centre along +x with the ball low, until it touches the target."""
    sim = arm.sim
    b = task.object_pose(sim, "box").position
    move_to(arm, [b[0] - 0.07, b[1], 0.12], 1.5)
    move_to(arm, [b[0] - 0.07, b[1], LOW_Z], 1.0)
    x = tcp_position(arm)[0]
    for _ in range(int(timeout / sim.control_dt)):
        b = task.object_pose(sim, "box").position
        x = min(x + speed * sim.control_dt, b[0] - 0.02)  # the target leads the ball into the box
        arm.command_torque(impedance_torque(arm, [x, b[1], LOW_Z]))
        if task.box_state(sim).touching_target:
            return


def flip_over_target(arm: MujocoArm, task: FlipTask) -> None:
    """Back off, raise the ball above the box's centre of mass, push through the step's edge, retreat."""
    sim = arm.sim
    b, xface = task.object_pose(sim, "box").position, task.target_face_x(sim)
    move_to(arm, [b[0] - 0.06, b[1], LOW_Z], 0.6)
    move_to(arm, [b[0] - 0.06, b[1], HIGH_Z], 0.6)
    move_to(arm, [xface + 0.03, b[1], HIGH_Z - 0.005], 2.5)
    move_to(arm, [xface - 0.1, b[1], 0.12], 1.5)
    hold(arm, [xface - 0.1, b[1], 0.12], 1.5)


def polish_along_curve(arm: MujocoArm, task: PolishCurveTask, press: float = 0.015, n: int = 60,
                       duration: float = 7.0) -> None:
    """Follow the crest line of the surface with the tool vertical, ``press`` m into the surface."""
    pts, normals = task.curve_path(arm.sim, n=n, phi_max=0.58)
    # vertical tool: the ball touching the surface at p has its centre at p + r n; tcp = centre - r z
    tcp_pts = pts + TIP_RADIUS * normals - [0.0, 0.0, TIP_RADIUS] - press * normals
    above = tcp_pts[0] + (press + 0.01) * normals[0]          # 1 cm off the surface
    move_to(arm, above + [0.0, 0.0, 0.07], 2.0)
    move_to(arm, above, 1.5)
    move_to(arm, tcp_pts[0], 1.0)                              # settle into contact slowly: no impact
    hold(arm, tcp_pts[0], 0.3)
    follow(arm, tcp_pts, duration)                             # about 2.5 cm/s along the arc
    move_to(arm, tcp_pts[-1] + [0.0, 0.0, 0.08], 1.0)
