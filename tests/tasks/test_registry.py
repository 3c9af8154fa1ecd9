"""Task registry by name, typed configs with helpful errors, light import."""

from __future__ import annotations

import subprocess
import sys

import pytest

from drivers.mujoco.tasks import list_tasks, make_task, task_class
from drivers.mujoco.tasks.flip import FlipConfig, FlipTask
from drivers.mujoco.tasks.polish import PolishCurveConfig, PolishCurveTask
from lag_hw.errors import ConfigurationError


def test_tasks_by_name():
    assert list_tasks() == ["flip", "polish_curve"]
    assert isinstance(make_task("flip"), FlipTask)
    assert isinstance(make_task("polish_curve"), PolishCurveTask)
    assert task_class("flip").name == "flip" and task_class("polish_curve").name == "polish_curve"


def test_unknown_task_lists_valid_names():
    with pytest.raises(ConfigurationError, match=r"unknown task 'polish'.*flip, polish_curve"):
        make_task("polish")


def test_config_from_mapping_and_errors_name_the_field():
    t = make_task("polish_curve", {"force_threshold_n": 5.0})
    assert t.config.force_threshold_n == 5.0
    with pytest.raises(ConfigurationError, match="force_threshold_n"):
        make_task("polish_curve", {"force_threshold_n": -1.0})
    with pytest.raises(ConfigurationError, match=r"box_region\n.*x range must be finite with low <= high"):
        make_task("flip", {"box_region": {"x": [0.5, 0.4], "y": [0, 0]}})
    with pytest.raises(ConfigurationError, match="unknown_option"):
        make_task("flip", {"unknown_option": 1})
    with pytest.raises(ConfigurationError, match="partial_tilt_deg"):
        make_task("flip", {"partial_tilt_deg": 80.0})
    with pytest.raises(ConfigurationError, match="needs a FlipConfig"):
        FlipTask(PolishCurveConfig())
    assert FlipTask(FlipConfig(max_duration_s=5.0)).config.max_duration_s == 5.0


def test_object_pose_names_are_checked(flip_arm, flip):
    with pytest.raises(ConfigurationError, match="valid choices: box, target"):
        flip.object_pose(flip_arm.sim, "cube")


def test_importing_the_task_package_does_not_import_mujoco():
    code = ("import sys, drivers.mujoco.tasks as t, drivers.mujoco.tasks.placement; t.list_tasks(); "
            "print('mujoco' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_generate_cli_rejects_unknown_task(capsys):
    from drivers.mujoco.tasks.generate import main
    with pytest.raises(SystemExit) as exc:
        main(["nope"])
    assert exc.value.code == 2
    assert "valid choices: flip, polish_curve" in capsys.readouterr().err
