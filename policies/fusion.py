"""Latency-aware guidance fusion: the LAG denoising loop (paper Sec. 3.3, App. A) and its baselines.

The networks enter as plain callables ``eps = f(a_k, k)`` on *normalized* actions
(conditions closed over: c_V from the vision query at t1, c_F from the force query at
t2), so the loop is the same for trained networks and analytic toy denoisers. All
variables live in normalized action space; the rebase is the normalized-space
``(A_n, b_n)`` from :meth:`policies.normalization.ActionNormalization.rebase`.

One LAG step at diffusion timestep k (full-horizon a_k (H_V, 10) kept in frame T1,
segment S = steps [s, s + H_F) of the vision horizon):

    eps_V   = pi_V(a_k, k)                                  full horizon, frame T1
    eps'_F  = pi_F(A S(a_k) + sqrt(abar_k) b, k)            frame T2 (Eq. 9)
    eps'_V  = A S(eps_V)                                     frame T2 (Eq. 10)
    eps_fuse = A^T (wV/(wV+wF) eps'_V + wF/(wV+wF) eps'_F)   back to T1 (Eq. 11)
    eps     = eps_V with S replaced by eps_fuse
    a_{k-1} = DDIMStep(a_k, eps, k)

The output is the full clean trajectory in T1 and its segment rebased to T2
(``A S(a_0) + b``), the actions a planner executes from the pose at t2.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

import numpy as np

from lag_hw.errors import ConfigurationError
from policies.actions import ACTION_RATE_HZ
from policies.diffusion import EpsFn, NoiseSchedule, ddim_step
from policies.rebase import identity_rebase, rebase_clean, rebase_noise, rebase_noisy

X = TypeVar("X")  # np.ndarray or torch.Tensor


def latency_weights(n: int, start: float = 0.8, end: float = 0.2, i_max: int = 50) -> np.ndarray:
    """Vision weights w_V (n,): w_V(i) = start + (i / i_max)(end - start); w_F = 1 - w_V.

    Paper App. A: start 0.8, end 0.2, I_max 50. Indices beyond i_max hold ``end``.
    """
    if n < 1 or i_max < 1:
        raise ConfigurationError(f"latency weights need n >= 1 and i_max >= 1, got n={n}, i_max={i_max}")
    if not (0.0 <= start <= 1.0 and 0.0 <= end <= 1.0):
        raise ConfigurationError(f"vision weights must lie in [0, 1], got start={start}, end={end}")
    r = np.minimum(np.arange(n, dtype=np.float64) / i_max, 1.0)
    return start + r * (end - start)


def constant_weights(n: int, w_V: float = 0.5) -> np.ndarray:
    """The "constant weights" ablation: w_V (n,) all equal (0.5 by default)."""
    if not 0.0 <= w_V <= 1.0:
        raise ConfigurationError(f"vision weight must lie in [0, 1], got {w_V}")
    return np.full(n, float(w_V))


def segment_start(t1: float, t2: float, rate_hz: float = ACTION_RATE_HZ) -> int:
    """Index of the vision step aligned with force step 0: round((t2 - t1) * rate_hz)."""
    if not (np.isfinite(t1) and np.isfinite(t2)):
        raise ConfigurationError(f"query times must be finite, got t1={t1}, t2={t2}")
    if t2 < t1:
        raise ConfigurationError(f"force query time t2={t2} s precedes the vision query t1={t1} s")
    return int(round((t2 - t1) * rate_hz))


@dataclass(frozen=True)
class FusionPlan(Generic[X]):
    """Everything a LAG query needs besides the networks and the noise.

    start: first vision index of the segment S; force_horizon: H_F; A (10, 10), b (10,):
    normalized-space rebase T1 -> T2; w_V, w_F: (H_F,) per-index weights, normalized to sum 1.
    """

    start: int
    force_horizon: int
    A: X
    b: X
    w_V: np.ndarray
    w_F: np.ndarray

    @classmethod
    def build(cls, vision_horizon: int, force_horizon: int, start: int, A: X, b: X,
              w_V: Sequence[float] | np.ndarray, w_F: Sequence[float] | np.ndarray | None = None) -> "FusionPlan[X]":
        """Validate the segment and the weights; ``w_F`` defaults to 1 - w_V."""
        if start < 0 or start + force_horizon > vision_horizon:
            raise ConfigurationError(
                f"force segment [{start}, {start + force_horizon}) does not fit in the vision horizon "
                f"[0, {vision_horizon}): the vision plan is {start / ACTION_RATE_HZ:.3f} s old and covers "
                f"{vision_horizon / ACTION_RATE_HZ:.2f} s, the force horizon needs {force_horizon / ACTION_RATE_HZ:.2f} s; "
                f"valid start indices are 0..{vision_horizon - force_horizon}")
        wV = np.asarray(w_V, dtype=np.float64)
        wF = 1.0 - wV if w_F is None else np.asarray(w_F, dtype=np.float64)
        if wV.shape != (force_horizon,) or wF.shape != (force_horizon,):
            raise ConfigurationError(f"weights must have shape ({force_horizon},), got {wV.shape} and {wF.shape}")
        total = wV + wF
        if np.any(wV < 0) or np.any(wF < 0) or np.any(total <= 0):
            raise ConfigurationError("fusion weights must be non-negative with w_V + w_F > 0 at every index")
        return cls(start, force_horizon, A, b, wV / total, wF / total)

    @property
    def segment(self) -> slice:
        return slice(self.start, self.start + self.force_horizon)


def lag_sample(schedule: NoiseSchedule, vision_eps: EpsFn, force_eps: EpsFn, a_T: X, plan: FusionPlan[X],
               clip_x0: float | None = None) -> tuple[X, X]:
    """The LAG denoising loop. a_T: initial noise (..., H_V, 10) in frame T1 (normalized).

    Returns (a_0 (..., H_V, 10) in T1, the segment's clean actions (..., H_F, 10) in T2).
    ``clip_x0`` must stay None for the frame equivalences to hold (it exists for ablations).
    """
    seg = plan.segment
    A, b = plan.A, plan.b
    wV, wF = _weights_like(plan, a_T)
    a = a_T
    for k, k_prev in schedule.step_pairs():
        ab = schedule.alpha_bar(k)
        eps_V = vision_eps(a, k)
        eps_F2 = force_eps(rebase_noisy(a[..., seg, :], A, b, ab), k)
        eps_V2 = rebase_noise(eps_V[..., seg, :], A)
        fused = rebase_noise(wV * eps_V2 + wF * eps_F2, A.mT)
        eps = _copy(eps_V)
        eps[..., seg, :] = fused
        a = ddim_step(schedule, a, eps, k, k_prev, clip_x0)
    return a, rebase_clean(a[..., seg, :], A, b)


def no_rebase_plan(plan: FusionPlan[X]) -> FusionPlan[X]:
    """The "no rebase" ablation: the same segment and weights with (A, b) = (I, 0)."""
    A, b = identity_rebase(plan.A)
    return FusionPlan(plan.start, plan.force_horizon, A, b, plan.w_V, plan.w_F)


def synchronous_sample(schedule: NoiseSchedule, eps_fns: Sequence[EpsFn], weights: Sequence[float], a_T: X,
                       clip_x0: float | None = None) -> X:
    """Synchronous composition (paper Eq. 2): every policy at the same time and frame, same horizon.

    eps_k = sum_m w_m / (sum w) eps_m(a_k, k). For a vision horizon longer than the force
    horizon at one time and pose, use :func:`lag_sample` with start 0 and (A, b) = (I, 0).
    """
    w = np.asarray(weights, dtype=np.float64)
    if len(eps_fns) == 0 or w.shape != (len(eps_fns),) or np.any(w < 0) or w.sum() <= 0:
        raise ConfigurationError(f"need one non-negative weight per policy with a positive sum, got {list(w)}")
    w = w / w.sum()
    a = a_T
    for k, k_prev in schedule.step_pairs():
        eps = sum(float(wm) * f(a, k) for wm, f in zip(w, eps_fns))
        a = ddim_step(schedule, a, eps, k, k_prev, clip_x0)
    return a


def _copy(x: X) -> X:
    return x.clone() if hasattr(x, "clone") else x.copy()


def _weights_like(plan: FusionPlan[Any], like: Any) -> tuple[Any, Any]:
    wV, wF = plan.w_V[:, None], plan.w_F[:, None]
    if type(like).__module__.startswith("torch"):
        import torch

        return (torch.as_tensor(wV, dtype=like.dtype, device=like.device),
                torch.as_tensor(wF, dtype=like.dtype, device=like.device))
    return wV, wF
