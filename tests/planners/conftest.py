"""Tiny policies and a virtual-time rig of scripted devices for the planner tests."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pytest
import torch

from lag_hw.clock import VirtualClock
from lag_hw.executors import VirtualTimeExecutor
from policies.diffusion import NoiseSchedule
from policies.nets.force import ForcePolicyConfig
from policies.nets.pointnet import PointNetConfig
from policies.nets.unet1d import UNetConfig
from policies.nets.vision import ReadoutConfig, VisionPolicyConfig
from policies.planners import (
    CollectingSink,
    Observations,
    Planner,
    PlannerConfig,
    PolicyBundle,
    PolicyBundleConfig,
    build_planner,
    load_bundle,
)
from policies.vision.pointcloud import PointCloudConfig
from tests.planners.fakes import ScriptedArm, ScriptedCamera, ScriptedFT

torch.set_num_threads(1)

TINY_UNET = UNetConfig(down_dims=(8, 16), kernel_size=3, n_groups=4, step_embed_dim=8)
TINY_VISION = VisionPolicyConfig(num_points=64, encoder=PointNetConfig(hidden=(16,), token_dim=16),
                                 readout=ReadoutConfig(num_queries=2, num_heads=2, ff_dim=16), cond_dim=16, unet=TINY_UNET)
TINY_FORCE = ForcePolicyConfig(encoder_hidden=16, cond_dim=8, unet=TINY_UNET)
TINY_BUNDLE = PolicyBundleConfig(vision=TINY_VISION, force=TINY_FORCE, schedule=NoiseSchedule(num_inference_steps=2),
                                 optimize=False)


def planner_config(**kw) -> PlannerConfig:
    return PlannerConfig(point_cloud=PointCloudConfig(num_points=64, voxel_size=0.02), **kw)


@pytest.fixture(scope="session")
def bundle() -> PolicyBundle:
    return load_bundle(TINY_BUNDLE)


@dataclass
class Rig:
    """Scripted devices + a planner on one VirtualClock; ``run(t)`` advances virtual time to t."""

    clock: VirtualClock
    arm: ScriptedArm
    ft: ScriptedFT
    camera: ScriptedCamera
    planner: Planner
    sink: object
    executor: VirtualTimeExecutor = field(init=False)

    def __post_init__(self) -> None:
        # Sources first: at equal times the recorder and workers see the sample of that instant.
        self.executor = VirtualTimeExecutor([self.ft.source(), self.camera.source(), *self.planner.components],
                                            self.clock)

    def run(self, t_end: float) -> None:
        self.executor.run_until(t_end)

    def records(self, worker: str):
        return self.planner.log.records(worker)


def make_rig(bundle: PolicyBundle, name: str = "lag", *, config: PlannerConfig | None = None, sink=None,
             clock: VirtualClock | None = None, ft_stop_at: float = np.inf, camera_freeze_at: float = np.inf) -> Rig:
    clock = VirtualClock() if clock is None else clock
    arm, ft, cam = ScriptedArm(clock), ScriptedFT(clock, ft_stop_at), ScriptedCamera(clock, camera_freeze_at)
    for d in (arm, ft, cam):
        d.connect()
    sink = CollectingSink(clock) if sink is None else sink
    cfg = config if config is not None else planner_config()
    planner = build_planner(name, cfg, bundle, Observations(arm, ft, cam), sink)
    return Rig(clock, arm, ft, cam, planner, sink)
