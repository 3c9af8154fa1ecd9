import json

import numpy as np
import pytest
import torch
from hypothesis import given
from hypothesis import strategies as st
from pydantic import ValidationError

from policies.diffusion import NoiseSchedule, x0_estimate
from policies.normalization import ActionNormalization, ForceNormalization
from policies.rebase import rebase_clean, rebase_noise, rebase_noisy, rebase_transform
from tests.policies.conftest import transforms

norms = st.builds(
    ActionNormalization,
    position_scale=st.floats(0.1, 50.0),
    position_offset=st.tuples(*[st.floats(-2, 2)] * 3),
    rotation_scale=st.floats(0.5, 2.0),
    rotation_offset=st.tuples(*[st.floats(-0.5, 0.5)] * 6),
    gripper_scale=st.floats(0.1, 10.0),
    gripper_offset=st.floats(-1, 1),
)


@given(norms, transforms, transforms, st.integers(0, 2**31 - 1))
def test_rebase_commutes_with_normalization(norm, T1, T2, seed):
    """normalize(rebase(unnormalize(a_n))) == A_n a_n + b_n with A_n = A."""
    A, b = rebase_transform(T1, T2)
    A_n, b_n = norm.rebase(A, b)
    assert np.array_equal(A_n, A)
    a_n = np.random.default_rng(seed).normal(0, 1, (6, 10))
    expected = norm.normalize(rebase_clean(norm.unnormalize(a_n), A, b))
    assert np.allclose(rebase_clean(a_n, A_n, b_n), expected, atol=1e-8 * (1 + norm.position_scale))


@given(norms, transforms, transforms, st.sampled_from(NoiseSchedule().timesteps))
def test_noisy_rebase_in_normalized_space_matches_clean_rebase_of_x0(norm, T1, T2, k):
    A_n, b_n = norm.rebase(*rebase_transform(T1, T2))
    ab = NoiseSchedule().alpha_bar(k)
    rng = np.random.default_rng(k)
    a_k, eps = rng.normal(0, 1, (2, 5, 10))
    lhs = rebase_clean(x0_estimate(a_k, eps, ab), A_n, b_n)
    rhs = x0_estimate(rebase_noisy(a_k, A_n, b_n, ab), rebase_noise(eps, A_n), ab)
    assert np.allclose(lhs, rhs, atol=1e-8 * (1 + norm.position_scale) / ab ** 0.5)


def test_per_axis_position_scaling_would_break_the_noise_rebase():
    """Why the model has ONE position scale: S A S^-1 is not orthogonal for per-axis S."""
    T2 = np.eye(4)
    T2[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    A, _ = rebase_transform(np.eye(4), T2)
    S = np.diag([1.0, 4.0, 1.0] + [1.0] * 7)
    A_per_axis = S @ A @ np.linalg.inv(S)
    assert not np.allclose(A_per_axis @ A_per_axis.T, np.eye(10), atol=1e-3)
    norm = ActionNormalization(position_scale=4.0)
    A_n, _ = norm.rebase(A, np.zeros(10))
    assert np.allclose(A_n @ A_n.T, np.eye(10))


def test_fit_maps_positions_and_gripper_into_unit_box(rng):
    a = rng.normal(0, 1, (500, 10))
    a[:, 0] *= 0.3
    a[:, 1] = a[:, 1] * 0.05 + 0.4
    a[:, 9] = rng.uniform(0.0, 0.08, 500)
    norm = ActionNormalization.fit(a)
    a_n = norm.normalize(a)
    assert np.all(np.abs(a_n[:, :3]) <= 1 + 1e-9) and np.isclose(np.abs(a_n[:, :3]).max(), 1.0)
    assert np.isclose(a_n[:, 9].min(), -1) and np.isclose(a_n[:, 9].max(), 1)
    assert np.array_equal(a_n[:, 3:9], a[:, 3:9])
    assert np.allclose(norm.unnormalize(a_n), a)


def test_torch_in_torch_out():
    norm = ActionNormalization(position_scale=3.0, position_offset=(0.1, -0.2, 0.3), gripper_scale=2.0)
    a = torch.randn(4, 10, dtype=torch.float64)
    out = norm.normalize(a)
    assert isinstance(out, torch.Tensor) and out.dtype == torch.float64
    assert np.allclose(out.numpy(), norm.normalize(a.numpy()))
    assert torch.allclose(norm.unnormalize(out), a)


def test_stats_serialise_through_json():
    norm = ActionNormalization(position_scale=3.0, position_offset=(0.1, -0.2, 0.3), gripper_offset=0.5)
    assert ActionNormalization.model_validate(json.loads(json.dumps(norm.model_dump(mode="json")))) == norm
    f = ForceNormalization(lower=(-10,) * 6, upper=(10, 10, 20, 1, 1, 1))
    assert ForceNormalization.model_validate_json(f.model_dump_json()) == f


def test_invalid_stats_name_the_field():
    with pytest.raises(ValidationError, match="position_scale"):
        ActionNormalization(position_scale=0.0)
    with pytest.raises(ValidationError, match="Fz"):
        ForceNormalization(lower=(-1, -1, 5, -1, -1, -1), upper=(1, 1, 1, 1, 1, 1))


def test_force_bounds_map_to_unit_interval_and_saturate():
    f = ForceNormalization(lower=(-20, -20, -40, -2, -2, -2), upper=(20, 20, 40, 2, 2, 2))
    w = np.array([[-20, 0, 40, 1, -2, 0], [100, -100, 0, 0, 0, 5]], dtype=np.float64)
    out = f.normalize(w)
    assert np.allclose(out[0], [-1, 0, 1, 0.5, -1, 0])
    assert np.allclose(out[1], [1, -1, 0, 0, 0, 1])
