"""Training of the LAG-Fusion policies on recorded demonstrations (``lag-hw train force|vision|joint``).

Modules, bottom up:
- config: TrainConfig (run, optimizer, EMA, samples, architectures), YAML loading, resume-safe fields
- samples: sample extraction from a policies.data Dataset into in-memory arrays; action normalization fit
- joint: JointNoiseFusion, the Training-Time Noise Fusion baseline (evaluated by the ``sync`` planner)
- objective: the DDPM epsilon loss as a DDP-wrappable module; seeded noise and data order
- ema: EMA of the weights with Diffusion Policy's warm-up decay
- state: resumable training state (safetensors + JSON, no pickle), atomic directory replace
- distributed: torchrun detection, gloo/nccl process group, deterministic sharding
- trainer: Trainer (AdamW, warm-up + cosine LR, checkpoints, resume, DDP)
- estimate: ``python -m policies.training.estimate``, default-size training time (JSON)

Use::

    from policies.training import TrainConfig, Trainer
    Trainer(TrainConfig(kind="force", data="demos.zarr", out="runs/force", max_steps=5000)).fit()
    # runs/force/policy loads with policies.checkpoint.load_checkpoint / PolicyBundleConfig(force_checkpoint=...)
"""

from policies.training.config import KINDS, EmaConfig, SampleConfig, TrainConfig, load_train_config
from policies.training.trainer import Trainer, TrainResult

__all__ = ["KINDS", "EmaConfig", "SampleConfig", "TrainConfig", "TrainResult", "Trainer", "load_train_config"]
