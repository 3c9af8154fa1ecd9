"""Tiny deterministic demonstrations for training tests, recorded with policies.data.DatasetWriter.

Each episode (a few seconds): the TCP slides along x at a speed set by the episode, pressing down
with a force that depends on the phase (so the F/T window carries the information the actions
need); targets lead the TCP by 40 ms at 50 Hz; a small 16 x 12 RGB-D camera looks down on a plane
whose colour encodes the episode. Arm and F/T at 1 kHz, camera at 20 Hz.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lag_hw.geometry import make_transform, so3_exp
from lag_hw.types import ArmState, CameraIntrinsics, JointState, Pose, RGBDFrame, WrenchSample
from policies.data import CameraSchema, DatasetSchema, DatasetWriter, EpisodeMeta

W, H = 16, 12
SCHEMA = DatasetSchema(dof=2, cameras=(CameraSchema(name="scene", width=W, height=H),), ft_frame="ft_sensor")
K = CameraIntrinsics(fx=12.0, fy=12.0, cx=7.5, cy=5.5, width=W, height=H)
T_BASE_CAMERA = make_transform(np.diag([1.0, -1.0, -1.0]), [0.5, 0.0, 0.8])


def speed(e: int) -> float:
    return 0.02 * (1 + e % 3) * (-1 if e % 2 else 1)


def tcp(e: int, t: float) -> Pose:
    return Pose(np.array([0.45 + speed(e) * t, 0.02 * e, 0.3]), so3_exp([0.0, 0.0, 0.1 * e + 0.05 * t]))


def record(path: Path, episodes: int = 3, duration_s: float = 2.0, failed: tuple[int, ...] = ()) -> Path:
    """Episodes ``failed`` are recorded with success False (the others leave success unset)."""
    ticks = int(duration_s * 1000)
    with DatasetWriter(path, SCHEMA, flush_every_s=0.5, durable=False) as w:
        for e in range(episodes):
            meta = EpisodeMeta(task="synthetic_slide", seed=e, success=False if e in failed else None)
            with w.episode(meta) as ep:
                for k in range(ticks):
                    t = k * 1e-3
                    q = np.array([t, -t])
                    ep.append_arm(ArmState(t=t, joints=JointState(q, np.ones(2), np.zeros(2)), tcp=tcp(e, t)))
                    fz = -5.0 - 10.0 * speed(e) / 0.06 * np.sin(2 * np.pi * t)
                    ep.append_ft(WrenchSample(t=t, force=np.array([speed(e) * 50, 0.0, fz]),
                                              torque=np.array([0.0, 0.1 * e, 0.0]), frame="ft_sensor"))
                    if k % 20 == 0:
                        T = tcp(e, t + 0.04).matrix()
                        ep.append_target(t, T, float(k % 1000 < 500))
                    if k % 50 == 0:
                        rgb = np.full((H, W, 3), 40 * e % 256, dtype=np.uint8)
                        rgb[..., 1] = np.arange(W, dtype=np.uint8)[None, :] * 10
                        depth = np.full((H, W), 0.5, dtype=np.float32) + 0.01 * np.arange(H, dtype=np.float32)[:, None]
                        ep.append_rgbd(RGBDFrame(t=t, rgb=rgb, depth=depth, intrinsics=K, T_base_camera=T_BASE_CAMERA,
                                                 camera="scene", frame_index=k // 50))
    return path
