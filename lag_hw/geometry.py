"""Geometry helpers, written once and used everywhere.

Conventions (see DESIGN.md):
- ``T_a_b`` is a (4, 4) homogeneous matrix mapping coordinates in frame b to frame a.
- Quaternions are (w, x, y, z) (MuJoCo's order), unit norm.
- 6-D rotation ``r6d`` is the first two *columns* of the rotation matrix stacked as
  ``[r1; r2]`` (shape (6,)); back to a matrix by Gram-Schmidt (Zhou et al. 2019).

All functions accept a leading batch shape ``(...)`` where it is natural and return
float64 numpy arrays.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]

_EPS = 1e-12


def make_transform(R: ArrayLike, p: ArrayLike) -> Array:
    """(..., 3, 3) rotation and (..., 3) translation -> (..., 4, 4) homogeneous transform."""
    R = np.asarray(R, dtype=np.float64)
    p = np.asarray(p, dtype=np.float64)
    batch = np.broadcast_shapes(R.shape[:-2], p.shape[:-1])
    T = np.zeros(batch + (4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = p
    T[..., 3, 3] = 1.0
    return T


def compose(*Ts: ArrayLike) -> Array:
    """Compose transforms left to right: ``compose(T_a_b, T_b_c) = T_a_c``."""
    if not Ts:
        return np.eye(4)
    out = np.asarray(Ts[0], dtype=np.float64)
    for T in Ts[1:]:
        out = out @ np.asarray(T, dtype=np.float64)
    return out


def invert(T: ArrayLike) -> Array:
    """Inverse of a rigid transform (..., 4, 4), using R^T (no general matrix inverse)."""
    T = np.asarray(T, dtype=np.float64)
    R = T[..., :3, :3]
    p = T[..., :3, 3]
    Rt = np.swapaxes(R, -1, -2)
    return make_transform(Rt, -np.einsum("...ij,...j->...i", Rt, p))


def transform_points(T: ArrayLike, points: ArrayLike) -> Array:
    """Apply T (4, 4) to points (N, 3) -> (N, 3)."""
    T = np.asarray(T, dtype=np.float64)
    P = np.asarray(points, dtype=np.float64)
    return P @ T[:3, :3].T + T[:3, 3]


def quat_to_matrix(q: ArrayLike) -> Array:
    """Unit quaternion (..., 4) wxyz -> rotation matrix (..., 3, 3). Normalises q first."""
    q = np.asarray(q, dtype=np.float64)
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(n < _EPS):
        raise ValueError("quaternion has zero norm")
    w, x, y, z = np.moveaxis(q / n, -1, 0)
    R = np.empty(q.shape[:-1] + (3, 3))
    R[..., 0, 0] = 1 - 2 * (y * y + z * z)
    R[..., 0, 1] = 2 * (x * y - z * w)
    R[..., 0, 2] = 2 * (x * z + y * w)
    R[..., 1, 0] = 2 * (x * y + z * w)
    R[..., 1, 1] = 1 - 2 * (x * x + z * z)
    R[..., 1, 2] = 2 * (y * z - x * w)
    R[..., 2, 0] = 2 * (x * z - y * w)
    R[..., 2, 1] = 2 * (y * z + x * w)
    R[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def matrix_to_quat(R: ArrayLike) -> Array:
    """Rotation matrix (3, 3) -> unit quaternion (4,) wxyz with w >= 0 (Shepperd's method)."""
    R = np.asarray(R, dtype=np.float64)
    if R.shape != (3, 3):
        raise ValueError(f"expected a (3, 3) rotation matrix, got shape {R.shape}")
    tr = np.trace(R)
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = np.array([0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s])
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = np.array([(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s])
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = np.array([(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s])
    else:
        s = 2.0 * np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = np.array([(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s])
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q


def quat_wxyz_to_xyzw(q: ArrayLike) -> Array:
    """wxyz -> xyzw (Pinocchio/Eigen order). Use only at that boundary."""
    q = np.asarray(q, dtype=np.float64)
    return np.concatenate([q[..., 1:], q[..., :1]], axis=-1)


def quat_xyzw_to_wxyz(q: ArrayLike) -> Array:
    """xyzw (Pinocchio/Eigen order) -> wxyz."""
    q = np.asarray(q, dtype=np.float64)
    return np.concatenate([q[..., 3:], q[..., :3]], axis=-1)


def matrix_to_rot6d(R: ArrayLike) -> Array:
    """Rotation (..., 3, 3) -> 6-D representation (..., 6) = [first column; second column]."""
    R = np.asarray(R, dtype=np.float64)
    return np.concatenate([R[..., :, 0], R[..., :, 1]], axis=-1)


def rot6d_to_matrix(r6d: ArrayLike) -> Array:
    """6-D representation (..., 6) -> rotation (..., 3, 3) by Gram-Schmidt on the two columns."""
    r = np.asarray(r6d, dtype=np.float64)
    a1, a2 = r[..., :3], r[..., 3:6]
    n1 = np.linalg.norm(a1, axis=-1, keepdims=True)
    b1 = a1 / np.maximum(n1, _EPS)
    a2p = a2 - np.sum(b1 * a2, axis=-1, keepdims=True) * b1
    b2 = a2p / np.maximum(np.linalg.norm(a2p, axis=-1, keepdims=True), _EPS)
    b3 = np.cross(b1, b2)
    return np.stack([b1, b2, b3], axis=-1)


def skew(v: ArrayLike) -> Array:
    """(3,) -> (3, 3) cross-product matrix."""
    x, y, z = np.asarray(v, dtype=np.float64)
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def so3_exp(w: ArrayLike) -> Array:
    """Rotation vector (3,) in rad -> rotation matrix (3, 3) (Rodrigues)."""
    w = np.asarray(w, dtype=np.float64)
    th = float(np.linalg.norm(w))
    K = skew(w)
    if th < 1e-8:
        return np.eye(3) + K + 0.5 * K @ K
    return np.eye(3) + np.sin(th) / th * K + (1 - np.cos(th)) / th**2 * K @ K


def so3_log(R: ArrayLike) -> Array:
    """Rotation matrix (3, 3) -> rotation vector (3,) in rad, angle in [0, pi]."""
    R = np.asarray(R, dtype=np.float64)
    # Plain floats for the common case: called every control tick, where numpy's per-call
    # overhead on 3x3 data dominated (25 us -> about 3 us).
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R.tolist()
    cos = min(1.0, max(-1.0, (r00 + r11 + r22 - 1.0) / 2.0))
    th = math.acos(cos)
    vx, vy, vz = r21 - r12, r02 - r20, r10 - r01
    if th < 1e-6:
        return np.array([0.5 * vx, 0.5 * vy, 0.5 * vz])
    if np.pi - th < 1e-3:
        # Near pi the antisymmetric part vanishes; the symmetric part gives the axis exactly:
        # (R + R^T)/2 = cos(th) I + (1 - cos(th)) a a^T.
        v = np.array([vx, vy, vz])
        aaT = ((R + R.T) / 2.0 - cos * np.eye(3)) / (1.0 - cos)
        i = int(np.argmax(np.diag(aaT)))
        axis = aaT[:, i] / np.sqrt(max(aaT[i, i], _EPS))
        axis /= np.linalg.norm(axis)
        if np.dot(axis, v) < 0:
            axis = -axis
        return th * axis
    k = th / (2.0 * math.sin(th))
    return np.array([k * vx, k * vy, k * vz])


def rotation_angle(R: ArrayLike) -> float:
    """Angle (rad, in [0, pi]) of the rotation R (3, 3)."""
    return float(np.linalg.norm(so3_log(R)))


def is_rotation(R: ArrayLike, atol: float = 1e-6) -> bool:
    """True if R is a finite (3, 3) proper rotation: R^T R = I and det R = +1 within atol."""
    R = np.asarray(R, dtype=np.float64)
    if R.shape != (3, 3) or not np.all(np.isfinite(R)):
        return False
    return bool(np.allclose(R.T @ R, np.eye(3), atol=atol) and abs(np.linalg.det(R) - 1.0) < atol)


def quat_slerp(q0: ArrayLike, q1: ArrayLike, s: float) -> Array:
    """Spherical interpolation between unit quaternions (wxyz) at fraction s in [0, 1], shortest arc."""
    q0 = np.asarray(q0, dtype=np.float64)
    q1 = np.asarray(q1, dtype=np.float64)
    q0 = q0 / np.linalg.norm(q0)
    q1 = q1 / np.linalg.norm(q1)
    d = float(np.dot(q0, q1))
    if d < 0.0:
        q1, d = -q1, -d
    if d > 1.0 - 1e-9:
        q = q0 + s * (q1 - q0)
        return q / np.linalg.norm(q)
    th = np.arccos(d)
    return (np.sin((1 - s) * th) * q0 + np.sin(s * th) * q1) / np.sin(th)


def slerp(R0: ArrayLike, R1: ArrayLike, s: float) -> Array:
    """Interpolate rotations (3, 3) along the geodesic: R0 exp(s log(R0^T R1))."""
    R0 = np.asarray(R0, dtype=np.float64)
    R1 = np.asarray(R1, dtype=np.float64)
    return R0 @ so3_exp(s * so3_log(R0.T @ R1))


def interpolate_transform(T0: ArrayLike, T1: ArrayLike, s: float) -> Array:
    """Position linear, orientation slerp, at fraction s in [0, 1]."""
    T0 = np.asarray(T0, dtype=np.float64)
    T1 = np.asarray(T1, dtype=np.float64)
    return make_transform(slerp(T0[:3, :3], T1[:3, :3], s), (1 - s) * T0[:3, 3] + s * T1[:3, 3])


def transform_wrench(T_a_b: ArrayLike, wrench_b: ArrayLike) -> Array:
    """Express a wrench (6,) [f; tau] given in frame b (torque about b's origin) in frame a (about a's origin).

    f_a = R f_b, tau_a = R tau_b + p x (R f_b), with (R, p) = T_a_b.
    """
    T = np.asarray(T_a_b, dtype=np.float64)
    w = np.asarray(wrench_b, dtype=np.float64)
    R, p = T[:3, :3], T[:3, 3]
    f = R @ w[..., :3].T if w.ndim > 1 else R @ w[:3]
    if w.ndim > 1:
        f = f.T
        tau = w[..., 3:] @ R.T + np.cross(p, f)
    else:
        tau = R @ w[3:] + np.cross(p, f)
    return np.concatenate([f, tau], axis=-1)
