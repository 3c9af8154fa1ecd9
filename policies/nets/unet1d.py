"""FiLM-conditioned 1-D temporal UNet (ConditionalUnet1D, after Chi et al., Diffusion Policy).

Input a_k (B, H, D) and diffusion step k (B,) or int, global condition (B, cond_dim);
output eps (B, H, D). Residual blocks are Conv1d-GroupNorm-Mish twice, with FiLM
(per-channel scale and bias) from [sinusoidal step embedding -> MLP; cond]. Each level
but the last halves the horizon, so the horizon is padded internally (replicate) to a
multiple of 2^(levels-1) and cropped back: any H >= 1 works, 50 and 100 without padding
for channels [32, 64] and [64, 128, 256].
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from pydantic import BaseModel, Field, field_validator
from torch import nn


class UNetConfig(BaseModel):
    """Architecture of a ConditionalUnet1D."""

    model_config = {"extra": "forbid", "frozen": True}

    down_dims: tuple[int, ...] = (32, 64)
    kernel_size: int = Field(5, ge=1)
    n_groups: int = Field(8, ge=1)
    step_embed_dim: int = Field(64, ge=2)

    @field_validator("down_dims")
    @classmethod
    def _dims(cls, v: tuple[int, ...]) -> tuple[int, ...]:
        if len(v) == 0 or any(d < 1 for d in v):
            raise ValueError("down_dims needs at least one positive channel count")
        return v

    @field_validator("kernel_size")
    @classmethod
    def _odd(cls, v: int) -> int:
        if v % 2 == 0:
            raise ValueError("kernel_size must be odd (same-length convolutions)")
        return v


class SinusoidalPosEmb(nn.Module):
    """k (B,) -> (B, dim) sinusoidal embedding (Transformer style)."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        half = dim // 2
        freqs = torch.exp(torch.arange(half) * -(math.log(10000.0) / max(half - 1, 1)))
        self.register_buffer("freqs", freqs, persistent=False)

    def forward(self, k: torch.Tensor) -> torch.Tensor:
        x = k.to(self.freqs.dtype)[:, None] * self.freqs[None, :]
        return torch.cat([x.sin(), x.cos()], dim=-1)


class Conv1dBlock(nn.Sequential):
    """Conv1d -> GroupNorm -> Mish, same length."""

    def __init__(self, c_in: int, c_out: int, kernel_size: int, n_groups: int) -> None:
        super().__init__(nn.Conv1d(c_in, c_out, kernel_size, padding=kernel_size // 2),
                         nn.GroupNorm(math.gcd(n_groups, c_out), c_out), nn.Mish())


class ConditionalResidualBlock1D(nn.Module):
    """Two Conv1dBlocks with FiLM after the first: out = scale * h + bias; 1x1 residual if channels change."""

    def __init__(self, c_in: int, c_out: int, cond_dim: int, kernel_size: int, n_groups: int) -> None:
        super().__init__()
        self.block1 = Conv1dBlock(c_in, c_out, kernel_size, n_groups)
        self.block2 = Conv1dBlock(c_out, c_out, kernel_size, n_groups)
        self.film = nn.Sequential(nn.Mish(), nn.Linear(cond_dim, 2 * c_out))
        self.residual = nn.Conv1d(c_in, c_out, 1) if c_in != c_out else nn.Identity()
        self.c_out = c_out

    def forward(self, x: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        scale, bias = self.film(cond).unsqueeze(-1).chunk(2, dim=1)
        h = scale * self.block1(x) + bias
        return self.block2(h) + self.residual(x)


class ConditionalUnet1D(nn.Module):
    """eps = net(a_k (B, H, action_dim), k (B,) | int, cond (B, cond_dim)) -> (B, H, action_dim)."""

    def __init__(self, action_dim: int, cond_dim: int, config: UNetConfig = UNetConfig()) -> None:
        super().__init__()
        cfg = config
        dims = (action_dim,) + tuple(cfg.down_dims)
        film_dim = cfg.step_embed_dim + cond_dim
        E = cfg.step_embed_dim
        self.step_encoder = nn.Sequential(SinusoidalPosEmb(E), nn.Linear(E, 4 * E), nn.Mish(), nn.Linear(4 * E, E))

        def block(ci: int, co: int) -> ConditionalResidualBlock1D:
            return ConditionalResidualBlock1D(ci, co, film_dim, cfg.kernel_size, cfg.n_groups)

        levels = list(zip(dims[:-1], dims[1:]))
        self.down = nn.ModuleList()
        for i, (ci, co) in enumerate(levels):
            last = i == len(levels) - 1
            self.down.append(nn.ModuleList([block(ci, co), block(co, co),
                                            nn.Conv1d(co, co, 3, 2, 1) if not last else nn.Identity()]))
        mid = dims[-1]
        self.mid = nn.ModuleList([block(mid, mid), block(mid, mid)])
        self.up = nn.ModuleList()
        for i, (ci, co) in enumerate(reversed(levels[1:])):
            self.up.append(nn.ModuleList([block(2 * co, ci), block(ci, ci), nn.ConvTranspose1d(ci, ci, 4, 2, 1)]))
        self.final = nn.Sequential(Conv1dBlock(dims[1], dims[1], cfg.kernel_size, cfg.n_groups),
                                   nn.Conv1d(dims[1], action_dim, 1))
        self.multiple = 2 ** (len(levels) - 1)

    def forward(self, a_k: torch.Tensor, k: torch.Tensor | int, cond: torch.Tensor) -> torch.Tensor:
        B, H, _ = a_k.shape
        if not isinstance(k, torch.Tensor) or k.ndim == 0:
            k = torch.as_tensor(k, device=a_k.device).reshape(1).expand(B)
        film = torch.cat([self.step_encoder(k), cond], dim=-1)
        x = a_k.transpose(1, 2)
        pad = (-H) % self.multiple
        if pad:
            x = F.pad(x, (0, pad), mode="replicate")
        skips = []
        for res1, res2, downsample in self.down:
            x = res2(res1(x, film), film)
            skips.append(x)
            x = downsample(x)
        for res in self.mid:
            x = res(x, film)
        for res1, res2, upsample in self.up:
            x = torch.cat([x, skips.pop()], dim=1)
            x = upsample(res2(res1(x, film), film))
        # as in Diffusion Policy, the full-resolution skip of the first level stays unused
        return self.final(x)[..., :H].transpose(1, 2)
