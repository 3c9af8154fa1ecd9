"""Deterministic synthetic demonstrations: every value is a function of (episode e, tick k), so a test can
regenerate what a (possibly killed) recorder process wrote and compare exactly.

Ticks are 1 ms: arm and F/T every tick (F/T 0.2 ms later), a target every 20 ticks (50 Hz), a camera frame
every 50 ticks (20 Hz). Deliberately dependency-free beyond lag_hw and policies.data: the SIGKILL child
process imports it.
"""

from __future__ import annotations

import numpy as np

from lag_hw.geometry import make_transform, so3_exp
from lag_hw.types import ArmState, CameraIntrinsics, JointState, Pose, RGBDFrame, WrenchSample
from policies.data import CameraSchema, DatasetSchema, EpisodeMeta, EpisodeWriter

DOF = 3
W, H = 8, 6
SCHEMA = DatasetSchema(dof=DOF, cameras=(CameraSchema(name="wrist", width=W, height=H),), ft_frame="ft_sensor")
K = CameraIntrinsics(fx=10.0, fy=11.0, cx=4.0, cy=3.0, width=W, height=H)
TARGET_EVERY, FRAME_EVERY = 20, 50


def n_ticks(e: int) -> int:
    """Arm (and F/T) samples of complete episode e."""
    return 1200 + 250 * e


def meta(e: int) -> EpisodeMeta:
    return EpisodeMeta(task="synthetic", seed=e, placement={"peg_xy": [0.1 * e, -0.2]})


def tcp(e: int, k: int) -> Pose:
    return Pose(np.array([0.4 + 1e-4 * k, 0.01 * e, 0.3]), so3_exp([0.0, 0.0, 1e-3 * k + 0.1 * e]))


def arm_state(e: int, k: int) -> ArmState:
    j = np.arange(DOF)
    q = np.sin(1e-3 * k + j + e)
    return ArmState(t=k * 1e-3, joints=JointState(q, np.cos(1e-3 * k + j), 0.1 * j + e + 1e-3 * k),
                    tcp=tcp(e, k), gripper=None if k % 2 else 0.04 - 1e-6 * k)


def wrench(e: int, k: int) -> WrenchSample:
    valid = k % 97 != 5
    return WrenchSample(t=k * 1e-3 + 2e-4, force=np.array([e, k * 1e-3, -1.0]), torque=np.array([0.0, 1e-4 * k, e]),
                        frame="ft_sensor", valid=valid, status=0 if valid else 0x8000 | (k % 256))


def target(e: int, i: int) -> tuple[float, np.ndarray, float]:
    """Target i (every TARGET_EVERY ticks): t, T_base_tcp, gripper."""
    k = i * TARGET_EVERY
    T = make_transform(tcp(e, k + 40).rotation, tcp(e, k + 40).position)
    return k * 1e-3 + 5e-4, T, float(i % 2)


def frame(e: int, i: int) -> RGBDFrame:
    k = i * FRAME_EVERY
    rgb = ((np.arange(H * W * 3).reshape(H, W, 3) + 7 * i + 31 * e) % 256).astype(np.uint8)
    depth = (0.5 + 1e-3 * i + 1e-4 * np.arange(H * W).reshape(H, W)).astype(np.float32)
    T = make_transform(np.eye(3), [0.0, 0.0, 1.0 + 0.01 * e])
    return RGBDFrame(t=k * 1e-3 + 3e-4, rgb=rgb, depth=depth, intrinsics=K, T_base_camera=T, camera="wrist",
                     frame_index=i)


def record_tick(ep: EpisodeWriter, e: int, k: int) -> None:
    """Append everything due at tick k, in time order."""
    ep.append_arm(arm_state(e, k))
    ep.append_ft(wrench(e, k))
    if k % TARGET_EVERY == 0:
        ep.append_target(*target(e, k // TARGET_EVERY))
    if k % FRAME_EVERY == 0:
        ep.append_rgbd(frame(e, k // FRAME_EVERY))


def record_episode(ep: EpisodeWriter, e: int) -> None:
    for k in range(n_ticks(e)):
        record_tick(ep, e, k)
    ep.set_result(success=e % 2 == 0, final_error_m=1e-3 * e)


def expected_counts(e: int) -> dict[str, int]:
    n = n_ticks(e)
    return {"arm": n, "ft": n, "target": -(-n // TARGET_EVERY), "rgbd/wrist": -(-n // FRAME_EVERY)}
