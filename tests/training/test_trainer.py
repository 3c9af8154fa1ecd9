"""Trainer: the loss goes down, checkpoints load where the planners load them, resume reproduces a run."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lag_hw.errors import ConfigurationError
from policies.actions import Waypoints
from policies.checkpoint import load_checkpoint
from policies.data import Dataset
from policies.diffusion import ddim_sample, epsilon_fn
from policies.nets.force import ForcePolicy
from policies.nets.vision import VisionPolicy
from policies.planners.bundle import PolicyBundleConfig, load_bundle
from policies.planners.config import PlannerConfig
from policies.training.joint import JointNoiseFusion, joint_bundle_config, load_joint
from policies.training.objective import DiffusionObjective, evaluation_loss
from policies.training.trainer import Trainer
from tests.training.conftest import tiny_config


def _params(module: torch.nn.Module) -> dict[str, torch.Tensor]:
    return {k: v.detach().clone() for k, v in module.state_dict().items()}


def test_loss_decreases_on_a_tiny_dataset(demos, tmp_path):
    tr = Trainer(tiny_config("force", demos, tmp_path / "run", lr=2e-3, epochs=10, max_steps=150,
                             lr_schedule="constant", ema={"enabled": False}))
    batch = tr.samples.batch(torch.arange(0, len(tr.samples), 5))
    before = evaluation_loss(tr.objective, batch)
    result = tr.fit()
    after = evaluation_loss(tr.objective, batch)
    assert result.steps == 150 and result.steps_per_epoch == 19  # 300 samples, batch 16 (last batch of 12 kept)
    # an untrained net predicts ~0: the "sample" loss is about E|a0|^2 of the batch
    assert before > 0.5 * float(batch["actions"].square().mean()) > 0
    assert after < 0.6 * before, (before, after)
    lines = (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()
    assert len(lines) == 15  # one line per log_every = 10 steps


def test_checkpoints_load_through_policies_checkpoint_and_the_bundle(demos, tmp_path):
    runs = {}
    for kind in ("force", "vision"):
        tr = Trainer(tiny_config(kind, demos, tmp_path / kind, max_steps=3))
        tr.fit()
        model, cfg = load_checkpoint(tmp_path / kind / "policy")
        assert isinstance(model, ForcePolicy if kind == "force" else VisionPolicy)
        for k, v in tr.ema.model.state_dict().items():  # the checkpoint holds the EMA weights
            assert torch.equal(model.state_dict()[k], v)
        assert cfg.action_normalization == tr.action_norm
        # a vision checkpoint records the point-cloud pipeline it was trained on; the bundle hands it to planners
        assert cfg.point_cloud == (None if kind == "force" else tr.config.samples.point_cloud)
        assert cfg.camera == (None if kind == "force" else Dataset(demos).schema.cameras[0])
        runs[kind] = tr
    assert runs["force"].action_norm == runs["vision"].action_norm
    bundle = load_bundle(PolicyBundleConfig(vision_checkpoint=tmp_path / "vision" / "policy",
                                            force_checkpoint=tmp_path / "force" / "policy", optimize=False))
    assert bundle.sources == (str(tmp_path / "vision" / "policy"), str(tmp_path / "force" / "policy"))
    assert bundle.action_normalization == runs["force"].action_norm
    assert bundle.cloud_config(PlannerConfig()) == runs["vision"].config.samples.point_cloud
    with pytest.raises(ConfigurationError, match="holds a force policy"):
        load_bundle(PolicyBundleConfig(vision_checkpoint=tmp_path / "force" / "policy"))


def test_joint_checkpoint_is_what_the_sync_planner_runs(demos, tmp_path):
    tr = Trainer(tiny_config("joint", demos, tmp_path / "joint", max_steps=4, lr=1e-2))
    tr.fit()
    joint, _ = load_joint(tmp_path / "joint" / "policy")
    assert isinstance(joint, JointNoiseFusion)
    bundle = load_bundle(joint_bundle_config(tmp_path / "joint" / "policy", optimize=False))
    composer = bundle.composer()
    rng = np.random.default_rng(0)
    cloud = tr.samples.arrays.cloud[7].numpy()
    ft_raw = rng.normal(0.0, 10.0, (100, 6))
    T = np.eye(4)
    T[:3, 3] = [0.4, 0.1, 0.3]
    a_T = torch.randn((1, 100, 10), generator=torch.Generator().manual_seed(3))
    wp = composer.query(composer.encode_vision(cloud, T, 1.0), ft_raw, T, 1.0, a_T=a_T)

    c = torch.as_tensor(cloud, dtype=torch.float32)[None]
    ft = bundle.force_normalization.normalize(torch.as_tensor(ft_raw, dtype=torch.float32))[None]
    with torch.no_grad():
        a0 = ddim_sample(bundle.schedule, epsilon_fn(bundle.schedule, lambda a, k: joint(a, torch.tensor([k]), c, ft)), a_T)
    actions = bundle.action_normalization.unnormalize(a0[0, :50].double().numpy())
    expected = Waypoints.from_actions(actions, T, 1.0)
    assert np.allclose(wp.T_base_tcp, expected.T_base_tcp, atol=1e-4)
    assert np.allclose(wp.gripper, expected.gripper, atol=1e-4)


def test_resume_after_interruption_equals_an_uninterrupted_run(demos, tmp_path):
    over = dict(max_steps=12, epochs=3, warmup_steps=3, checkpoint_every=100)
    straight = Trainer(tiny_config("force", demos, tmp_path / "a", **over))
    straight.fit()
    first = Trainer(tiny_config("force", demos, tmp_path / "b", **over))
    first.fit(until_step=5)  # interrupted after step 5: state written as on an interruption
    assert first.step == 5
    resumed = Trainer(tiny_config("force", demos, tmp_path / "b", **over), resume=True)
    assert resumed.step == 5
    assert len(list((tmp_path / "b" / "cache").glob("samples-*.safetensors"))) == 1  # the samples came from the cache
    assert torch.equal(resumed.samples.arrays.actions, first.samples.arrays.actions)
    assert torch.equal(resumed.samples.arrays.ft, first.samples.arrays.ft)
    result = resumed.fit()
    assert result.resumed_from == 5 and result.steps == 12
    for mine, ref in ((resumed.net, straight.net), (resumed.ema.model, straight.ema.model)):
        a, b = _params(mine), _params(ref)
        assert a.keys() == b.keys()
        for k in a:
            torch.testing.assert_close(a[k], b[k], rtol=1e-6, atol=1e-7)
    assert resumed.losses == pytest.approx(straight.losses, rel=1e-6)


def test_resume_refuses_changed_numerics_and_a_fresh_run_refuses_to_overwrite(demos, tmp_path):
    Trainer(tiny_config("force", demos, tmp_path, max_steps=2)).fit()
    with pytest.raises(ConfigurationError, match="already holds a training run"):
        Trainer(tiny_config("force", demos, tmp_path, max_steps=2))
    with pytest.raises(ConfigurationError, match="other values of lr"):
        Trainer(tiny_config("force", demos, tmp_path, max_steps=4, lr=1e-3), resume=True)
    with pytest.raises(ConfigurationError, match="cannot resume"):
        Trainer(tiny_config("force", demos, tmp_path / "empty"), resume=True)


def test_objective_loss_is_the_global_mean_whatever_the_split(demos, tmp_path):
    tr = Trainer(tiny_config("force", demos, tmp_path))
    obj: DiffusionObjective = tr.objective
    batch = tr.samples.batch(torch.arange(8))
    k = torch.randint(0, 100, (8,), generator=torch.Generator().manual_seed(0))
    eps = torch.randn((8, 50, 10), generator=torch.Generator().manual_seed(1))
    full = obj(batch, k, eps, 1.0 / 8)
    halves = [obj({n: v[s] for n, v in batch.items()}, k[s], eps[s], 2.0 / 8) for s in (slice(0, 3), slice(3, 8))]
    torch.testing.assert_close((halves[0] + halves[1]) / 2, full)
