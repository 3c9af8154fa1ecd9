"""Configuration: defaults give the simulated robot; bad files give one clear error with a field path."""

from __future__ import annotations

import pytest

from lag_hw import ConfigurationError
from lag_hw.config import SystemConfig, load_config, parse_config


def test_defaults_are_the_simulated_robot():
    cfg = load_config(None)
    assert isinstance(cfg, SystemConfig)
    assert cfg.robot.arm.driver == "mujoco" and cfg.robot.ft.driver == "mujoco" and cfg.robot.camera.driver == "mujoco"


def test_empty_file_is_the_defaults(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("")
    assert load_config(p) == SystemConfig()


def test_missing_file(tmp_path):
    with pytest.raises(ConfigurationError, match="does not exist"):
        load_config(tmp_path / "nope.yaml")


def test_invalid_yaml_reports_the_line(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("robot:\n  arm: [unclosed\n")
    with pytest.raises(ConfigurationError, match="invalid YAML at line"):
        load_config(p)


def test_python_tags_are_not_executed(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("robot: !!python/object/apply:os.system ['echo pwned']\n")
    with pytest.raises(ConfigurationError, match="invalid YAML"):
        load_config(p)


def test_unknown_key_names_its_path(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("robot:\n  arm:\n    drvier: mujoco\n")
    with pytest.raises(ConfigurationError, match=r"c\.yaml: robot\.arm\.drvier: Extra inputs are not permitted"):
        load_config(p)


def test_unknown_driver_lists_the_valid_ones():
    with pytest.raises(ConfigurationError, match=r"unknown ft driver 'atti'; valid choices: ati_netcan, mujoco"):
        parse_config({"robot": {"ft": {"driver": "atti"}}})


def test_driver_option_error_names_the_option():
    with pytest.raises(ConfigurationError, match=r"ft\.base_id"):
        parse_config({"robot": {"ft": {"driver": "ati_netcan", "options": {"base_id": "x"}}}})


def test_top_level_must_be_a_mapping(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigurationError, match="must be a mapping"):
        load_config(p)
