"""Torque QP: limits, rate, next-state joint bounds, bound clamping and the counted fallback."""

from __future__ import annotations

import numpy as np

from controllers.config import QPConfig
from controllers.qp import TorqueQP
from controllers.safety import TorqueLimiter

TAU_MAX = np.array([87.0] * 4 + [12.0] * 3)
DQ_MAX = np.array([2.175] * 4 + [2.61] * 3)
DT = 0.001


def _qp(panda_model, **kw):
    # OSQP's time limit is wall-clock: generous here so a loaded machine cannot change the result
    kw.setdefault("time_limit", 0.01)
    return TorqueQP(7, DT, panda_model.q_min, panda_model.q_max, DQ_MAX, QPConfig(**kw))


def test_free_space_solution_is_the_clipped_impedance_torque(panda_model):
    qp = _qp(panda_model)
    q = np.array([0.0, -0.5, 0.0, -2.0, 0.0, 1.5, 0.7])
    t = panda_model.compute(q, np.zeros(7))
    lim = TorqueLimiter(TAU_MAX, 1000.0, DT)
    lo, hi = lim.bounds(t.gravity)
    tau_d = t.gravity + np.array([5.0, -0.3, 0.2, 3.0, 0.0, 0.1, -2.0])
    tau, used = qp.solve(tau_d, lo, hi, q, np.zeros(7), t.Minv, t.bias)
    assert used
    np.testing.assert_allclose(tau, np.clip(tau_d, lo, hi))
    assert np.all(np.abs(tau - t.gravity) <= 1.0 + 1e-12)


def test_velocity_rows_brake_a_joint_heading_into_its_limit(panda_model):
    qp = _qp(panda_model, position_horizon=0.05)
    q = np.array([0.0, -0.5, 0.0, -2.0, 0.0, 1.5, 0.7])
    q[0] = panda_model.q_max[0] - 0.02
    dq = np.zeros(7)
    dq[0] = 0.45  # towards a limit 0.02 rad away: the allowed next velocity is 0.02 / 0.05 = 0.4 rad/s
    t = panda_model.compute(q, dq)
    lo, hi = -TAU_MAX, TAU_MAX  # no rate limit for this check
    tau_d = t.bias.copy()
    tau_d[0] += 50.0  # the impedance torque would accelerate further
    tau, used = qp.solve(tau_d, lo, hi, q, dq, t.Minv, t.bias)
    assert used and qp.stats.solves >= 1
    dq_next = dq + t.Minv @ (tau - t.bias) * DT
    v_hi = min(DQ_MAX[0], (panda_model.q_max[0] - q[0]) / 0.05)
    assert dq_next[0] <= v_hi + 1e-3
    assert np.all(np.abs(tau) <= TAU_MAX + 1e-9)
    # where braking to the bound needs more torque than allowed, the QP (slack) or its
    # fallback still brakes: the joint decelerates instead of following the impedance torque
    dq[0] = 1.5
    t = panda_model.compute(q, dq)
    tau, used = qp.solve(tau_d, lo, hi, q, dq, t.Minv, t.bias)
    dq_next = dq + t.Minv @ (tau - t.bias) * DT
    assert dq_next[0] < dq[0] and tau[0] < 0 and np.all(np.abs(tau) <= TAU_MAX)


def test_inconsistent_bounds_are_clamped_and_result_stays_in_the_box(panda_model):
    qp = _qp(panda_model)
    q = np.array([0.0, -0.5, 0.0, -2.0, 0.0, 1.5, 0.7])
    dq = np.full(7, 3.0)  # faster than dq_max on every joint: velocity rows infeasible within the box
    t = panda_model.compute(q, dq)
    lo, hi = TorqueLimiter(TAU_MAX, 1000.0, DT).bounds(np.zeros(7))
    tau, _ = qp.solve(np.full(7, 100.0), lo, hi, q, dq, t.Minv, t.bias)
    assert np.all(np.isfinite(tau)) and np.all(tau >= lo - 1e-12) and np.all(tau <= hi + 1e-12)


def test_nonfinite_input_falls_back_counted_and_never_returns_nan(panda_model):
    qp = _qp(panda_model)
    q = np.array([0.0, -0.5, 0.0, -2.0, 0.0, 1.5, 0.7])
    t = panda_model.compute(q, np.full(7, 3.0))
    lo, hi = TorqueLimiter(TAU_MAX, 1000.0, DT).bounds(np.zeros(7))
    Minv = t.Minv.copy()
    Minv[2, 2] = np.nan
    tau, used = qp.solve(np.full(7, 1.0), lo, hi, q, np.full(7, 3.0), Minv, t.bias)
    assert not used and qp.stats.fallbacks == 1
    np.testing.assert_allclose(tau, np.clip(np.full(7, 1.0), lo, hi))
    # the limiter is the last gate: a NaN torque never leaves it
    out = TorqueLimiter(TAU_MAX, 1000.0, DT).apply(np.array([np.nan, 1, 2, 3, 4, 5, np.inf]), np.zeros(7))
    assert np.all(np.isfinite(out)) and out[0] == 0.0 and out[6] == 0.0


def test_time_limit_reached_counts_a_fallback(panda_model):
    qp = _qp(panda_model, time_limit=1e-9, max_iter=1)
    q = np.array([0.0, -0.5, 0.0, -2.0, 0.0, 1.5, 0.7])
    dq = np.full(7, 3.0)
    t = panda_model.compute(q, dq)
    lo, hi = -TAU_MAX, TAU_MAX
    tau, used = qp.solve(np.full(7, 50.0), lo, hi, q, dq, t.Minv, t.bias)
    assert not used and qp.stats.fallbacks == 1 and qp.stats.last_status != "solved"
    assert np.all(np.isfinite(tau))
