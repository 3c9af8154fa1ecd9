"""Point encoders: a point cloud (B, N, C) -> tokens (B, M, token_dim) for the transformer readout.

The interface is :class:`PointEncoder` (any module with ``token_dim`` and that
forward signature); :data:`POINT_ENCODERS` maps config names to builders, so a
sparse-conv or PointNet++ encoder can be swapped in by name.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from pydantic import BaseModel, Field
from torch import nn


class PointNetConfig(BaseModel):
    """PointNet with a global feature: per-point MLP, max-pool, and [local, global] fused per point."""

    model_config = {"extra": "forbid", "frozen": True}

    name: str = "pointnet"
    in_features: int = Field(6, ge=3, description="xyz (m) + rgb in [0, 1]")
    hidden: tuple[int, ...] = (64, 128)
    token_dim: int = Field(128, ge=1)


class PointEncoder(nn.Module):
    """Interface: ``forward(points (B, N, C)) -> tokens (B, M, token_dim)``."""

    token_dim: int


class PointNetEncoder(PointEncoder):
    """Shared per-point MLP (Linear-LayerNorm-Mish), global max-pool, then Linear([local, global]) per point."""

    def __init__(self, cfg: PointNetConfig) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        c = cfg.in_features
        for h in cfg.hidden:
            layers += [nn.Linear(c, h), nn.LayerNorm(h), nn.Mish()]
            c = h
        self.local = nn.Sequential(*layers)
        self.fuse = nn.Linear(2 * c, cfg.token_dim)
        self.token_dim = cfg.token_dim

    def forward(self, points: torch.Tensor) -> torch.Tensor:
        f = self.local(points)
        g = f.amax(dim=1, keepdim=True).expand_as(f)
        return self.fuse(torch.cat([f, g], dim=-1))


POINT_ENCODERS: dict[str, Callable[[PointNetConfig], PointEncoder]] = {"pointnet": PointNetEncoder}
