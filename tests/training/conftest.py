"""Fixtures of the training tests: one tiny recorded dataset and tiny network sizes.

Torch runs single-threaded here: on a shared 2-core machine OpenMP threads spin-waiting on busy
cores made small steps 30x slower.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from policies.nets.force import ForcePolicyConfig
from policies.nets.pointnet import PointNetConfig
from policies.nets.unet1d import UNetConfig
from policies.nets.vision import ReadoutConfig, VisionPolicyConfig
from policies.training.config import SampleConfig, TrainConfig
from policies.vision.pointcloud import PointCloudConfig
from tests.training import synthetic

torch.set_num_threads(1)

TINY_FORCE = ForcePolicyConfig(encoder_hidden=32, cond_dim=8, unet=UNetConfig(down_dims=(16, 32), step_embed_dim=16))
TINY_VISION = VisionPolicyConfig(num_points=64, encoder=PointNetConfig(hidden=(16,), token_dim=16),
                                 readout=ReadoutConfig(num_queries=2, num_heads=2, ff_dim=32), cond_dim=16,
                                 unet=UNetConfig(down_dims=(16, 32), step_embed_dim=16))
TINY_SAMPLES = SampleConfig(stride_s=0.02, point_cloud=PointCloudConfig(num_points=64, voxel_size=0.0))


@pytest.fixture(scope="session")
def demos(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return synthetic.record(tmp_path_factory.mktemp("training") / "demos.zarr")


def tiny_config(kind: str, data: Path, out: Path, **over: object) -> TrainConfig:
    """A run that takes well under a second per few steps: tiny nets, batch 16, no warm-up, no progress bar."""
    fields = dict(kind=kind, data=data, out=out, batch_size=16, epochs=1, warmup_steps=0, force=TINY_FORCE,
                  vision=TINY_VISION, samples=TINY_SAMPLES, progress=False, num_threads=1)
    fields.update(over)
    return TrainConfig(**fields)
