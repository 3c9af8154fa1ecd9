"""Impedance law: gains validation, ramped gain changes, error clipping, damping, compensation."""

from __future__ import annotations

import numpy as np
import pytest

from controllers.config import (CompensationConfig, ControllerConfig, ImpedanceGains, LimitsConfig,
                                parse_controller_config)
from controllers.impedance import CartesianImpedance, GainRamp
from lag_hw.errors import ConfigurationError
from lag_hw.geometry import make_transform, so3_exp

Q = np.array([0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398])


@pytest.mark.parametrize("bad", [
    {"translational_stiffness": (-1.0, 300.0, 300.0)},
    {"rotational_stiffness": (20.0, float("nan"), 20.0)},
    {"translational_stiffness": (float("inf"), 1.0, 1.0)},
    {"damping_ratio": -0.5},
    {"nullspace_stiffness": float("nan")},
    {"damping_model": "magic"},
])
def test_bad_gains_refused_with_field_path(bad):
    imp = CartesianImpedance(ImpedanceGains(), LimitsConfig(), CompensationConfig(), Q)
    before = imp.gains.current
    field = next(iter(bad))
    with pytest.raises(ConfigurationError, match=f"gains.{field}"):
        imp.set_gains(bad)
    np.testing.assert_array_equal(imp.gains.current, before)


def test_config_errors_name_the_field_path():
    with pytest.raises(ConfigurationError, match=r"controller.safety.max_tcp_speed"):
        parse_controller_config({"safety": {"max_tcp_speed": -1}})
    with pytest.raises(ConfigurationError, match=r"controller.limits.torque_rate"):
        parse_controller_config({"limits": {"torque_rate": 5}})  # unknown key
    with pytest.raises(ConfigurationError, match="workspace_min"):
        parse_controller_config({"safety": {"workspace_min": (1, 0, 0), "workspace_max": (0, 1, 1)}})
    assert parse_controller_config({"gains": {"damping_ratio": 0.7}}).gains.damping_ratio == 0.7


def test_gains_ramp_linearly_not_stepped():
    ramp = GainRamp(ImpedanceGains(), ramp_time=0.5)
    ramp.set({"translational_stiffness": (500.0, 300.0, 100.0)})
    k = [ramp.advance(0.001)[:3].copy() for _ in range(600)]
    k = np.array(k)
    steps = np.abs(np.diff(k, axis=0))
    assert steps.max() <= 200.0 * 0.001 / 0.5 + 1e-9  # never more than the linear ramp step
    np.testing.assert_allclose(k[249], [400.0, 300.0, 200.0], atol=1e-6)  # halfway at 0.25 s
    np.testing.assert_allclose(k[-1], [500.0, 300.0, 100.0])


def test_error_clipping_and_static_force(panda_model):
    gains = ImpedanceGains(nullspace_stiffness=0.0)
    imp = CartesianImpedance(gains, LimitsConfig(), CompensationConfig(gravity=False, coriolis=False), Q)
    terms = panda_model.compute(Q, np.zeros(7))
    T = terms.T_base_tcp
    far = make_transform(so3_exp([0, 0, 2.0]) @ T[:3, :3], T[:3, 3] + [0.5, 0, 0])
    e = imp.task_error(T, far)
    np.testing.assert_allclose(np.linalg.norm(e[:3]), 0.1)
    np.testing.assert_allclose(np.linalg.norm(e[3:]), 0.5)
    np.testing.assert_allclose(e[3:], [0, 0, 0.5], atol=1e-9)
    tau = imp.step(terms, far, 0.001)
    # at rest, with no nullspace and no compensation: tau = J^T K e exactly
    K = np.array([*gains.translational_stiffness, *gains.rotational_stiffness])
    np.testing.assert_allclose(tau, terms.J.T @ (K * e), atol=1e-9)


def test_damping_models(panda_model):
    dq = np.full(7, 0.2)
    terms = panda_model.compute(Q, dq)
    comp = CompensationConfig(gravity=False, coriolis=False)
    for model in ("unit_mass", "mass_aware"):
        g = ImpedanceGains(damping_model=model, nullspace_stiffness=0.0)
        imp = CartesianImpedance(g, LimitsConfig(), comp, Q)
        imp.step(terms, terms.T_base_tcp, 0.001)
        K = np.array([*g.translational_stiffness, *g.rotational_stiffness])
        v = terms.J @ dq
        Lam = np.linalg.inv(terms.J @ terms.Minv @ terms.J.T)
        D = 2 * np.sqrt(K) if model == "unit_mass" else 2 * np.sqrt(K * np.diag(Lam))
        # the discrete-time stability cap: trace(D Lambda^-1) dt <= 1
        load = 0.001 * D @ np.diag(np.linalg.inv(Lam))
        if model == "mass_aware":
            assert load < 1.0  # at the home pose the cap does not bind
        else:
            assert load > 1.0  # unit-mass rotational damping on the light wrist would be near-unstable at 1 kHz
        np.testing.assert_allclose(imp.last.force, -D / max(1.0, load) * v, rtol=1e-5)


def test_compensation_switches_and_nullspace_clamp(panda_model):
    dq = np.full(7, 0.3)
    terms = panda_model.compute(Q, dq)
    zero = ImpedanceGains(translational_stiffness=(0, 0, 0), rotational_stiffness=(0, 0, 0), nullspace_stiffness=0)
    for grav, cor, want in [(True, True, terms.bias), (True, False, terms.gravity),
                            (False, True, terms.bias - terms.gravity), (False, False, np.zeros(7))]:
        imp = CartesianImpedance(zero, LimitsConfig(), CompensationConfig(gravity=grav, coriolis=cor), Q)
        tau = imp.step(terms, terms.T_base_tcp, 0.001)
        np.testing.assert_allclose(tau, want, atol=1e-9)  # zero gains: zero task force
    big = ImpedanceGains(translational_stiffness=(0, 0, 0), rotational_stiffness=(0, 0, 0),
                         nullspace_stiffness=100.0, nullspace_torque_max=5.0)
    imp = CartesianImpedance(big, LimitsConfig(), CompensationConfig(gravity=False, coriolis=False), Q + 1.0)
    imp.step(panda_model.compute(Q, np.zeros(7)), terms.T_base_tcp, 0.001)
    assert np.abs(imp.last.nullspace).max() <= 5.0 + 1e-12
    assert np.abs(imp.last.nullspace).max() > 1.0


def test_default_config_values_are_the_reference_ones():
    c = ControllerConfig()
    assert c.limits.max_torque_rate == 1000.0 and c.safety.max_tcp_speed == 0.25
    assert c.limits.max_position_error == 0.1 and c.limits.max_orientation_error == 0.5
    assert c.gains.nullspace_torque_max == 5.0 and c.gains.damping_ratio == 1.0
