"""The LAG loop against its defining equivalences, with analytic toy denoisers (float64 torch)."""

import math

import numpy as np
import pytest
import torch

from lag_hw.errors import ConfigurationError
from lag_hw.geometry import make_transform, so3_exp
from policies.diffusion import NoiseSchedule, ddim_sample, ddim_step
from policies.fusion import (
    FusionPlan,
    constant_weights,
    lag_sample,
    latency_weights,
    no_rebase_plan,
    segment_start,
    synchronous_sample,
)
from policies.normalization import ActionNormalization
from policies.rebase import identity_rebase, inverse_rebase, rebase_clean, rebase_noise, rebase_noisy, rebase_transform

SCHED = NoiseSchedule()
H_V, H_F = 100, 50


def toy_denoiser(mu: torch.Tensor, s: float, bend: float):
    """Gaussian-optimal eps towards mean trajectory mu, plus a nonlinear, frame-dependent term."""
    def eps(a, k):
        ab = SCHED.alpha_bar(k)
        return math.sqrt(1 - ab) * (a - math.sqrt(ab) * mu) / (ab * s * s + 1 - ab) + bend * torch.tanh(a) * a.sum(-1, keepdim=True) / 10
    return eps


@pytest.fixture
def setup():
    g = torch.Generator().manual_seed(7)
    vision = toy_denoiser(0.6 * torch.randn(H_V, 10, generator=g, dtype=torch.float64), 0.3, 0.2)
    force = toy_denoiser(0.6 * torch.randn(H_F, 10, generator=g, dtype=torch.float64), 0.2, -0.1)
    T1 = make_transform(so3_exp([0.2, -0.1, 0.4]), [0.4, 0.1, 0.3])
    T2 = make_transform(so3_exp([0.1, 0.3, 0.6]), [0.45, 0.05, 0.28])
    norm = ActionNormalization(position_scale=8.0, position_offset=(0.1, -0.2, 0.05), gripper_scale=20.0, gripper_offset=-0.4)
    A, b = norm.rebase(*rebase_transform(torch.tensor(T1), torch.tensor(T2)))
    a_T = torch.randn(H_V, 10, generator=g, dtype=torch.float64)
    return vision, force, A, b, a_T


def plan_with(A, b, w_V, start=15):
    return FusionPlan.build(H_V, H_F, start, A, b, w_V)


def lag_sample_kept_in_T2(vision_eps, force_eps, a_T, plan, clip_x0=None):
    """Reference variant: the full-horizon variable lives in T2; each network is queried in its own frame."""
    seg, A, b = plan.segment, plan.A, plan.b
    A12, b12 = inverse_rebase(A, b)
    wV, wF = torch.as_tensor(plan.w_V)[:, None], torch.as_tensor(plan.w_F)[:, None]
    a2 = rebase_noisy(a_T, A, b, SCHED.alpha_bar(SCHED.timesteps[0]))
    for k, k_prev in SCHED.step_pairs():
        ab = SCHED.alpha_bar(k)
        eps2 = rebase_noise(vision_eps(rebase_noisy(a2, A12, b12, ab), k), A)
        eps2[seg] = wV * eps2[seg] + wF * force_eps(a2[seg], k)
        a2 = ddim_step(SCHED, a2, eps2, k, k_prev, clip_x0)
    return a2[seg]


def test_latency_weights_follow_the_paper():
    w = latency_weights(50)
    assert w[0] == pytest.approx(0.8) and w[25] == pytest.approx(0.5) and w[49] == pytest.approx(0.8 - 0.6 * 49 / 50)
    assert np.all(np.diff(w) < 0)
    assert latency_weights(60)[55] == pytest.approx(0.2)  # held at the end value past i_max
    assert np.all(constant_weights(50) == 0.5)
    with pytest.raises(ConfigurationError):
        latency_weights(50, start=1.5)


def test_w_V_one_equals_vision_only_ddim(setup):
    vision, force, A, b, a_T = setup
    a0, seg = lag_sample(SCHED, vision, force, a_T, plan_with(A, b, np.ones(H_F)))
    ref = ddim_sample(SCHED, vision, a_T)
    assert torch.allclose(a0, ref, atol=1e-10)
    assert torch.allclose(seg, rebase_clean(ref[15:65], A, b), atol=1e-10)


def test_w_V_zero_equals_force_only_ddim_in_T2_from_rebased_noise(setup):
    vision, force, A, b, a_T = setup
    _, seg = lag_sample(SCHED, vision, force, a_T, plan_with(A, b, np.zeros(H_F)))
    a2_T = rebase_noisy(a_T[15:65], A, b, SCHED.alpha_bar(SCHED.timesteps[0]))
    assert torch.allclose(seg, ddim_sample(SCHED, force, a2_T), atol=1e-10)


def test_keeping_the_trajectory_in_T2_gives_the_same_waypoints(setup):
    vision, force, A, b, a_T = setup
    plan = plan_with(A, b, latency_weights(H_F))
    _, seg = lag_sample(SCHED, vision, force, a_T, plan)
    seg2 = lag_sample_kept_in_T2(vision, force, a_T, plan)
    assert torch.allclose(seg, seg2, atol=1e-9)
    # and it is a real fusion: neither policy alone
    _, only_v = lag_sample(SCHED, vision, force, a_T, plan_with(A, b, np.ones(H_F)))
    assert (seg - only_v).abs().max() > 1e-2


def test_x0_clipping_breaks_the_frame_equivalence(setup):
    """Why composed sampling must not clip: clipping in T1 and in T2 are different computations."""
    vision, force, A, b, a_T = setup
    plan = plan_with(A, b, latency_weights(H_F))
    _, seg = lag_sample(SCHED, vision, force, a_T, plan, clip_x0=1.0)
    seg2 = lag_sample_kept_in_T2(vision, force, a_T, plan, clip_x0=1.0)
    assert (seg - seg2).abs().max() > 1e-3


def test_segment_is_chosen_by_elapsed_time(setup):
    vision, force, A, b, a_T = setup
    assert segment_start(1.0, 1.3) == 15 and segment_start(2.0, 2.209) == 10 and segment_start(0.0, 0.0) == 0
    # with w_V = 0 the output depends on the initial noise of the chosen segment only
    start = segment_start(5.0, 5.4)
    plan = plan_with(A, b, np.zeros(H_F), start=start)
    _, seg = lag_sample(SCHED, vision, force, a_T, plan)
    perturbed = a_T.clone()
    perturbed[:start] += 1.0
    perturbed[start + H_F:] -= 1.0
    assert torch.allclose(lag_sample(SCHED, vision, force, perturbed, plan)[1], seg, atol=1e-12)
    perturbed[start] += 1.0
    assert not torch.allclose(lag_sample(SCHED, vision, force, perturbed, plan)[1], seg)


def test_force_horizon_outside_the_vision_horizon_raises(setup):
    _, _, A, b, _ = setup
    plan_with(A, b, latency_weights(H_F), start=50)  # the last segment that fits
    with pytest.raises(ConfigurationError, match="does not fit"):
        plan_with(A, b, latency_weights(H_F), start=segment_start(0.0, 1.02))
    with pytest.raises(ConfigurationError, match="precedes"):
        segment_start(1.0, 0.9)
    with pytest.raises(ConfigurationError, match="shape"):
        FusionPlan.build(H_V, H_F, 0, A, b, np.ones(10))


def test_no_rebase_ablation_uses_identity(setup):
    vision, force, A, b, a_T = setup
    plan = no_rebase_plan(plan_with(A, b, latency_weights(H_F)))
    I, z = identity_rebase(A)
    assert torch.equal(plan.A, I) and torch.equal(plan.b, z)
    a0, seg = lag_sample(SCHED, vision, force, a_T, plan)
    assert torch.allclose(seg, a0[15:65])
    _, seg_lag = lag_sample(SCHED, vision, force, a_T, plan_with(A, b, latency_weights(H_F)))
    assert (seg - seg_lag).abs().max() > 1e-2


def test_synchronous_composition_eq2(setup):
    vision, force, A, b, a_T = setup
    g = torch.Generator().manual_seed(3)
    mu = torch.randn(H_F, 10, generator=g, dtype=torch.float64)
    e1, e2 = toy_denoiser(mu, 0.3, 0.0), toy_denoiser(-mu, 0.3, 0.0)
    x = a_T[:H_F]
    # equal weights of two Gaussian denoisers with means +-mu: the composite aims at 0
    out = synchronous_sample(SCHED, [e1, e2], [2.0, 2.0], x)
    assert torch.allclose(out, synchronous_sample(SCHED, [toy_denoiser(0 * mu, 0.3, 0.0)], [1.0], x), atol=1e-10)
    # with T1 == T2 and start 0 the LAG loop restricted to the force horizon is Eq. 2 per index
    I, z = identity_rebase(a_T)
    w = constant_weights(H_F, 0.5)
    seg = lag_sample(SCHED, e1, e2, x, FusionPlan.build(H_F, H_F, 0, I, z, w))[1]
    assert torch.allclose(seg, out, atol=1e-10)
    with pytest.raises(ConfigurationError):
        synchronous_sample(SCHED, [e1], [0.0], x)


def test_numpy_inputs_work_too(setup):
    vision, force, A, b, a_T = setup
    to_np = lambda f: (lambda a, k: f(torch.from_numpy(a), k).numpy())  # noqa: E731
    plan_np = FusionPlan.build(H_V, H_F, 15, A.numpy(), b.numpy(), latency_weights(H_F))
    _, seg_np = lag_sample(SCHED, to_np(vision), to_np(force), a_T.numpy(), plan_np)
    _, seg = lag_sample(SCHED, vision, force, a_T, plan_with(A, b, latency_weights(H_F)))
    assert isinstance(seg_np, np.ndarray) and np.allclose(seg_np, seg.numpy(), atol=1e-12)
