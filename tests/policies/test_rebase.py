import numpy as np
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from policies.diffusion import NoiseSchedule, x0_estimate
from policies.rebase import inverse_rebase, rebase_clean, rebase_noise, rebase_noisy, rebase_transform
from tests.policies.conftest import transforms

SCHED = NoiseSchedule()
seeds = st.integers(0, 2**31 - 1)


def _actions(seed: int, H: int = 7) -> np.ndarray:
    return np.random.default_rng(seed).normal(0, 1, (H, 10))


@given(transforms, transforms)
def test_A_is_orthogonal_block_rotation(T1, T2):
    A, b = rebase_transform(T1, T2)
    assert np.allclose(A @ A.T, np.eye(10), atol=1e-12)
    R = (np.linalg.inv(T2) @ T1)[:3, :3]
    for blk in range(3):
        assert np.allclose(A[3 * blk:3 * blk + 3, 3 * blk:3 * blk + 3], R, atol=1e-12)
    assert A[9, 9] == 1.0 and np.all(b[3:] == 0)
    assert np.allclose(b[:3], (np.linalg.inv(T2) @ T1)[:3, 3], atol=1e-12)


@given(transforms, seeds)
def test_same_pose_gives_identity(T, seed):
    A, b = rebase_transform(T, T)
    assert np.allclose(A, np.eye(10), atol=1e-12) and np.allclose(b, 0, atol=1e-12)
    a = _actions(seed)
    assert np.allclose(rebase_clean(a, A, b), a, atol=1e-12)


@given(transforms, transforms, seeds, st.sampled_from(SCHED.timesteps))
def test_x0_of_rebased_variables_is_rebased_x0(T1, T2, seed, k):
    """Paper Eq. 6-7: rebasing the x0 estimate == x0 estimate of (rebased a_k, rebased eps), for every k."""
    A, b = rebase_transform(T1, T2)
    rng = np.random.default_rng(seed)
    a_k, eps = rng.normal(0, 1, (2, 9, 10))
    ab = SCHED.alpha_bar(k)
    lhs = rebase_clean(x0_estimate(a_k, eps, ab), A, b)
    rhs = x0_estimate(rebase_noisy(a_k, A, b, ab), rebase_noise(eps, A), ab)
    assert np.allclose(lhs, rhs, atol=1e-9 / ab ** 0.5)


@given(transforms, transforms, seeds, st.floats(1e-4, 1.0))
def test_round_trip_1_2_1(T1, T2, seed, ab):
    A12, b12 = rebase_transform(T1, T2)
    A21, b21 = rebase_transform(T2, T1)
    Ai, bi = inverse_rebase(A12, b12)
    assert np.allclose(Ai, A21, atol=1e-12) and np.allclose(bi, b21, atol=1e-9)
    a = _actions(seed)
    assert np.allclose(rebase_clean(rebase_clean(a, A12, b12), A21, b21), a, atol=1e-9)
    assert np.allclose(rebase_noisy(rebase_noisy(a, A12, b12, ab), A21, b21, ab), a, atol=1e-9)
    assert np.allclose(rebase_noise(rebase_noise(a, A12), A21), a, atol=1e-12)


@given(transforms, transforms)
def test_noise_covariance_preserved(T1, T2):
    A, _ = rebase_transform(T1, T2)
    assert np.allclose(A @ np.eye(10) @ A.T, np.eye(10), atol=1e-12)


def test_noise_covariance_preserved_empirically(rng):
    A, _ = rebase_transform(np.eye(4), np.linalg.inv(np.array([[0, -1, 0, 0.3], [1, 0, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])))
    eps = rng.normal(0, 1, (200_000, 10))
    cov = np.cov(rebase_noise(eps, A).T)
    assert np.allclose(cov, np.eye(10), atol=0.02)


def test_rebase_is_applied_per_step_on_the_last_axis(rng):
    A, b = rebase_transform(np.eye(4), np.linalg.inv(np.array([[0, -1, 0, 0.3], [1, 0, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])))
    a = rng.normal(0, 1, (3, 5, 10))
    out = rebase_clean(a, A, b)
    assert out.shape == a.shape
    assert np.allclose(out[2, 4], A @ a[2, 4] + b)


@settings(max_examples=25)
@given(transforms, transforms, seeds, st.floats(1e-3, 1.0))
def test_torch_matches_numpy_and_stays_torch(T1, T2, seed, ab):
    A, b = rebase_transform(T1, T2)
    At, bt = rebase_transform(torch.tensor(T1), torch.tensor(T2))
    assert isinstance(At, torch.Tensor) and At.dtype == torch.float64
    assert np.allclose(At.numpy(), A, atol=1e-12) and np.allclose(bt.numpy(), b, atol=1e-12)
    a = _actions(seed)
    ta = torch.tensor(a)
    for fn_np, fn_t in ((lambda x: rebase_clean(x, A, b), lambda x: rebase_clean(x, At, bt)),
                        (lambda x: rebase_noisy(x, A, b, ab), lambda x: rebase_noisy(x, At, bt, ab)),
                        (lambda x: rebase_noise(x, A), lambda x: rebase_noise(x, At))):
        out = fn_t(ta)
        assert isinstance(out, torch.Tensor)
        assert np.allclose(out.numpy(), fn_np(a), atol=1e-12)


def test_batched_transforms_and_alpha_bar(rng):
    T1 = np.stack([np.eye(4)] * 2)
    T2 = np.stack([np.eye(4), np.eye(4)])
    T2[1, :3, 3] = [0.1, 0.2, 0.3]
    A, b = rebase_transform(T1, T2)
    assert A.shape == (2, 10, 10) and b.shape == (2, 10)
    a = rng.normal(0, 1, (2, 4, 10))
    out = rebase_noisy(a, A, b, np.array([1.0, 0.25]))
    assert np.allclose(out[0], a[0])
    assert np.allclose(out[1, :, :3], a[1, :, :3] - 0.5 * np.array([0.1, 0.2, 0.3]))
