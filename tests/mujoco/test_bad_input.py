"""Rejected commands apply nothing; closed devices refuse; bad options and conflicting shared settings are errors."""

from __future__ import annotations

import numpy as np
import pytest

import lag_hw
from drivers.mujoco.arm import MujocoArm
from drivers.mujoco.camera import MujocoCamera
from drivers.mujoco.config import MujocoArmConfig, MujocoCameraConfig, MujocoForceTorqueConfig
from drivers.mujoco.ft import MujocoForceTorque
from drivers.mujoco.sim import get_simulation
from lag_hw.errors import ConfigurationError, DeviceNotConnectedError, InvalidCommandError


@pytest.mark.parametrize("bad", [
    np.r_[np.zeros(6), np.nan], np.r_[np.inf, np.zeros(6)], np.r_[np.zeros(6), -np.inf],
    np.zeros(6), np.zeros(8), np.zeros((7, 1)), "seven",
], ids=["nan", "inf", "-inf", "short", "long", "column", "string"])
def test_bad_torque_is_rejected_and_nothing_is_applied(arm, bad):
    arm.command_torque(np.full(7, 0.5))
    before = arm.read_state()
    ctrl = arm.sim.data.ctrl.copy()
    with pytest.raises((InvalidCommandError, ValueError)):
        arm.command_torque(bad)
    after = arm.read_state()
    assert after.t == before.t  # no physics step either
    np.testing.assert_array_equal(after.joints.tau, before.joints.tau)
    np.testing.assert_array_equal(arm.sim.data.ctrl, ctrl)
    np.testing.assert_array_equal(after.joints.q, before.joints.q)
    assert np.all(np.isfinite(arm.sim.data.qacc))


def test_bad_joint_positions_are_rejected(arm):
    with pytest.raises(InvalidCommandError):
        arm.set_joint_positions(np.r_[np.zeros(6), np.nan])
    with pytest.raises(InvalidCommandError):
        arm.set_joint_positions(np.zeros(3))


def test_closed_devices_raise_not_connected(sim_name):
    arm = MujocoArm(MujocoArmConfig(sim=sim_name))
    ft = MujocoForceTorque(MujocoForceTorqueConfig(sim=sim_name))
    for call in (arm.read_state, lambda: arm.command_torque(np.zeros(7)), arm.step, arm.bias_torque,
                 lambda: ft.read(timeout=0.01), lambda: ft.read_latest(1.0)):
        with pytest.raises(DeviceNotConnectedError):
            call()
    with arm, ft:
        ft.read()
    with pytest.raises(DeviceNotConnectedError):
        ft.read(timeout=0.01)
    with pytest.raises(DeviceNotConnectedError):
        arm.read_state()


def test_devices_share_one_simulation_by_name_and_the_last_one_out_discards_it(sim_name):
    arm = MujocoArm(MujocoArmConfig(sim=sim_name))
    ft = MujocoForceTorque(MujocoForceTorqueConfig(sim=sim_name))
    other = MujocoArm(MujocoArmConfig(sim=sim_name + "-other"))
    with arm, ft, other:
        assert arm.sim is ft.sim is get_simulation(sim_name)
        assert other.sim is not arm.sim
        arm.step(3)
        assert ft.clock.now() == pytest.approx(0.003) and other.clock.now() == 0.0
        ft.close()
        assert get_simulation(sim_name) is arm.sim
    with pytest.raises(ConfigurationError, match="unknown running simulation"):
        get_simulation(sim_name)


@pytest.mark.parametrize("ft_options, field", [
    ({"physics_dt": 0.0005}, "physics_dt"),
    ({"control_dt": 0.002}, "control_dt"),
])
def test_conflicting_settings_between_devices_sharing_a_sim_are_refused(sim_name, ft_options, field):
    with MujocoArm(MujocoArmConfig(sim=sim_name)) as arm:
        ft = MujocoForceTorque(MujocoForceTorqueConfig(sim=sim_name, **ft_options))
        with pytest.raises(ConfigurationError, match=f"already runs with {field}="):
            ft.connect()
        assert not ft.is_connected
        agreeing = MujocoForceTorque(MujocoForceTorqueConfig(sim=sim_name, physics_dt=0.001, control_dt=0.001))
        with agreeing:
            assert agreeing.sim is arm.sim


def test_conflicting_models_are_refused(sim_name, tmp_path):
    other = tmp_path / "empty.xml"
    other.write_text('<mujoco><worldbody><camera name="c" pos="0 0 1"/><body name="link0"/></worldbody></mujoco>')
    with MujocoArm(MujocoArmConfig(sim=sim_name)):
        with pytest.raises(ConfigurationError, match="already runs with model="):
            MujocoCamera(MujocoCameraConfig(sim=sim_name, model=other, camera="c")).connect()


@pytest.mark.parametrize("kind, options, match", [
    ("arm", {"physics_dt": 0.0004, "control_dt": 0.001}, "whole multiple"),
    ("arm", {"physics_dt": -1}, "arm.physics_dt"),
    ("arm", {"model": "/nonexistent/scene.xml"}, "does not exist"),
    ("arm", {"initial_q": [0.0, 1.0]}, "initial_q has 2 values for 7 joints"),
    ("arm", {"stiffness": 3}, "arm.stiffness: Extra inputs are not permitted"),
    ("ft", {"noise_force_std": -1}, "ft.noise_force_std"),
    ("camera", {"fps": 0}, "camera.fps"),
])
def test_bad_options_are_configuration_errors_with_the_field_path(kind, options, match):
    with pytest.raises(ConfigurationError, match=match):
        lag_hw.make_device(kind, "mujoco", **options)


@pytest.mark.parametrize("options, match", [
    ({"joints": ("joint1", "elbow")}, r"unknown joint in scene.xml 'elbow'; valid choices: box_free, joint1"),
    ({"tcp_site": "tip"}, "unknown site in scene.xml 'tip'; valid choices: flange, ft_sensor, tcp"),
    ({"base_body": "pedestal"}, "unknown body in scene.xml 'pedestal'"),
])
def test_unknown_model_names_list_the_valid_ones(sim_name, options, match):
    arm = MujocoArm(MujocoArmConfig(sim=sim_name, **options))
    with pytest.raises(ConfigurationError, match=match):
        arm.connect()
    assert not arm.is_connected
    with pytest.raises(ConfigurationError, match="unknown running simulation"):
        get_simulation(sim_name)  # a failed connect leaves nothing behind


def test_physics_dt_that_does_not_divide_the_default_control_period_is_refused(sim_name):
    with pytest.raises(ConfigurationError, match="whole multiple"):
        MujocoArm(MujocoArmConfig(sim=sim_name, physics_dt=0.0003)).connect()


def test_initial_q_is_applied_at_connect(sim_name):
    q = (0.1, -0.5, 0.2, -2.0, 0.3, 1.8, -0.4)
    with MujocoArm(MujocoArmConfig(sim=sim_name, initial_q=q)) as arm:
        np.testing.assert_allclose(arm.read_state().joints.q, q)


def test_arm_without_gripper_rejects_gripper_commands(arm):
    assert not arm.description.has_gripper
    with pytest.raises(InvalidCommandError):
        arm.command_gripper(0.04)
