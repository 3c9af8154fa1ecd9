"""``lag-hw run --backend mujoco`` end to end, in a subprocess like a user runs it."""

from __future__ import annotations

import subprocess
import sys

import pytest


def lag_hw(*args: str, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "lag_hw.cli.main", *args], capture_output=True, text=True,
                          timeout=300, cwd=cwd)


def test_run_prints_a_summary(tmp_path):
    r = lag_hw("run", "--backend", "mujoco", "--duration", "2")
    assert r.returncode == 0, r.stderr
    out = r.stdout
    assert "2.000 s simulated (2000 control steps)" in out
    assert "real-time factor" in out
    assert "F/T force" in out and "(2000 samples)" in out
    assert "Traceback" not in r.stderr


def test_run_with_video_writes_a_playable_mp4(tmp_path):
    imageio = pytest.importorskip("imageio.v2")
    video = tmp_path / "out.mp4"
    r = lag_hw("run", "--duration", "1", "--video", str(video), "--seed", "3")
    assert r.returncode == 0, r.stderr
    assert video.stat().st_size > 1000
    reader = imageio.get_reader(str(video))
    frames = [f for f in reader]
    reader.close()
    assert len(frames) == 20  # 1 s at the camera's 20 Hz
    assert frames[0].shape == (240, 320, 3)
    assert frames[0].std() > 5  # not a blank image


def test_run_json_summary_from_a_config_file(tmp_path):
    import json

    cfg = tmp_path / "robot.yaml"
    cfg.write_text("seed: 5\nrobot:\n  arm:\n    driver: mujoco\n    options: {physics_dt: 0.0005}\n"
                   "  camera: null\n")
    r = lag_hw("run", "--duration", "0.5", "--config", str(cfg), "--json")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert s["control_steps"] == 500 and s["sim_time_s"] == pytest.approx(0.5)
    assert s["ft_samples"] == 500
    assert 4.0 < s["ft_force_norm_range"][0] <= s["ft_force_norm_range"][1] < 8.0


@pytest.mark.parametrize("args, message", [
    (("--backend", "nope"), "lag-hw: error: unknown backend 'nope'; valid choices: mujoco"),
    (("--ft", "can"), "lag-hw: error: --ft can is not available yet"),
    (("--ft", "usb"), "lag-hw: error: unknown F/T source 'usb'; valid choices: can, sim"),
    (("--policy", "lag"), "lag-hw: error: --policy lag is not available yet"),
    (("--duration", "-1"), "lag-hw: error: duration must be a positive number of seconds"),
    (("--video", "out.avi"), "lag-hw: error: --video must name an .mp4 file"),
    (("--config", "/nonexistent.yaml"), "lag-hw: error: config file '/nonexistent.yaml' does not exist"),
])
def test_user_errors_exit_2_with_one_line_and_no_traceback(args, message, tmp_path):
    r = lag_hw("run", *args, cwd=tmp_path)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(message), r.stderr
    assert "Traceback" not in r.stderr
