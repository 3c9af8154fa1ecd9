"""DDPM noise schedule, forward process, epsilon loss and the DDIM sampler (own code).

Notation (paper Eq. 1): ``a_k = sqrt(alpha_bar_k) a_0 + sqrt(1 - alpha_bar_k) eps``,
k in 0..K-1 (K = 100 training steps). Betas follow Diffusion Policy's
``squaredcos_cap_v2`` (Nichol & Dhariwal 2021, cosine alpha_bar, betas capped at
0.999). DDIM (Song et al. 2021, eta = 0) runs on ``leading`` spaced timesteps
``[90, 80, ..., 0]`` for 10 inference steps; the step after k = 0 uses
alpha_bar = 1 ("set_alpha_to_one"), so the last DDIM update returns the x0 estimate.

Parameterization (``prediction_type``): a network predicts either the noise
("epsilon", paper Eq. 5 turns it into a clean estimate) or the clean sample itself
("sample", the default for training here). Everything downstream of a network (DDIM,
the LAG fusion, the rebase) works on epsilon; :func:`epsilon_fn` converts a "sample"
output with eps = (a_k - sqrt(abar_k) a0_hat) / sqrt(1 - abar_k). The conversion is affine
in a0_hat with unit total weight, so fusing converted epsilons with weights summing to 1
equals fusing the clean estimates, and the rebase of a clean estimate (A a0 + b) agrees
with the noise rebase (A eps) of Eq. 10. Why "sample": without x0 clipping (which the
rebase forbids) an epsilon network's error is amplified by sqrt((1 - abar) / abar) in the
x0 estimate at high noise (x 10 at k = 90 for squaredcos), and a briefly trained one
misses the demonstrations by far more than their spread; a sample network's x0 error is
its training error at every k.

x0 clipping is off by default: clipping does not commute with the reference-frame
rebase, so composed sampling must not clip (DESIGN.md). ``clip_x0`` exists for
single-policy sampling in the frame the actions are executed in.

All step functions work on numpy arrays and torch tensors alike (schedule values are
python floats).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from functools import cached_property
from typing import Any, Literal, TypeVar

import numpy as np
from pydantic import BaseModel, Field, model_validator

from lag_hw.errors import ConfigurationError

X = TypeVar("X")  # np.ndarray or torch.Tensor
#: a noise predictor with its conditions closed over: eps = f(a_k (..., H, 10), k); also the
#: shape of a raw network function before :func:`epsilon_fn`
EpsFn = Callable[[Any, int], Any]


class NoiseSchedule(BaseModel):
    """DDPM training schedule + DDIM inference spacing. Two composed policies must share one."""

    model_config = {"extra": "forbid", "frozen": True}

    num_train_timesteps: int = Field(100, ge=2)
    beta_schedule: Literal["squaredcos_cap_v2", "linear"] = "squaredcos_cap_v2"
    beta_start: float = Field(1e-4, gt=0, description="linear schedule only")
    beta_end: float = Field(2e-2, gt=0, lt=1, description="linear schedule only")
    num_inference_steps: int = Field(10, ge=1)
    prediction_type: Literal["epsilon", "sample"] = Field(
        "sample", description="what the network predicts: the noise (epsilon) or the clean actions (sample)")

    @model_validator(mode="after")
    def _spacing(self) -> "NoiseSchedule":
        if self.num_inference_steps > self.num_train_timesteps:
            raise ValueError(f"num_inference_steps ({self.num_inference_steps}) must not exceed "
                             f"num_train_timesteps ({self.num_train_timesteps})")
        return self

    @cached_property
    def betas(self) -> np.ndarray:
        """(K,) float64."""
        K = self.num_train_timesteps
        if self.beta_schedule == "linear":
            return np.linspace(self.beta_start, self.beta_end, K)

        def alpha_bar(t: float) -> float:
            return math.cos((t + 0.008) / 1.008 * math.pi / 2) ** 2

        return np.array([min(1 - alpha_bar((i + 1) / K) / alpha_bar(i / K), 0.999) for i in range(K)])

    @cached_property
    def alphas_cumprod(self) -> np.ndarray:
        """alpha_bar_k (K,) float64, decreasing from ~1 to ~0."""
        return np.cumprod(1.0 - self.betas)

    @cached_property
    def timesteps(self) -> tuple[int, ...]:
        """DDIM timesteps, descending ("leading" spacing, offset 0): (90, 80, ..., 0) for 100/10."""
        ratio = self.num_train_timesteps // self.num_inference_steps
        return tuple(int(k) for k in (np.arange(self.num_inference_steps) * ratio)[::-1])

    def step_pairs(self) -> list[tuple[int, int]]:
        """[(k, k_prev), ...] for the DDIM loop; the last k_prev is -1 (alpha_bar = 1)."""
        ks = self.timesteps
        return list(zip(ks, ks[1:] + (-1,)))

    def alpha_bar(self, k: int) -> float:
        """alpha_bar_k as a float; k = -1 gives 1 (the clean end of the DDIM chain)."""
        if k == -1:
            return 1.0
        if not 0 <= k < self.num_train_timesteps:
            raise ValueError(f"timestep {k} outside [0, {self.num_train_timesteps})")
        return float(self.alphas_cumprod[k])


def check_same_schedule(a: NoiseSchedule, b: NoiseSchedule, what: str = "policies") -> None:
    """Raise ConfigurationError naming every differing field when two schedules differ."""
    diff = [f"{name}: {getattr(a, name)!r} != {getattr(b, name)!r}"
            for name in NoiseSchedule.model_fields if getattr(a, name) != getattr(b, name)]
    if diff:
        raise ConfigurationError(f"cannot compose {what} with different noise schedules ({'; '.join(diff)})")


def q_sample(schedule: NoiseSchedule, a0: X, eps: X, k: Any) -> X:
    """Forward process: a_k = sqrt(abar_k) a0 + sqrt(1 - abar_k) eps; ``k`` int or int array/tensor (B,)."""
    ab = _alpha_bar_like(schedule, k, a0)
    return ab ** 0.5 * a0 + (1 - ab) ** 0.5 * eps


def x0_estimate(a_k: X, eps: X, alpha_bar: float) -> X:
    """Paper Eq. 5: a0_hat = (a_k - sqrt(1 - abar) eps) / sqrt(abar)."""
    return (a_k - (1 - alpha_bar) ** 0.5 * eps) / alpha_bar ** 0.5


def ddim_step(schedule: NoiseSchedule, a_k: X, eps: X, k: int, k_prev: int, clip_x0: float | None = None) -> X:
    """One deterministic DDIM update (eta = 0) from timestep k to k_prev (-1 = clean).

    a_{k_prev} = sqrt(abar_prev) a0_hat + sqrt(1 - abar_prev) eps. With ``clip_x0`` the
    x0 estimate is clipped to [-clip_x0, clip_x0] first (single-policy use only).
    """
    ab, ab_prev = schedule.alpha_bar(k), schedule.alpha_bar(k_prev)
    x0 = x0_estimate(a_k, eps, ab)
    if clip_x0 is not None:
        x0 = x0.clip(-clip_x0, clip_x0)
    return ab_prev ** 0.5 * x0 + (1 - ab_prev) ** 0.5 * eps


def ddim_sample(schedule: NoiseSchedule, eps_fn: EpsFn, a_T: X, clip_x0: float | None = None) -> X:
    """Single-policy DDIM from the initial noise a_T (..., H, 10) to a clean sample (..., H, 10)."""
    a = a_T
    for k, k_prev in schedule.step_pairs():
        a = ddim_step(schedule, a, eps_fn(a, k), k, k_prev, clip_x0)
    return a


def to_epsilon(schedule: NoiseSchedule, a_k: X, out: X, k: int) -> X:
    """A network output at timestep k (int) as noise: itself ("epsilon") or converted from a0_hat ("sample")."""
    if schedule.prediction_type == "epsilon":
        return out
    ab = schedule.alpha_bar(k)
    return (a_k - ab ** 0.5 * out) / (1 - ab) ** 0.5


def epsilon_fn(schedule: NoiseSchedule, model_fn: EpsFn) -> EpsFn:
    """Wrap ``model_fn(a_k, k) -> network output`` into an EpsFn for the samplers and the fusion."""
    if schedule.prediction_type == "epsilon":
        return model_fn
    return lambda a, k: to_epsilon(schedule, a, model_fn(a, k), k)


def training_target(schedule: NoiseSchedule, a0: X, eps: X) -> X:
    """What the network is regressed on: the injected noise or the clean actions."""
    return eps if schedule.prediction_type == "epsilon" else a0


def denoising_loss(schedule: NoiseSchedule, model_fn: Callable[[Any, Any], Any], a0: Any, generator: Any = None) -> Any:
    """Training loss (torch): mean squared error of model_fn(a_k, k) against :func:`training_target`.

    a0: (B, H, D) normalized clean actions; k ~ U{0..K-1} per sample; ``model_fn(a_k, k (B,))``.
    """
    import torch

    B = a0.shape[0]
    k = torch.randint(0, schedule.num_train_timesteps, (B,), generator=generator, device=a0.device)
    eps = torch.randn(a0.shape, generator=generator, dtype=a0.dtype, device=a0.device)
    return torch.nn.functional.mse_loss(model_fn(q_sample(schedule, a0, eps, k), k), training_target(schedule, a0, eps))


def _alpha_bar_like(schedule: NoiseSchedule, k: Any, like: Any) -> Any:
    if isinstance(k, (int, np.integer)):
        return schedule.alpha_bar(int(k))
    if type(like).__module__.startswith("torch"):
        import torch

        table = torch.as_tensor(schedule.alphas_cumprod, dtype=like.dtype, device=like.device)
        ab = table[torch.as_tensor(k, device=like.device).long()]
    else:
        ab = schedule.alphas_cumprod[np.asarray(k)].astype(like.dtype, copy=False)
    return ab.reshape(ab.shape + (1,) * (like.ndim - ab.ndim))
