"""Safety layer of the impedance controller.

Pieces, in the order a tick uses them:

- :class:`TargetShaper`: clips the target into the workspace box and moves the
  commanded target towards it at no more than the TCP speed limits (a 0.5 m jump
  becomes a 0.25 m/s ramp).
- :func:`joint_limit_repulsion`: a spring-damper pushing away from the joint limits
  inside a soft zone before the hard limits.
- :class:`TorqueLimiter`: the per-tick torque box (limits and rate) used by the QP and
  applied again after it; the last gate before the arm, it never lets a non-finite value out.
- :class:`FaultLatch`: hard violations (joint / workspace limits crossed, contact
  reflex, consecutive overruns, controller exception) latch a fault; only an explicit,
  bounded :meth:`FaultLatch.recover` clears it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from controllers.config import SafetyConfig
from lag_hw.errors import SafetyViolationError
from lag_hw.geometry import so3_exp, so3_log

Array = NDArray[np.float64]


class TargetShaper:
    """Workspace clip and speed limit applied to the target, tick by tick.

    ``step(T_raw, dt)`` returns the commanded target (4, 4): its position moves at most
    ``max_tcp_speed * dt`` (m) and its orientation at most ``max_tcp_angular_speed * dt``
    (rad, along the geodesic) towards the clipped raw target per call.
    """

    def __init__(self, config: SafetyConfig, T_start: Array) -> None:
        self.config = config
        self.lo = np.array(config.workspace_min)
        self.hi = np.array(config.workspace_max)
        self._lo_tol = self.lo - config.workspace_tolerance
        self._hi_tol = self.hi + config.workspace_tolerance
        self._v, self._w = config.max_tcp_speed, config.max_tcp_angular_speed
        self.T = np.array(T_start, dtype=np.float64)

    def reset(self, T: Array) -> None:
        self.T = np.array(T, dtype=np.float64)

    def step(self, T_raw: Array, dt: float) -> Array:
        T = self.T
        p_goal = np.minimum(np.maximum(T_raw[:3, 3], self.lo), self.hi)
        dp = p_goal - T[:3, 3]
        n = math.sqrt(float(dp @ dp))
        max_step = self._v * dt
        if n <= max_step:
            T[:3, 3] = p_goal  # in place: no allocation per tick (reset() copies its input)
        else:
            T[:3, 3] += dp * (max_step / n)
        R = T_raw[:3, :3]
        if R.tolist() != T[:3, :3].tolist():  # plain lists: cheaper than numpy on 3x3
            w = so3_log(R @ T[:3, :3].T)
            th = math.sqrt(float(w @ w))
            max_rot = self._w * dt
            if th > max_rot:
                R = so3_exp(w * (max_rot / th)) @ T[:3, :3]
            T[:3, :3] = R
        return T

    def inside_workspace(self, p: Array) -> bool:
        x, y, z = p.tolist()  # plain floats: cheaper than numpy for 3 values
        (x0, y0, z0), (x1, y1, z1) = self._lo_tol.tolist(), self._hi_tol.tolist()
        return x0 <= x <= x1 and y0 <= y <= y1 and z0 <= z <= z1


def joint_limit_repulsion(q: Array, dq: Array, q_min: Array, q_max: Array, config: SafetyConfig) -> Array:
    """Soft-zone torque (n,) N m: k (depth into the zone) away from the limit, minus damping in the zone."""
    m = config.joint_soft_margin
    if ((q > q_min + m) & (q < q_max - m)).all():
        return np.zeros_like(q)  # the common case: no joint in a soft zone
    depth_lo = np.maximum((q_min + m) - q, 0.0)
    depth_hi = np.maximum(q - (q_max - m), 0.0)
    in_zone = (depth_lo > 0) | (depth_hi > 0)
    k, d = config.joint_repulsion_stiffness, config.joint_repulsion_damping
    return k * (depth_lo - depth_hi) - np.where(in_zone, d * dq, 0.0)


class TorqueLimiter:
    """Torque box per tick: |tau| <= tau_max and |tau - tau_prev| <= max_rate * dt."""

    def __init__(self, tau_max: Array, max_rate: float, dt: float) -> None:
        self.tau_max = np.asarray(tau_max, dtype=np.float64)
        self._neg_tau_max = -self.tau_max
        self.max_step = float(max_rate) * float(dt)

    def bounds(self, tau_prev: Array) -> tuple[Array, Array]:
        lo = np.maximum(self._neg_tau_max, tau_prev - self.max_step)
        hi = np.minimum(self.tau_max, tau_prev + self.max_step)
        return lo, np.maximum(lo, hi)

    def apply(self, tau: Array, tau_prev: Array, box: tuple[Array, Array] | None = None) -> Array:
        """Clip tau into the box (default: ``bounds(tau_prev)``); non-finite entries keep tau_prev."""
        lo, hi = self.bounds(tau_prev) if box is None else box
        if not np.isfinite(tau).all():
            tau = np.where(np.isfinite(tau), tau, tau_prev)
        return np.minimum(np.maximum(tau, lo), hi)


@dataclass
class Fault:
    """A latched fault: what (``kind``), a readable message, and the loop time it latched (s)."""

    kind: str
    message: str
    t: float


FAULT_KINDS = ("joint_limit", "workspace", "tcp_speed", "contact_force", "overrun", "controller_exception")


@dataclass
class FaultLatch:
    """Latched faults with explicit, bounded recovery.

    ``trip`` latches the first fault (later ones are recorded in ``history``); while
    latched the controller holds. ``recover(check)`` runs ``check()`` (returns the list
    of conditions still violated); it succeeds only if none is, and at most
    ``max_attempts`` failing calls are allowed per fault before the latch is final.
    """

    max_attempts: int = 3
    fault: Fault | None = None
    history: list[Fault] = field(default_factory=list)
    failed_attempts: int = 0
    recoveries: int = 0

    @property
    def latched(self) -> bool:
        return self.fault is not None

    def trip(self, kind: str, message: str, t: float) -> bool:
        """Latch a fault; returns True if this call latched it (False if already latched)."""
        f = Fault(kind, message, t)
        self.history.append(f)
        if self.fault is None:
            self.fault = f
            self.failed_attempts = 0
            return True
        return False

    def recover(self, still_violated: list[str]) -> None:
        """Clear the latch if ``still_violated`` is empty; else count the attempt and raise."""
        if self.fault is None:
            return
        if self.failed_attempts >= self.max_attempts:
            raise SafetyViolationError(f"fault {self.fault.kind!r} ({self.fault.message}) stays latched: "
                                       f"{self.max_attempts} recovery attempts used")
        if still_violated:
            self.failed_attempts += 1
            raise SafetyViolationError(f"cannot recover from {self.fault.kind!r}: still {'; '.join(still_violated)} "
                                       f"(attempt {self.failed_attempts} of {self.max_attempts})")
        self.fault = None
        self.failed_attempts = 0
        self.recoveries += 1
