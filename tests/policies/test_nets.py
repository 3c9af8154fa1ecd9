import pytest
import torch
from pydantic import ValidationError

from policies.diffusion import NoiseSchedule, denoising_loss
from policies.nets.force import ForcePolicy, ForcePolicyConfig
from policies.nets.unet1d import ConditionalUnet1D, UNetConfig
from policies.nets.vision import VisionPolicy, VisionPolicyConfig


def _gen(seed=0):
    return torch.Generator().manual_seed(seed)


@pytest.mark.parametrize("dims,H", [((32, 64), 50), ((32, 64), 100), ((16, 32, 64), 100), ((16, 32, 64), 50), ((16, 32, 64), 37)])
def test_unet_output_has_the_input_horizon(dims, H):
    torch.manual_seed(0)
    net = ConditionalUnet1D(10, 8, UNetConfig(down_dims=dims, step_embed_dim=16)).eval()
    x = torch.randn(2, H, 10, generator=_gen())
    y = net(x, torch.tensor([3, 70]), torch.randn(2, 8, generator=_gen(1)))
    assert y.shape == (2, H, 10) and torch.isfinite(y).all()


def test_unet_is_deterministic_and_uses_step_and_condition():
    torch.manual_seed(0)
    a = ConditionalUnet1D(10, 8, UNetConfig(step_embed_dim=16)).eval()
    torch.manual_seed(0)
    b = ConditionalUnet1D(10, 8, UNetConfig(step_embed_dim=16)).eval()
    x, c = torch.randn(1, 50, 10, generator=_gen()), torch.randn(1, 8, generator=_gen(1))
    with torch.inference_mode():
        y = a(x, 5, c)
        assert torch.equal(y, a(x, 5, c)) and torch.equal(y, b(x, torch.tensor([5]), c))
        assert not torch.allclose(y, a(x, 60, c))
        assert not torch.allclose(y, a(x, 5, c + 1))


def test_force_policy_shapes_match_the_paper():
    cfg = ForcePolicyConfig()
    assert (cfg.horizon, cfg.ft_steps, cfg.ft_channels, cfg.encoder_hidden, cfg.cond_dim) == (50, 100, 6, 256, 16)
    assert cfg.unet.down_dims == (32, 64)
    pi = ForcePolicy(cfg).eval()
    lin = [m for m in pi.encoder.modules() if isinstance(m, torch.nn.Linear)]
    assert [(m.in_features, m.out_features) for m in lin] == [(600, 256), (256, 16)]
    c_F = pi.encode(torch.rand(3, 100, 6) * 2 - 1)
    assert c_F.shape == (3, 16)
    assert pi(torch.randn(3, 50, 10), torch.tensor([0, 1, 2]), c_F).shape == (3, 50, 10)
    with pytest.raises(ValueError, match="100, 6"):
        pi.encode(torch.zeros(1, 50, 6))


def test_vision_policy_shapes():
    torch.manual_seed(0)
    pi = VisionPolicy().eval()
    with torch.inference_mode():
        c_V = pi.encode(torch.randn(2, 256, 6))
        assert c_V.shape == (2, pi.config.cond_dim)
        assert pi(torch.randn(2, 100, 10), torch.tensor([90, 0]), c_V).shape == (2, 100, 10)
        # a point encoder is permutation invariant up to float error
        pts = torch.randn(1, 256, 6, generator=_gen())
        assert torch.allclose(pi.encode(pts), pi.encode(pts[:, torch.randperm(256, generator=_gen(2))]), atol=1e-5)
    with pytest.raises(ValidationError, match="unknown point encoder"):
        VisionPolicyConfig(encoder={"name": "pointnet++"})


def test_force_policy_learns_a_fixed_trajectory():
    """A few AdamW steps of the epsilon loss reduce it: the pieces are trainable end to end."""
    torch.manual_seed(0)
    pi = ForcePolicy(ForcePolicyConfig(unet=UNetConfig(down_dims=(16, 32), step_embed_dim=16)))
    sched = NoiseSchedule()
    a0 = torch.linspace(-1, 1, 50)[None, :, None].expand(32, 50, 10).contiguous()
    ft = torch.zeros(32, 100, 6)
    opt = torch.optim.AdamW(pi.parameters(), lr=3e-3)
    g = _gen(0)

    def loss(gen):
        return denoising_loss(sched, lambda a, k: pi(a, k, pi.encode(ft)), a0, gen)

    with torch.no_grad():
        before = loss(_gen(123)).item()  # same timesteps and noise before and after
    for _ in range(60):
        opt.zero_grad()
        loss(g).backward()
        opt.step()
    with torch.no_grad():
        after = loss(_gen(123)).item()
    assert after < 0.75 * before, (before, after)
