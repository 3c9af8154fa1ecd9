import math

import numpy as np
import pytest
import torch

from lag_hw.errors import ConfigurationError
from policies.diffusion import (
    NoiseSchedule,
    check_same_schedule,
    ddim_sample,
    ddim_step,
    denoising_loss,
    epsilon_fn,
    q_sample,
    to_epsilon,
    x0_estimate,
)

SCHED = NoiseSchedule()
EPS_SCHED = NoiseSchedule(prediction_type="epsilon")


def gaussian_eps(schedule: NoiseSchedule, mu, s: float):
    """Exact E[eps | a_k] for data N(mu, s^2 I): sqrt(1 - ab) (a_k - sqrt(ab) mu) / (ab s^2 + 1 - ab)."""
    def eps(a, k):
        ab = schedule.alpha_bar(k)
        return math.sqrt(1 - ab) * (a - math.sqrt(ab) * mu) / (ab * s * s + 1 - ab)
    return eps


def test_squaredcos_schedule_matches_its_definition():
    f = lambda t: math.cos((t + 0.008) / 1.008 * math.pi / 2) ** 2  # noqa: E731
    ab = SCHED.alphas_cumprod
    assert ab.shape == (100,) and np.all(np.diff(ab) < 0) and 0 < ab[-1] < 1e-5
    uncapped = SCHED.betas < 0.999
    k = np.nonzero(uncapped)[0]
    # without the cap, prod(1 - beta_i) telescopes to f((k+1)/K) / f(0)
    assert np.allclose(ab[k], [f((i + 1) / 100) / f(0) for i in k], rtol=1e-10)
    assert SCHED.betas.max() == 0.999


def test_ddim_timesteps_leading_spacing():
    assert SCHED.timesteps == (90, 80, 70, 60, 50, 40, 30, 20, 10, 0)
    assert SCHED.step_pairs()[-1] == (0, -1) and SCHED.alpha_bar(-1) == 1.0
    with pytest.raises(ValueError):
        SCHED.alpha_bar(100)


def test_mismatched_schedules_are_refused_with_the_field_named():
    check_same_schedule(NoiseSchedule(), NoiseSchedule())
    with pytest.raises(ConfigurationError, match="num_train_timesteps: 100 != 50"):
        check_same_schedule(NoiseSchedule(), NoiseSchedule(num_train_timesteps=50))
    with pytest.raises(ConfigurationError, match="beta_schedule"):
        check_same_schedule(NoiseSchedule(), NoiseSchedule(beta_schedule="linear"))


def test_q_sample_and_x0_estimate_invert_each_other(rng):
    a0, eps = rng.normal(0, 1, (2, 4, 50, 10))
    for k in (0, 37, 99):
        a_k = q_sample(SCHED, a0, eps, k)
        assert np.allclose(x0_estimate(a_k, eps, SCHED.alpha_bar(k)), a0, atol=1e-6 / SCHED.alpha_bar(k) ** 0.5)
    k = torch.tensor([0, 50, 99, 10])
    a_k = q_sample(SCHED, torch.tensor(a0), torch.tensor(eps), k)
    for i in range(4):
        assert np.allclose(a_k[i].numpy(), q_sample(SCHED, a0[i], eps[i], int(k[i])))


def test_ddim_with_exact_eps_follows_the_closed_form_map(rng):
    """Data N(mu, s^2 I): each DDIM step scales a_k - sqrt(ab_k) mu by a known factor g_k."""
    mu, s = rng.normal(0, 1, (50, 10)), 0.4
    a_T = rng.normal(0, 1, (8, 50, 10))
    G = 1.0
    for k, kp in SCHED.step_pairs():
        ab, abp = SCHED.alpha_bar(k), SCHED.alpha_bar(kp)
        G *= (math.sqrt(abp * ab) * s * s + math.sqrt((1 - abp) * (1 - ab))) / (ab * s * s + 1 - ab)
    expected = mu + G * (a_T - math.sqrt(SCHED.alpha_bar(90)) * mu)
    assert np.allclose(ddim_sample(SCHED, gaussian_eps(SCHED, mu, s), a_T), expected, atol=1e-10)


@pytest.mark.parametrize("s", [0.5, 1.0])
def test_fine_ddim_maps_noise_to_the_data_distribution(s):
    sched = NoiseSchedule(num_inference_steps=100)
    gen = np.random.default_rng(0)
    mu = np.linspace(-1, 1, 10)
    x = ddim_sample(sched, gaussian_eps(sched, mu, s), gen.normal(0, 1, (20000, 10)))
    assert np.allclose(x.mean(axis=0), mu, atol=0.03)
    assert np.allclose(x.std(axis=0), s, rtol=0.03)


def test_clip_x0_is_off_by_default_and_clips_when_asked():
    a = np.full((1, 3, 10), 2.0)
    eps = np.zeros_like(a)
    free = ddim_step(SCHED, a, eps, 0, -1)
    assert np.allclose(free, 2.0 / SCHED.alpha_bar(0) ** 0.5)
    assert np.allclose(ddim_step(SCHED, a, eps, 0, -1, clip_x0=1.0), 1.0)


def test_denoising_loss_of_the_bayes_optimal_predictor():
    """For N(mu, s^2 I) data the optimal eps predictor's MSE is E_k[ab s^2 / (ab s^2 + 1 - ab)]."""
    s = 0.5
    mu = torch.linspace(-1, 1, 10, dtype=torch.float64)
    a0 = mu + s * torch.randn(4000, 8, 10, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    table = torch.as_tensor(SCHED.alphas_cumprod)

    def oracle(a_k, k):
        ab = table[k][:, None, None]
        return (1 - ab).sqrt() * (a_k - ab.sqrt() * mu) / (ab * s * s + 1 - ab)

    loss = denoising_loss(EPS_SCHED, oracle, a0, torch.Generator().manual_seed(1)).item()
    ab = SCHED.alphas_cumprod
    expected = float(np.mean(ab * s * s / (ab * s * s + 1 - ab)))
    assert loss == pytest.approx(expected, rel=0.05)
    zero = denoising_loss(EPS_SCHED, lambda a, k: torch.zeros_like(a), a0, torch.Generator().manual_seed(1)).item()
    assert zero == pytest.approx(1.0, rel=0.02) and loss < zero


def _optimal_x0(mu, s, ab, a_k):
    """E[a0 | a_k] for a0 ~ N(mu, s^2 I)."""
    return mu + ab ** 0.5 * s * s * (a_k - ab ** 0.5 * mu) / (ab * s * s + 1 - ab)


def test_sample_prediction_loss_of_the_bayes_optimal_predictor():
    """The "sample" target is a0: the optimal predictor's MSE is E_k[s^2 (1 - ab) / (ab s^2 + 1 - ab)]."""
    assert SCHED.prediction_type == "sample"
    s = 0.5
    mu = torch.linspace(-1, 1, 10, dtype=torch.float64)
    a0 = mu + s * torch.randn(4000, 8, 10, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    table = torch.as_tensor(SCHED.alphas_cumprod)
    loss = denoising_loss(SCHED, lambda a, k: _optimal_x0(mu, s, table[k][:, None, None], a), a0,
                          torch.Generator().manual_seed(1)).item()
    ab = SCHED.alphas_cumprod
    assert loss == pytest.approx(float(np.mean(s * s * (1 - ab) / (ab * s * s + 1 - ab))), rel=0.05)
    # predicting the noise instead scores badly on the clean target
    assert denoising_loss(SCHED, lambda a, k: torch.randn_like(a), a0, torch.Generator().manual_seed(1)).item() > 1.0


def test_sample_output_converted_to_noise_is_the_optimal_noise_predictor():
    """epsilon_fn of E[a0 | a_k] equals E[eps | a_k], so DDIM on either parameterization gives one sample."""
    mu, s = np.linspace(-0.5, 0.5, 10), 0.3
    rng = np.random.default_rng(4)
    a_T = rng.normal(0, 1, (64, 10))
    x0_fn = lambda a, k: _optimal_x0(mu, s, SCHED.alpha_bar(k), a)  # noqa: E731
    for k in SCHED.timesteps:
        a = rng.normal(0, 1, (64, 10))
        assert np.allclose(epsilon_fn(SCHED, x0_fn)(a, k), gaussian_eps(SCHED, mu, s)(a, k), atol=1e-9)
    assert np.allclose(ddim_sample(SCHED, epsilon_fn(SCHED, x0_fn), a_T),
                       ddim_sample(EPS_SCHED, gaussian_eps(SCHED, mu, s), a_T), atol=1e-9)
    # the last DDIM update (to alpha_bar = 1) returns the network's clean estimate itself
    a = rng.normal(0, 1, (64, 10))
    assert np.allclose(ddim_step(SCHED, a, to_epsilon(SCHED, a, x0_fn(a, 0), 0), 0, -1), x0_fn(a, 0), atol=1e-9)
    assert epsilon_fn(EPS_SCHED, x0_fn) is x0_fn
