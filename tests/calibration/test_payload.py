"""Payload identification: recovers a known payload, reports residuals, refuses degenerate pose sets."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from calibration.payload import (
    PayloadCalibration,
    compensate,
    identify_payload,
    payload_wrench,
)
from lag_hw import ConfigurationError, WrenchSample
from lag_hw.geometry import so3_exp

TRUE = PayloadCalibration(mass=0.5, com=(0.008, -0.004, 0.045), force_bias=(0.3, -0.2, 1.1),
                          torque_bias=(0.01, 0.02, -0.03))


def random_rotations(n, rng):
    return np.stack([so3_exp(rng.normal(size=3) * 1.5) for _ in range(n)])


def readings(cal, Rs, noise=0.0, rng=None):
    W = np.stack([payload_wrench(cal, R) for R in Rs])
    if noise:
        W = W + rng.normal(scale=noise, size=W.shape)
    return W


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 10_000))
def test_recovers_a_known_payload_exactly_without_noise(seed):
    rng = np.random.default_rng(seed)
    Rs = random_rotations(8, rng)
    fit = identify_payload(readings(TRUE, Rs), Rs)
    c = fit.calibration
    assert c.mass == pytest.approx(0.5, abs=1e-9)
    np.testing.assert_allclose(c.com, TRUE.com, atol=1e-9)
    np.testing.assert_allclose(c.force_bias, TRUE.force_bias, atol=1e-9)
    np.testing.assert_allclose(c.torque_bias, TRUE.torque_bias, atol=1e-9)
    assert c.force_residual_rms < 1e-9 and c.n_poses == 8


def test_noisy_fit_is_within_tolerance_and_reports_residuals():
    rng = np.random.default_rng(1)
    Rs = random_rotations(20, rng)
    fit = identify_payload(readings(TRUE, Rs, noise=0.02, rng=rng), Rs)
    c = fit.calibration
    assert abs(c.mass - 0.5) / 0.5 < 0.02
    assert np.linalg.norm(np.subtract(c.com, TRUE.com)) < 2e-3
    assert 0.005 < c.force_residual_rms < 0.05
    assert fit.residuals.shape == (20, 6)


def test_compensation_removes_payload_and_bias():
    R = so3_exp([0.3, -0.7, 0.2])
    external = np.array([1.0, -2.0, 3.0, 0.1, 0.2, -0.3])
    raw = payload_wrench(TRUE, R) + external
    s = WrenchSample(t=0.0, force=raw[:3], torque=raw[3:], frame="ft_sensor")
    np.testing.assert_allclose(compensate(s, TRUE, R).wrench, external, atol=1e-12)
    with pytest.raises(ConfigurationError, match="frame"):
        compensate(WrenchSample(t=0.0, force=raw[:3], torque=raw[3:], frame="other"), TRUE, R)


def test_too_few_poses_refused():
    Rs = random_rotations(5, np.random.default_rng(0))
    with pytest.raises(ConfigurationError, match="at least 6"):
        identify_payload(readings(TRUE, Rs), Rs)


def test_rotations_about_the_gravity_axis_only_are_refused():
    Rs = np.stack([so3_exp([0, 0, a]) for a in np.linspace(0, 2 * np.pi, 12, endpoint=False)])
    with pytest.raises(ConfigurationError, match="degenerate"):
        identify_payload(readings(TRUE, Rs), Rs)


def test_round_trip_through_yaml(tmp_path):
    p = TRUE.save(tmp_path / "ft.yaml")
    assert PayloadCalibration.load(p) == TRUE
    (tmp_path / "bad.yaml").write_text("mass: -1\ncom: [0, 0, 0]\nforce_bias: [0,0,0]\ntorque_bias: [0,0,0]\n")
    with pytest.raises(ConfigurationError, match="mass"):
        PayloadCalibration.load(tmp_path / "bad.yaml")
