"""Test helpers: a plain Cartesian impedance law and a position IK on the raw simulation.

Independent of ``controllers/`` on purpose: the task tests check the scenes and
metrics, and that the tasks are physically solvable, not the controller.
"""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from drivers.mujoco import HOME_Q
from drivers.mujoco.arm import MujocoArm
from lag_hw.geometry import so3_log

#: tool pointing straight down (tcp z = -world z)
R_DOWN = np.diag([1.0, -1.0, -1.0])
#: radius (m) of the tool's ball tip; the tcp site is the ball's lowest point when pointing down
TIP_RADIUS = 0.015


def tcp_jacobian(arm: MujocoArm) -> NDArray[np.float64]:
    """(6, 7) world-frame Jacobian [linear; angular] of the tcp site w.r.t. the arm joints."""
    sim = arm.sim
    J = np.zeros((6, sim.model.nv))
    mujoco.mj_jacSite(sim.model, sim.data, J[:3], J[3:], sim.id_of("site", "tcp"))
    return J[:, arm._ix.dof]


def impedance_torque(arm: MujocoArm, p_des: ArrayLike, R_des: NDArray[np.float64] = R_DOWN,
                     K: float = 400.0, K_rot: float = 10.0) -> NDArray[np.float64]:
    """tau (7,) N m = J^T (K e - D v) + bias + nullspace posture pull to HOME_Q, clipped to the limits.

    e: tcp position error (clipped to 5 cm) and orientation error so3_log(R_des R^T); D = 2 sqrt(K).
    K_rot is kept low on purpose: with this law (no inertia shaping) the damping 2 sqrt(K_rot) acts on
    the light wrist, and at K_rot = 30 N m/rad it made the 1 kHz loop chatter in contact (the ball
    bounced on the surface with 30 N spikes); at 10 the contact force is steady.
    """
    sim, ix = arm.sim, arm._ix
    d, s = sim.data, sim.id_of("site", "tcp")
    J = tcp_jacobian(arm)
    e = np.concatenate([np.clip(np.asarray(p_des) - d.site_xpos[s], -0.05, 0.05),
                        so3_log(R_des @ d.site_xmat[s].reshape(3, 3).T)])
    Kv = np.array([K] * 3 + [K_rot] * 3)
    dq = d.qvel[ix.dof]
    tau = J.T @ (Kv * e - 2.0 * np.sqrt(Kv) * (J @ dq)) + arm.bias_torque()
    N = np.eye(7) - J.T @ np.linalg.pinv(J).T
    tau += N @ (5.0 * (np.asarray(HOME_Q) - d.qpos[ix.qpos]) - 1.0 * dq)
    lim = arm.description.torque_limits
    return np.clip(tau, -lim, lim)


def tcp_position(arm: MujocoArm) -> NDArray[np.float64]:
    return arm.sim.site_transform("tcp")[:3, 3].copy()


def move_to(arm: MujocoArm, p: ArrayLike, duration: float) -> None:
    """Smoothstep the impedance target from the current tcp position to p (m) over duration (s)."""
    p0, p1 = tcp_position(arm), np.asarray(p, dtype=np.float64)
    n = max(1, int(round(duration / arm.sim.control_dt)))
    for i in range(n):
        s = min(1.0, (i + 1) / (0.8 * n))
        arm.command_torque(impedance_torque(arm, p0 + s * s * (3.0 - 2.0 * s) * (p1 - p0)))


def follow(arm: MujocoArm, points: ArrayLike, duration: float) -> None:
    """Move the impedance target along points (k, 3) m at constant speed, in ``duration`` s.

    The target is continuous from the first point (unlike ``move_to``, which starts from the
    measured tcp position: in contact that differs from the target by the press depth).
    """
    P = np.asarray(points, dtype=np.float64)
    seg = np.linalg.norm(np.diff(P, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)]) / max(seg.sum(), 1e-12)
    n = max(1, int(round(duration / arm.sim.control_dt)))
    for u in np.linspace(0.0, 1.0, n):
        p = np.array([np.interp(u, s, P[:, i]) for i in range(3)])
        arm.command_torque(impedance_torque(arm, p))


def hold(arm: MujocoArm, p: ArrayLike, duration: float) -> None:
    for _ in range(int(round(duration / arm.sim.control_dt))):
        arm.command_torque(impedance_torque(arm, p))


def solve_ik(arm: MujocoArm, p_des: ArrayLike, R_des: NDArray[np.float64] = R_DOWN,
             iterations: int = 200) -> NDArray[np.float64]:
    """Joint positions (7,) rad putting the tcp at p_des with rotation R_des (damped least squares).

    Teleports the arm (time does not advance); asserts convergence to 0.1 mm / 1 mrad.
    """
    q = np.asarray(HOME_Q, dtype=np.float64)
    for _ in range(iterations):
        arm.set_joint_positions(q)
        T = arm.sim.site_transform("tcp")
        e = np.concatenate([np.asarray(p_des) - T[:3, 3], so3_log(R_des @ T[:3, :3].T)])
        if np.linalg.norm(e[:3]) < 1e-4 and np.linalg.norm(e[3:]) < 1e-3:
            return q
        J = tcp_jacobian(arm)
        q = q + J.T @ np.linalg.solve(J @ J.T + 1e-4 * np.eye(6), e)
    raise AssertionError(f"IK did not converge to {p_des}: error {e}")
