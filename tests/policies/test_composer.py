import numpy as np
import pytest
import torch

from lag_hw.errors import ConfigurationError
from lag_hw.geometry import make_transform, so3_exp
from policies.checkpoint import CheckpointConfig
from policies.composer import FusionConfig, LagComposer
from policies.diffusion import NoiseSchedule
from policies.nets.force import ForcePolicy, ForcePolicyConfig
from policies.nets.unet1d import UNetConfig
from policies.nets.vision import VisionPolicy, VisionPolicyConfig
from policies.normalization import ActionNormalization, ForceNormalization

SMALL_V = VisionPolicyConfig(num_points=128, unet=UNetConfig(down_dims=(16, 32, 64), step_embed_dim=16))
SMALL_F = ForcePolicyConfig(unet=UNetConfig(down_dims=(16, 32), step_embed_dim=16))
T1 = make_transform(so3_exp([0.0, 0.1, 0.2]), [0.5, 0.0, 0.3])
T2 = make_transform(so3_exp([0.05, 0.1, 0.3]), [0.52, 0.01, 0.29])


@pytest.fixture(scope="module")
def nets():
    torch.manual_seed(0)
    return VisionPolicy(SMALL_V), ForcePolicy(SMALL_F)


def _composer(nets, **kw):
    return LagComposer(*nets, NoiseSchedule(), ActionNormalization(position_scale=10.0), ForceNormalization(), **kw)


def _inputs():
    rng = np.random.default_rng(0)
    return rng.uniform(-0.3, 0.3, (128, 6)).astype(np.float32), rng.normal(0, 5, (100, 6))


def test_query_gives_50_absolute_waypoints_from_t2(nets):
    c = _composer(nets)
    cloud, ft = _inputs()
    cache = c.encode_vision(cloud, T1, 10.0)
    wp = c.query(cache, ft, T2, 10.3, torch.Generator().manual_seed(0))
    assert len(wp) == 50 and np.isclose(wp.t[0], 10.32) and np.isclose(wp.t[-1], 11.3)
    assert c.plan(cache, T2, 10.3).start == 15
    assert len(c.vision_only(cache, torch.Generator().manual_seed(0))) == 100
    assert len(c.force_only(ft, T2, 10.3, torch.Generator().manual_seed(0))) == 50
    with pytest.raises(ConfigurationError, match="does not fit"):
        c.query(cache, ft, T2, 11.5)


def test_optimized_equals_eager(nets):
    cloud, ft = _inputs()
    out = []
    for optimize in (False, True):
        c = _composer(nets, optimize=optimize)
        cache = c.encode_vision(cloud, T1, 0.0)
        out.append(c.query(cache, ft, T2, 0.2, torch.Generator().manual_seed(5)).T_base_tcp)
    assert np.allclose(out[0], out[1], atol=1e-5)


def test_composer_loop_equals_the_same_loop_in_float64(nets):
    """Float32 inference stays close to the same query computed in float64 (no precision blow-up in the loop)."""
    cloud, ft = _inputs()
    c32, c64 = _composer(nets), _composer((VisionPolicy(SMALL_V), ForcePolicy(SMALL_F)), dtype=torch.float64)
    c64.vision.load_state_dict(nets[0].state_dict())
    c64.force.load_state_dict(nets[1].state_dict())
    a_T = torch.randn(1, 100, 10, generator=torch.Generator().manual_seed(2))
    w32 = c32.query(c32.encode_vision(cloud, T1, 0.0), ft, T2, 0.2, a_T=a_T)
    w64 = c64.query(c64.encode_vision(cloud, T1, 0.0), ft, T2, 0.2, a_T=a_T.double())
    assert np.allclose(w32.T_base_tcp, w64.T_base_tcp, atol=1e-3)


def test_ablations_differ_from_lag(nets):
    cloud, ft = _inputs()
    a_T = torch.randn(1, 100, 10, generator=torch.Generator().manual_seed(2))
    res = {}
    for mode in ("lag", "no_rebase", "constant_weights"):
        c = _composer(nets, fusion=FusionConfig(mode=mode))
        res[mode] = c.query(c.encode_vision(cloud, T1, 0.0), ft, T2, 0.2, a_T=a_T).T_base_tcp
    assert np.abs(res["lag"] - res["no_rebase"]).max() > 1e-4
    assert np.abs(res["lag"] - res["constant_weights"]).max() > 1e-4


def test_incompatible_policies_are_refused(nets):
    v = CheckpointConfig(policy=SMALL_V)
    f = CheckpointConfig(policy=SMALL_F, schedule=NoiseSchedule(beta_schedule="linear"))
    with pytest.raises(ConfigurationError, match="beta_schedule"):
        LagComposer.check_compatible(v, f)
    f2 = CheckpointConfig(policy=SMALL_F, action_normalization=ActionNormalization(position_scale=2.0))
    with pytest.raises(ConfigurationError, match="action normalizations"):
        LagComposer.check_compatible(v, f2)
    LagComposer.check_compatible(v, CheckpointConfig(policy=SMALL_F))
    with pytest.raises(ConfigurationError, match="exceeds the vision horizon"):
        LagComposer(VisionPolicy(SMALL_V.model_copy(update={"horizon": 40})), nets[1], NoiseSchedule(),
                    ActionNormalization(), ForceNormalization())
