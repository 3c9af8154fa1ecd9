"""The DDPM objective of each policy kind, as one module DistributedDataParallel can wrap.

loss = scale * sum_i mean_{h,d} (f_theta(a_k, k | obs)_i - y_i)^2, a_k = q_sample(a_0, eps, k),
y = eps or a_0 by the schedule's ``prediction_type`` (:func:`policies.diffusion.training_target`).
With scale = 1 / n this is the usual mean; the trainer passes scale = world_size / n_global so
that DDP's gradient average equals the gradient of the global batch mean.

Every random draw is a pure function of (seed, purpose, step) (:func:`derived_seed`), so data
order and noise do not depend on the number of processes, nor on where a run was resumed.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from policies.actions import ACTION_DIM
from policies.diffusion import NoiseSchedule, q_sample, training_target
from policies.nets.force import ForcePolicy
from policies.nets.vision import VisionPolicy
from policies.training.config import PolicyKind
from policies.training.joint import JointNoiseFusion

#: purposes of derived seeds
STREAM_INIT, STREAM_ORDER, STREAM_NOISE, STREAM_EVAL = 0, 1, 2, 3


def derived_seed(seed: int, stream: int, index: int) -> int:
    """A 63-bit seed for (run seed, purpose, index) (numpy SeedSequence)."""
    return int(np.random.SeedSequence([seed, stream, index]).generate_state(2, np.uint64)[0] >> np.uint64(1))


def build_network(kind: PolicyKind, config: "TrainConfig", seed: int) -> nn.Module:  # noqa: F821
    """A freshly initialised network (seeded; the global torch RNG is left as it was)."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(derived_seed(seed, STREAM_INIT, 0))
        if kind == "force":
            return ForcePolicy(config.force)
        if kind == "vision":
            return VisionPolicy(config.vision)
        return JointNoiseFusion(config.vision, config.force, config.fusion)


class DiffusionObjective(nn.Module):
    """``forward(batch, k (n,), eps (n, H, 10), scale) -> scalar loss`` for a force, vision or joint network."""

    def __init__(self, net: nn.Module, kind: PolicyKind, schedule: NoiseSchedule) -> None:
        super().__init__()
        self.net, self.kind, self.schedule = net, kind, schedule

    def predict(self, a_k: torch.Tensor, k: torch.Tensor, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        net = self.net
        if self.kind == "force":
            return net(a_k, k, net.encode(batch["ft"]))
        if self.kind == "vision":
            return net(a_k, k, net.encode(batch["cloud"]))
        return net(a_k, k, batch["cloud"], batch["ft"])

    def forward(self, batch: dict[str, torch.Tensor], k: torch.Tensor, eps: torch.Tensor,
                scale: float) -> torch.Tensor:
        a_k = q_sample(self.schedule, batch["actions"], eps, k)
        target = training_target(self.schedule, batch["actions"], eps)
        err = (self.predict(a_k, k, batch) - target).square().flatten(1).mean(dim=1)
        return err.sum() * scale


def draw_noise(schedule: NoiseSchedule, n: int, horizon: int, seed: int, stream: int,
               index: int) -> tuple[torch.Tensor, torch.Tensor]:
    """k (n,) ~ U{0..K-1} and eps (n, horizon, 10) ~ N(0, I) for draw ``index`` of ``stream``."""
    g = torch.Generator().manual_seed(derived_seed(seed, stream, index))
    k = torch.randint(0, schedule.num_train_timesteps, (n,), generator=g)
    return k, torch.randn((n, horizon, ACTION_DIM), generator=g)


@torch.no_grad()
def evaluation_loss(objective: DiffusionObjective, batch: dict[str, torch.Tensor], seed: int = 0) -> float:
    """Mean loss of ``batch`` under fixed noise (same k and eps on every call): comparable across training."""
    n, horizon = batch["actions"].shape[:2]
    k, eps = draw_noise(objective.schedule, n, horizon, seed, STREAM_EVAL, 0)
    was_training = objective.training
    objective.eval()
    loss = float(objective(batch, k, eps, 1.0 / n))
    objective.train(was_training)
    return loss
