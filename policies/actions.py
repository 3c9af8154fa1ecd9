"""10-D relative action steps and their conversion to timestamped absolute poses.

An action step is ``a = [x (3), r6d (6), g (1)]`` (DESIGN.md): the target TCP pose
expressed in the TCP frame at the policy's *query time* ``t_query`` (pose
``T_base_query``), i.e. ``T_query_step = (rot6d_to_matrix(r6d), x)`` with x in metres,
plus a frame-invariant gripper command ``g`` (the unit the dataset uses).

Timing convention (chosen here, used by every policy and planner): a chunk of H
steps predicted at ``t_query`` covers the future, step ``i`` (0-based) is the target
at ``t_query + (i + 1) / ACTION_RATE_HZ``. No step is "now", so the first step is
already a motion target 20 ms ahead. A plan from ``t1`` and a query at ``t2`` line up
at vision index ``i = j + round((t2 - t1) * ACTION_RATE_HZ)`` for force index ``j``
(see :func:`policies.fusion.segment_start`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from lag_hw.geometry import compose, invert, make_transform, matrix_to_rot6d, rot6d_to_matrix

ACTION_DIM = 10
POS = slice(0, 3)
ROT6D = slice(3, 9)
GRIPPER = 9
#: action chunk rate (Hz), both policies
ACTION_RATE_HZ = 50.0


def step_times(t_query: float, horizon: int, rate_hz: float = ACTION_RATE_HZ) -> NDArray[np.float64]:
    """Timestamps (horizon,) in s of the steps of a chunk queried at ``t_query``: t_query + (i+1)/rate."""
    return t_query + (np.arange(horizon, dtype=np.float64) + 1.0) / rate_hz


def actions_to_relative_poses(actions: ArrayLike) -> NDArray[np.float64]:
    """Actions (..., H, 10) -> relative poses ``T_query_step`` (..., H, 4, 4) (r6d by Gram-Schmidt)."""
    a = _check_actions(actions)
    return make_transform(rot6d_to_matrix(a[..., ROT6D]), a[..., POS])


def relative_poses_to_actions(T_query_step: ArrayLike, gripper: ArrayLike) -> NDArray[np.float64]:
    """Relative poses (..., H, 4, 4) and gripper (..., H) -> actions (..., H, 10)."""
    T = np.asarray(T_query_step, dtype=np.float64)
    g = np.asarray(gripper, dtype=np.float64)
    if T.shape[-2:] != (4, 4):
        raise ValueError(f"relative poses must have shape (..., H, 4, 4), got {T.shape}")
    g = np.broadcast_to(g, T.shape[:-2])
    return np.concatenate([T[..., :3, 3], matrix_to_rot6d(T[..., :3, :3]), g[..., None]], axis=-1)


def relative_to_absolute(actions: ArrayLike, T_base_query: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Actions (..., H, 10) relative to ``T_base_query`` (..., 4, 4) -> (T_base_tcp (..., H, 4, 4), gripper (..., H))."""
    a = _check_actions(actions)
    T_bq = np.asarray(T_base_query, dtype=np.float64)[..., None, :, :]
    return compose(T_bq, actions_to_relative_poses(a)), a[..., GRIPPER].copy()


def absolute_to_relative(T_base_tcp: ArrayLike, gripper: ArrayLike, T_base_query: ArrayLike) -> NDArray[np.float64]:
    """Absolute targets (..., H, 4, 4) + gripper (..., H) -> actions (..., H, 10) relative to ``T_base_query``."""
    T_qb = invert(T_base_query)[..., None, :, :]
    return relative_poses_to_actions(compose(T_qb, T_base_tcp), gripper)


@dataclass(frozen=True)
class Waypoints:
    """Timestamped absolute TCP targets for the trajectory buffer.

    t: (H,) s, strictly increasing, on the clock of the observations. T_base_tcp: (H, 4, 4).
    gripper: (H,) gripper commands.
    """

    t: NDArray[np.float64]
    T_base_tcp: NDArray[np.float64]
    gripper: NDArray[np.float64]

    def __post_init__(self) -> None:
        t = np.array(self.t, dtype=np.float64)
        T = np.array(self.T_base_tcp, dtype=np.float64)
        g = np.array(self.gripper, dtype=np.float64)
        n = t.shape[0] if t.ndim == 1 else -1
        if n < 1 or T.shape != (n, 4, 4) or g.shape != (n,):
            raise ValueError(f"waypoints need t (H,), T_base_tcp (H, 4, 4), gripper (H,); got {t.shape}, {T.shape}, {g.shape}")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(T)) and np.all(np.isfinite(g))):
            raise ValueError("waypoints contain NaN or Inf")
        if np.any(np.diff(t) <= 0):
            raise ValueError("waypoint timestamps must be strictly increasing")
        for name, arr in (("t", t), ("T_base_tcp", T), ("gripper", g)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @classmethod
    def from_actions(cls, actions: ArrayLike, T_base_query: ArrayLike, t_query: float,
                     rate_hz: float = ACTION_RATE_HZ) -> "Waypoints":
        """Relative actions (H, 10) queried at ``t_query`` from pose ``T_base_query`` (4, 4)."""
        a = _check_actions(actions)
        if a.ndim != 2:
            raise ValueError(f"expected one chunk (H, 10), got {a.shape}")
        T, g = relative_to_absolute(a, T_base_query)
        return cls(step_times(t_query, a.shape[0], rate_hz), T, g)


def _check_actions(actions: ArrayLike) -> NDArray[np.float64]:
    a = np.asarray(actions, dtype=np.float64)
    if a.ndim < 2 or a.shape[-1] != ACTION_DIM:
        raise ValueError(f"actions must have shape (..., H, {ACTION_DIM}), got {a.shape}")
    return a
