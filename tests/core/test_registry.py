"""Driver registry: built-in names, errors that list valid names, options validated with field paths,
and plug-ins found through a real entry point of a throw-away distribution."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import pytest

import lag_hw
from lag_hw import ConfigurationError
from lag_hw.registry import ENTRY_POINT_GROUP, load_driver


def test_list_drivers_has_the_builtins():
    d = lag_hw.list_drivers()
    assert set(d) == {"arm", "ft", "camera"}
    assert "mujoco" in d["arm"] and {"mujoco", "ati_netcan"} <= set(d["ft"]) and "mujoco" in d["camera"]


def test_unknown_kind_and_driver_list_the_valid_names():
    with pytest.raises(ConfigurationError, match="valid choices: arm, camera, ft"):
        lag_hw.make_device("lidar", "mujoco")
    with pytest.raises(ConfigurationError, match=r"unknown ft driver 'nope'; valid choices: .*ati_netcan.*mujoco"):
        lag_hw.make_device("ft", "nope")


def _write_plugin(root, dist="toy_lag_plugin", module="toy_lag_plugin_mod"):
    """A minimal installed distribution: a module and a dist-info with an entry point (what pip writes)."""
    (root / f"{module}.py").write_text(textwrap.dedent('''
        import numpy as np
        from lag_hw.interfaces import DriverConfig, ForceTorqueSensor
        from lag_hw.types import WrenchSample

        class PluginConfig(DriverConfig):
            gain: float = 1.0

        class PluginFT(ForceTorqueSensor):
            config_model = PluginConfig
            def _connect(self): pass
            def _close(self): pass
            def _before_read(self):
                self._publish(WrenchSample(t=self.clock.now(), force=[0, 0, self.config.gain],
                                           torque=np.zeros(3), frame=self.frame))
    '''))
    info = root / f"{dist}-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {dist}\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(f"[{ENTRY_POINT_GROUP}]\nft.plugin_ft = {module}:PluginFT\n")
    (info / "RECORD").write_text("")
    return root


def test_plugin_driver_from_a_real_entry_point(tmp_path, monkeypatch):
    _write_plugin(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    assert "plugin_ft" in lag_hw.list_drivers()["ft"]
    s = lag_hw.make_device("ft", "plugin_ft", gain=2.5)
    with s:
        w = s.read(timeout=0.1)
    assert w.force[2] == 2.5
    with pytest.raises(ConfigurationError, match=r"ft\.gain"):
        lag_hw.make_device("ft", "plugin_ft", gain="high")
    sys.modules.pop("toy_lag_plugin_mod", None)


def test_plugin_is_listed_by_the_cli_in_a_fresh_process(tmp_path):
    _write_plugin(tmp_path)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")]))
    out = subprocess.run([sys.executable, "-m", "lag_hw.cli.main", "info", "--json", "--no-render-check"],
                         capture_output=True, text=True, env=env, check=True)
    assert "plugin_ft" in json.loads(out.stdout)["drivers"]["ft"]


def test_bad_option_names_the_field_path():
    with pytest.raises(ConfigurationError, match=r"ft\.no_such_option: Extra inputs are not permitted"):
        lag_hw.make_device("ft", "ati_netcan", no_such_option=1)


def test_a_target_that_is_not_a_device_is_refused(tmp_path, monkeypatch):
    (tmp_path / "not_a_driver_mod.py").write_text("class Thing:\n    pass\n")
    info = tmp_path / "not_a_driver-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: not_a_driver\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(f"[{ENTRY_POINT_GROUP}]\narm.thing = not_a_driver_mod:Thing\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(ConfigurationError, match="is not a lag_hw arm device class"):
        load_driver("arm", "thing")
