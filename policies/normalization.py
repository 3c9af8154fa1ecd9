"""Action and F/T observation normalization.

Actions. Networks see ``a_n = s * a + c`` per step, with one isotropic scale per block
(DESIGN.md, "Normalization"): ``s = [s_x, s_x, s_x, s_r x6, s_g]`` and any offset
``c`` (10,). Because S = diag(s) commutes with ``A = blockdiag(R, R, R, 1)``, the
rebase keeps its orthogonal linear part in normalized space:

    A_n = S A S^-1 = A,    b_n = S b + (I - A) c.

(Per-axis min/max scaling of x, y, z would give A_n = S A S^-1, which is not
orthogonal, and the noise rebase eps' = A_n eps would no longer preserve N(0, I).)

F/T observations. Fixed per-axis bounds [lo, hi] (N, N m) map linearly to [-1, 1],
saturating outside the bounds.

Both statistics are pydantic models, serialised as JSON next to a checkpoint.
"""

from __future__ import annotations

from typing import Any, TypeVar

import numpy as np
from numpy.typing import ArrayLike
from pydantic import BaseModel, Field, field_validator, model_validator

from policies.actions import ACTION_DIM, GRIPPER, POS, ROT6D

X = TypeVar("X")  # np.ndarray or torch.Tensor


def _as_like(values: np.ndarray, like: Any) -> Any:
    if type(like).__module__.startswith("torch"):
        import torch

        return torch.as_tensor(values, dtype=like.dtype, device=like.device)
    return values


class ActionNormalization(BaseModel):
    """``a_n = scale * a + offset`` with block-isotropic scales (see module docstring)."""

    model_config = {"extra": "forbid", "frozen": True}

    position_scale: float = Field(1.0, gt=0, description="one scale (1/m) for x, y, z")
    position_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rotation_scale: float = Field(1.0, gt=0, description="one scale for all six r6d entries")
    rotation_offset: tuple[float, float, float, float, float, float] = (0.0,) * 6
    gripper_scale: float = Field(1.0, gt=0)
    gripper_offset: float = 0.0

    @field_validator("position_scale", "rotation_scale", "gripper_scale", "gripper_offset")
    @classmethod
    def _finite(cls, v: float) -> float:
        if not np.isfinite(v):
            raise ValueError("must be finite")
        return v

    @classmethod
    def fit(cls, actions: ArrayLike, margin: float = 0.0) -> "ActionNormalization":
        """Statistics from training actions (..., 10): positions and gripper mapped into [-1, 1].

        Positions: per-axis midpoint offset, ONE scale from the largest half-range over
        x, y, z (times 1 + margin). Rotation: unscaled (r6d entries already lie in [-1, 1]).
        Gripper: min/max to [-1, 1].
        """
        a = np.asarray(actions, dtype=np.float64).reshape(-1, ACTION_DIM)
        if a.shape[0] == 0 or not np.all(np.isfinite(a)):
            raise ValueError("need at least one finite action to fit normalization")
        lo, hi = a.min(axis=0), a.max(axis=0)
        mid = (lo + hi) / 2
        half_pos = max(float(np.max(hi[POS] - lo[POS])) / 2 * (1 + margin), 1e-6)
        half_g = max(float(hi[GRIPPER] - lo[GRIPPER]) / 2 * (1 + margin), 1e-6)
        return cls(position_scale=1.0 / half_pos, position_offset=tuple(-mid[POS] / half_pos),
                   gripper_scale=1.0 / half_g, gripper_offset=float(-mid[GRIPPER] / half_g))

    def scale_vector(self) -> np.ndarray:
        """s (10,)."""
        s = np.empty(ACTION_DIM)
        s[POS], s[ROT6D], s[GRIPPER] = self.position_scale, self.rotation_scale, self.gripper_scale
        return s

    def offset_vector(self) -> np.ndarray:
        """c (10,)."""
        return np.array([*self.position_offset, *self.rotation_offset, self.gripper_offset])

    def normalize(self, a: X) -> X:
        """Actions (..., 10) -> normalized (..., 10)."""
        return a * _as_like(self.scale_vector(), a) + _as_like(self.offset_vector(), a)

    def unnormalize(self, a_n: X) -> X:
        """Normalized (..., 10) -> actions (..., 10)."""
        return (a_n - _as_like(self.offset_vector(), a_n)) / _as_like(self.scale_vector(), a_n)

    def rebase(self, A: X, b: X) -> tuple[X, X]:
        """Raw-space rebase (A, b) -> normalized-space (A_n, b_n) = (A, S b + (I - A) c)."""
        s = _as_like(self.scale_vector(), b)
        c = _as_like(self.offset_vector(), b)
        return A, s * b + c - (A @ c[..., None])[..., 0]


class ForceNormalization(BaseModel):
    """Fixed per-axis F/T bounds, mapped to [-1, 1]: [Fx, Fy, Fz] in N, [Tx, Ty, Tz] in N m."""

    model_config = {"extra": "forbid", "frozen": True}

    lower: tuple[float, float, float, float, float, float] = (-30.0, -30.0, -30.0, -3.0, -3.0, -3.0)
    upper: tuple[float, float, float, float, float, float] = (30.0, 30.0, 30.0, 3.0, 3.0, 3.0)

    @model_validator(mode="after")
    def _ordered(self) -> "ForceNormalization":
        names = ("Fx", "Fy", "Fz", "Tx", "Ty", "Tz")
        bad = [n for n, lo, hi in zip(names, self.lower, self.upper) if not (np.isfinite(lo) and np.isfinite(hi) and hi > lo)]
        if bad:
            raise ValueError(f"need finite lower < upper on every axis; wrong on: {', '.join(bad)}")
        return self

    def normalize(self, wrench: X) -> X:
        """Wrenches (..., 6) [F (N), T (N m)] -> (..., 6) in [-1, 1] (saturating)."""
        lo = _as_like(np.asarray(self.lower), wrench)
        hi = _as_like(np.asarray(self.upper), wrench)
        w = 2 * (wrench - lo) / (hi - lo) - 1
        return w.clip(-1.0, 1.0)
