"""Sample extraction: shapes, frames, normalization shared across kinds, alignment with the planners' inputs."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lag_hw.errors import ConfigurationError
from lag_hw.geometry import transform_wrench
from policies.data import Dataset
from policies.data.errors import DatasetNotFoundError
from policies.normalization import ForceNormalization
from policies.training.samples import PolicySamples, build_samples, fit_action_normalization, grid_times
from tests.training import synthetic
from tests.training.conftest import tiny_config


def test_force_samples_are_a_grid_of_tcp_frame_windows_and_relative_chunks(demos, tmp_path):
    cfg = tiny_config("force", demos, tmp_path)
    ds = Dataset(demos)
    norm = fit_action_normalization(ds, cfg)
    s = build_samples(ds, cfg, norm)
    ep0 = ds.episode(0)
    n0 = len(grid_times(ep0, 0.02))
    assert n0 == 100  # 2 s episodes: t = 0, 0.02, ..., 1.98
    assert len(s) == 3 * n0
    assert s.actions.shape == (len(s), 50, 10) and s.ft.shape == (len(s), 100, 6) and s.cloud is None
    # the last F/T sample of window i is the wrench at the sample time, moved into the TCP frame, normalized
    i = 37
    t = s.t[i]
    k = int(round(t * 1000))
    w_sensor = np.concatenate([ep0.ft.force[k], ep0.ft.torque[k]])
    w_tcp = transform_wrench(cfg.samples.T_tcp_ft.matrix(), w_sensor[None])[0]
    assert np.allclose(s.ft[i, -1].numpy(), ForceNormalization().normalize(w_tcp), atol=1e-6)
    # unnormalized, the first action is the target in force 20 ms later, seen from the TCP at t
    a = norm.unnormalize(s.actions[i].double().numpy())
    T_rel = np.linalg.inv(synthetic.tcp(0, t).matrix()) @ synthetic.tcp(0, np.floor((t + 0.02) / 0.02 + 1e-9) * 0.02 + 0.04).matrix()
    assert np.allclose(a[0, :3], T_rel[:3, 3], atol=1e-5)


def test_vision_and_joint_samples_sit_on_camera_frames(demos, tmp_path):
    ds = Dataset(demos)
    for kind in ("vision", "joint"):
        cfg = tiny_config(kind, demos, tmp_path)
        s = build_samples(ds, cfg, fit_action_normalization(ds, cfg))
        assert len(s) == 3 * 40 and s.skipped_frames == 0  # 20 Hz frames over 2 s, 3 episodes
        assert s.cloud.shape == (len(s), 64, 6) and s.actions.shape == (len(s), 100, 10)
        assert np.allclose(s.t[:40], ds.episode(0).rgbd["scene"].t)
        assert (s.ft is not None) == (kind == "joint")
        # depth 0.50-0.61 m below a camera 0.8 m up, TCP at z = 0.3 m (rotated about z only): z_tcp in [-0.11, 0]
        z = s.cloud[..., 2]
        assert torch.all((z > -0.1101) & (z < 1e-6)) and float(z.min()) < -0.09
    batch = PolicySamples(s).batch(torch.tensor([0, 5]))
    assert set(batch) == {"actions", "ft", "cloud"} and batch["cloud"].shape == (2, 64, 6)


def test_normalization_is_the_same_for_every_kind(demos, tmp_path):
    ds = Dataset(demos)
    norms = {fit_action_normalization(ds, tiny_config(k, demos, tmp_path)) for k in ("force", "vision", "joint")}
    assert len(norms) == 1
    (norm,) = norms
    s = build_samples(ds, tiny_config("vision", demos, tmp_path), norm)
    assert float(s.actions[..., :3].abs().max()) <= 1.0 + 1e-5  # positions mapped into [-1, 1]


def test_unknown_camera_and_missing_dataset_are_refused(demos, tmp_path):
    ds = Dataset(demos)
    cfg = tiny_config("vision", demos, tmp_path, samples={"camera": "front", "point_cloud": {"num_points": 64}})
    with pytest.raises(ConfigurationError, match="valid choices: scene"):
        build_samples(ds, cfg, fit_action_normalization(ds, cfg))
    with pytest.raises(DatasetNotFoundError):
        from policies.training.samples import open_dataset

        open_dataset(tiny_config("force", tmp_path / "nope", tmp_path))


def test_failed_demonstrations_are_left_out_unless_asked_for(tmp_path):
    data = synthetic.record(tmp_path / "mixed.zarr", episodes=3, duration_s=1.2, failed=(1,))
    ds = Dataset(data)
    kept = tiny_config("force", data, tmp_path / "a")
    s = build_samples(ds, kept, fit_action_normalization(ds, kept))
    assert sorted(set(s.episode.tolist())) == [0, 2]
    every = tiny_config("force", data, tmp_path / "b", samples=kept.samples.model_copy(update={"successful_only": False}))
    s_all = build_samples(ds, every, fit_action_normalization(ds, every))
    assert sorted(set(s_all.episode.tolist())) == [0, 1, 2]
