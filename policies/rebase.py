"""Reference-frame rebase of diffusion variables (paper Sec. 3.2, Eq. 4-8).

``T_{2<-1} = T2^-1 T1 = (R, p)``; ``A = blockdiag(R, R, R, 1)`` (10, 10), orthogonal;
``b = [p, 0_3, 0_3, 0]`` (10,). Per action step (last axis of an (..., H, 10) array):

- clean action:  a'   = A a + b
- noisy sample:  a_k' = A a_k + sqrt(alpha_bar_k) b
- noise:         eps' = A eps

Every function takes numpy arrays and returns numpy, or torch tensors and returns
torch (same dtype/device as the inputs). ``A`` may carry a batch shape (..., 10, 10)
with ``b`` (..., 10) that broadcasts against the leading axes of the actions.
"""

from __future__ import annotations

from typing import Any, TypeVar

import numpy as np

X = TypeVar("X")  # np.ndarray or torch.Tensor


def _is_torch(x: Any) -> bool:
    return type(x).__module__.startswith("torch")


def rebase_transform(T1: X, T2: X) -> tuple[X, X]:
    """Poses T_base_1, T_base_2 (..., 4, 4) -> (A (..., 10, 10), b (..., 10)) of ``T_{2<-1} = T2^-1 T1``."""
    if _is_torch(T1) or _is_torch(T2):
        import torch

        ref = T1 if _is_torch(T1) else T2
        T1t = torch.as_tensor(T1, dtype=ref.dtype, device=ref.device)
        T2t = torch.as_tensor(T2, dtype=ref.dtype, device=ref.device)
        R2t = T2t[..., :3, :3].mT
        R = R2t @ T1t[..., :3, :3]
        p = (R2t @ (T1t[..., :3, 3] - T2t[..., :3, 3]).unsqueeze(-1)).squeeze(-1)
        batch = R.shape[:-2]
        A = torch.zeros(batch + (10, 10), dtype=R.dtype, device=R.device)
        b = torch.zeros(batch + (10,), dtype=R.dtype, device=R.device)
    else:
        T1n = np.asarray(T1, dtype=np.float64)
        T2n = np.asarray(T2, dtype=np.float64)
        R2t = np.swapaxes(T2n[..., :3, :3], -1, -2)
        R = R2t @ T1n[..., :3, :3]
        p = np.einsum("...ij,...j->...i", R2t, T1n[..., :3, 3] - T2n[..., :3, 3])
        batch = R.shape[:-2]
        A = np.zeros(batch + (10, 10))
        b = np.zeros(batch + (10,))
    for blk in range(3):
        A[..., 3 * blk:3 * blk + 3, 3 * blk:3 * blk + 3] = R
    A[..., 9, 9] = 1.0
    b[..., :3] = p
    return A, b


def identity_rebase(like: X | None = None) -> tuple[X, X]:
    """(A, b) = (I, 0): the "no rebase" ablation and the synchronous case T1 == T2."""
    if like is not None and _is_torch(like):
        import torch

        return (torch.eye(10, dtype=like.dtype, device=like.device),
                torch.zeros(10, dtype=like.dtype, device=like.device))
    return np.eye(10), np.zeros(10)


def inverse_rebase(A: X, b: X) -> tuple[X, X]:
    """(A_{2<-1}, b_{2<-1}) -> (A_{1<-2}, b_{1<-2}) = (A^T, -A^T b)."""
    At = _mT(A)
    return At, -(At @ b[..., None])[..., 0]


def rebase_clean(a: X, A: X, b: X) -> X:
    """Clean actions (..., H, 10) -> A a + b per step."""
    return a @ _mT(A) + b[..., None, :]


def rebase_noisy(a_k: X, A: X, b: X, alpha_bar: Any) -> X:
    """Noisy samples (..., H, 10) at a step with cumulative schedule ``alpha_bar`` -> A a_k + sqrt(alpha_bar) b.

    ``alpha_bar``: a float, or an array with the batch shape of ``b`` (one value per batch element).
    """
    scale = alpha_bar ** 0.5
    if not isinstance(scale, float) and getattr(scale, "ndim", 0) > 0:
        scale = scale[..., None]
    return a_k @ _mT(A) + (scale * b)[..., None, :]


def rebase_noise(eps: X, A: X) -> X:
    """Noise (..., H, 10) -> A eps per step (the affine offset never enters the noise)."""
    return eps @ _mT(A)


def _mT(A: X) -> X:
    return A.mT  # numpy >= 2 and torch both provide the matrix transpose of the last two axes
