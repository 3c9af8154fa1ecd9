"""Force policy (paper App. A.2): F/T history encoder MLP 600 -> 256 -> 16 + 1-D UNet [32, 64], 50 actions."""

from __future__ import annotations

from typing import Literal

import torch
from pydantic import BaseModel, Field
from torch import nn

from policies.actions import ACTION_DIM
from policies.nets.unet1d import ConditionalUnet1D, UNetConfig


class ForcePolicyConfig(BaseModel):
    """Architecture of the force policy. Input: 1 s of F/T at 100 Hz, 6 channels, normalized to [-1, 1]."""

    model_config = {"extra": "forbid", "frozen": True}

    kind: Literal["force"] = "force"
    horizon: int = Field(50, ge=1, description="action steps at 50 Hz")
    ft_steps: int = Field(100, ge=1, description="F/T history length (samples at 100 Hz)")
    ft_channels: int = Field(6, ge=1)
    encoder_hidden: int = Field(256, ge=1)
    cond_dim: int = Field(16, ge=1, description="force feature c_F")
    unet: UNetConfig = UNetConfig(down_dims=(32, 64))


class ForceEncoder(nn.Module):
    """(B, ft_steps, ft_channels) normalized F/T -> c_F (B, cond_dim): flatten -> Linear -> Mish -> Linear."""

    def __init__(self, cfg: ForcePolicyConfig) -> None:
        super().__init__()
        self.mlp = nn.Sequential(nn.Flatten(), nn.Linear(cfg.ft_steps * cfg.ft_channels, cfg.encoder_hidden),
                                 nn.Mish(), nn.Linear(cfg.encoder_hidden, cfg.cond_dim))

    def forward(self, ft: torch.Tensor) -> torch.Tensor:
        return self.mlp(ft)


class ForcePolicy(nn.Module):
    """pi_F: ``encode(ft) -> c_F``; ``forward(a_k (B, H, 10), k (B,), c_F (B, 16)) -> eps (B, H, 10)``."""

    def __init__(self, cfg: ForcePolicyConfig = ForcePolicyConfig()) -> None:
        super().__init__()
        self.config = cfg
        self.encoder = ForceEncoder(cfg)
        self.unet = ConditionalUnet1D(ACTION_DIM, cfg.cond_dim, cfg.unet)

    def encode(self, ft: torch.Tensor) -> torch.Tensor:
        expect = (self.config.ft_steps, self.config.ft_channels)
        if tuple(ft.shape[1:]) != expect:
            raise ValueError(f"F/T window must have shape (B, {expect[0]}, {expect[1]}), got {tuple(ft.shape)}")
        return self.encoder(ft)

    def forward(self, a_k: torch.Tensor, k: torch.Tensor | int, c_F: torch.Tensor) -> torch.Tensor:
        return self.unet(a_k, k, c_F)
