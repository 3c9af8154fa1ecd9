"""Exponential moving average of the weights, with Diffusion Policy's warm-up decay (EMAModel).

decay(step) = clamp(1 - (1 + s / inv_gamma)^-power, min_decay, max_decay), s = step - update_after_step - 1
(0 while s <= 0): early steps follow the weights closely, later ones average over ~1 / (1 - decay) steps.
"""

from __future__ import annotations

import copy

import torch
from torch import nn

from policies.training.config import EmaConfig


class EMA:
    """``ema.update(model, step)`` after each optimizer step; ``ema.model`` is the averaged copy (eval mode)."""

    def __init__(self, model: nn.Module, config: EmaConfig) -> None:
        self.config = config
        self.model = copy.deepcopy(model).eval().requires_grad_(False)

    def decay(self, step: int) -> float:
        c = self.config
        s = max(0, step - c.update_after_step - 1)
        if s <= 0:
            return 0.0
        return max(c.min_decay, min(1.0 - (1.0 + s / c.inv_gamma) ** -c.power, c.max_decay))

    @torch.no_grad()
    def update(self, model: nn.Module, step: int) -> None:
        """Average in the weights of ``model`` after optimizer step number ``step`` (1-based)."""
        d = self.decay(step)
        for e, p in zip(self.model.parameters(), model.parameters()):
            e.mul_(d).add_(p.detach(), alpha=1.0 - d)
        for e, b in zip(self.model.buffers(), model.buffers()):
            e.copy_(b)
