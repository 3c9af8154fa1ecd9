"""Data-parallel training across processes (torchrun): rank detection, process group, deterministic sharding.

Started by ``torchrun --nproc-per-node N ...`` (WORLD_SIZE, RANK, LOCAL_RANK, MASTER_ADDR, MASTER_PORT in the
environment) the trainer joins a process group (gloo on CPU, nccl on CUDA) and wraps its objective in
DistributedDataParallel. Every rank draws the same global batch and the same noise; rank r takes the r-th
contiguous part (:meth:`DistContext.shard`). With the loss scaled by world_size / global batch (see
``policies.training.objective``), DDP's gradient average is exactly the gradient of the global batch mean,
whatever the split: N processes reproduce one process on the same global batch.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
import torch
import torch.distributed as dist

from lag_hw.errors import ConfigurationError


@dataclass(frozen=True)
class DistContext:
    """world_size, rank (0 = the one that writes checkpoints and shows progress)."""

    world_size: int = 1
    rank: int = 0
    local_rank: int = 0

    @property
    def enabled(self) -> bool:
        return self.world_size > 1

    @property
    def is_main(self) -> bool:
        return self.rank == 0

    def shard(self, global_batch: int) -> slice:
        """Rows of a global batch of ``global_batch`` samples that this rank computes (contiguous, sizes differ by <= 1)."""
        bounds = np.linspace(0, global_batch, self.world_size + 1).round().astype(int)
        return slice(int(bounds[self.rank]), int(bounds[self.rank + 1]))

    def barrier(self) -> None:
        if self.enabled:
            dist.barrier()


def from_environment() -> DistContext:
    """The context torchrun describes in the environment (a single process without it)."""
    try:
        world = int(os.environ.get("WORLD_SIZE", "1"))
        rank = int(os.environ.get("RANK", "0"))
        local = int(os.environ.get("LOCAL_RANK", str(rank)))
    except ValueError as exc:
        raise ConfigurationError(f"WORLD_SIZE / RANK / LOCAL_RANK must be integers: {exc}") from None
    if world < 1 or not 0 <= rank < world:
        raise ConfigurationError(f"invalid distributed environment: WORLD_SIZE={world}, RANK={rank}")
    return DistContext(world, rank, local)


def init(ctx: DistContext, device: torch.device) -> None:
    """Join the process group (no-op for one process)."""
    if not ctx.enabled or dist.is_initialized():
        return
    for var in ("MASTER_ADDR", "MASTER_PORT"):
        if var not in os.environ:
            raise ConfigurationError(f"WORLD_SIZE={ctx.world_size} but {var} is not set; start with torchrun")
    backend = "nccl" if device.type == "cuda" else "gloo"
    dist.init_process_group(backend, rank=ctx.rank, world_size=ctx.world_size)


def shutdown(ctx: DistContext) -> None:
    if ctx.enabled and dist.is_initialized():
        dist.destroy_process_group()


def all_mean(value: float, ctx: DistContext) -> float:
    """Mean of a float over the ranks (for logging)."""
    if not ctx.enabled:
        return value
    t = torch.tensor([value], dtype=torch.float64)
    dist.all_reduce(t)
    return float(t.item()) / ctx.world_size
