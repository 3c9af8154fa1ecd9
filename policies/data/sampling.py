"""Resampling of recorded multi-rate streams for training: lookups, F/T windows, relative action chunks.

Every lookup is causal by default ("previous": the newest sample at or before t,
what the robot had at t). Times before a stream's first sample map to the first
sample and times after its last to the last (edge padding by repetition, as
Diffusion Policy pads episode ends).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from lag_hw.geometry import transform_wrench
from policies.actions import ACTION_RATE_HZ, absolute_to_relative, step_times
from policies.data.errors import DatasetError
from policies.data.reader import Episode, RowsT, WrenchStream

Mode = Literal["previous", "nearest"]
_MODES = ("previous", "nearest")

#: paper settings: the force policy sees 1 s of F/T at 100 Hz
FT_WINDOW_S = 1.0
FT_WINDOW_RATE_HZ = 100.0


def sample_indices(t_stream: ArrayLike, times: ArrayLike, mode: Mode = "previous",
                   tol_s: float = 1e-9) -> NDArray[np.intp]:
    """Row of a stream with timestamps ``t_stream`` (N,), non-decreasing, for each of ``times`` (...,).

    ``previous``: the last row with t <= time + tol_s (the slack absorbs float rounding: 0.1 + 0.02 is not
    exactly 0.12); ``nearest``: the closest row (ties: the earlier). Returns integer indices with the shape
    of ``times``, clamped to [0, N - 1].
    """
    if mode not in _MODES:
        raise DatasetError(f"unknown lookup mode {mode!r}; valid choices: {', '.join(_MODES)}")
    ts = np.asarray(t_stream, dtype=np.float64)
    q = np.asarray(times, dtype=np.float64)
    if ts.ndim != 1 or ts.shape[0] == 0:
        raise DatasetError(f"cannot look up samples in an empty stream (timestamps of shape {ts.shape})")
    n = ts.shape[0]
    prev = np.clip(np.searchsorted(ts, q + tol_s, side="right") - 1, 0, n - 1)
    if mode == "previous":
        return prev
    nxt = np.minimum(prev + 1, n - 1)
    return np.where(np.abs(ts[nxt] - q) < np.abs(q - ts[prev]), nxt, prev)


def stream_at(stream: RowsT, times: ArrayLike, mode: Mode = "previous") -> RowsT:
    """The rows of an arm, F/T or target stream at ``times`` (T,): same stream type, T rows, ``t`` the sample times."""
    return stream.take(sample_indices(stream.t, np.ravel(times), mode))


def ft_window(ft: WrenchStream, t_end: float | ArrayLike, duration_s: float = FT_WINDOW_S,
              rate_hz: float = FT_WINDOW_RATE_HZ, T_out_ft: ArrayLike | None = None,
              valid_only: bool = True) -> NDArray[np.float64]:
    """F/T history ending at ``t_end``: (n, 6) [force; torque], or (B, n, 6) for B end times; n = duration * rate.

    Sample j is at ``t_end - (n - 1 - j) / rate_hz`` (the last one at t_end), by previous-sample lookup among
    the valid samples (``valid_only``; an invalid reading is never fed to a policy). ``T_out_ft`` (4, 4)
    re-expresses the wrench in another frame (e.g. the TCP: ``T_tcp_ft`` from the calibration), torque about
    that frame's origin. Normalization is the policy's job (:mod:`policies.normalization`).
    """
    n = int(round(duration_s * rate_hz))
    if n < 1:
        raise DatasetError(f"F/T window of {duration_s} s at {rate_hz} Hz holds no sample")
    rows = np.flatnonzero(ft.valid) if valid_only else np.arange(len(ft))
    if rows.size == 0:
        raise DatasetError("the F/T stream has no valid sample" if valid_only else "the F/T stream is empty")
    t_end = np.asarray(t_end, dtype=np.float64)
    times = t_end[..., None] - (n - 1 - np.arange(n)) / rate_hz
    idx = rows[sample_indices(ft.t[rows], times, "previous")]
    w = np.concatenate([ft.force[idx], ft.torque[idx]], axis=-1)
    if T_out_ft is not None:
        w = transform_wrench(T_out_ft, w.reshape(-1, 6)).reshape(w.shape)
    return w


def action_chunk(episode: Episode, t_query: float | ArrayLike, horizon: int = 50,
                 rate_hz: float = ACTION_RATE_HZ, source: Literal["target", "arm"] = "target") -> NDArray[np.float64]:
    """Training actions: (H, 10) (or (B, H, 10) for B query times) relative to the TCP pose at ``t_query``.

    Step i is the pose at ``t_query + (i + 1) / rate_hz`` (the convention of :mod:`policies.actions`), taken
    from the commanded targets (``source="target"``, previous lookup: the target in force at that time) or
    from the measured TCP (``source="arm"``). The reference ``T_base_query`` is the measured TCP pose at
    ``t_query`` (previous lookup). Gripper: the target's command, or the arm's measured opening.
    """
    if source not in ("target", "arm"):
        raise DatasetError(f"unknown action source {source!r}; valid choices: target, arm")
    tq = np.asarray(t_query, dtype=np.float64)
    T_base_query = episode.arm.T_base_tcp[sample_indices(episode.arm.t, tq)]
    times = tq[..., None] + step_times(0.0, horizon, rate_hz)
    s = episode.target if source == "target" else episode.arm
    if len(s) == 0:
        raise DatasetError(f"episode {episode.index} has no {source} samples to build actions from")
    idx = sample_indices(s.t, times)
    return absolute_to_relative(s.T_base_tcp[idx], s.gripper[idx], T_base_query)
