"""The same planner on the MuJoCo drivers (arm, F/T, offscreen RGB-D camera), in virtual time."""

from __future__ import annotations

import numpy as np
import pytest

from lag_hw.clock import VirtualClock
from lag_hw.executors import FunctionComponent, VirtualTimeExecutor
from lag_hw.geometry import invert
from policies.planners import CollectingSink, Observations, build_planner
from tests.planners.conftest import planner_config

mujoco_drivers = pytest.importorskip("drivers.mujoco.arm")


@pytest.fixture
def sim_devices():
    from drivers.mujoco.arm import MujocoArm
    from drivers.mujoco.camera import MujocoCamera
    from drivers.mujoco.config import MujocoArmConfig, MujocoCameraConfig, MujocoForceTorqueConfig
    from drivers.mujoco.ft import MujocoForceTorque

    name = "planner_tests"
    arm = MujocoArm(MujocoArmConfig(sim=name))
    ft = MujocoForceTorque(MujocoForceTorqueConfig(sim=name, noise_force_std=0.05, seed=3))
    cam = MujocoCamera(MujocoCameraConfig(sim=name, width=64, height=48, fps=20.0))
    try:
        for d in (arm, ft, cam):
            d.connect()
    except Exception as exc:  # no offscreen GL on this machine
        for d in (cam, ft, arm):
            d.close()
        pytest.skip(f"MuJoCo devices unavailable: {exc}")
    yield arm, ft, cam
    for d in (cam, ft, arm):
        d.close()


def test_default_sensor_to_tcp_transform_matches_the_shipped_model(sim_devices):
    arm = sim_devices[0]
    T_tcp_sensor = invert(arm.sim.site_transform("tcp")) @ arm.sim.site_transform("ft_sensor")
    assert np.allclose(planner_config().T_tcp_sensor.matrix(), T_tcp_sensor, atol=1e-9)


@pytest.fixture
def run_sim(sim_devices, bundle):
    arm, ft, cam = sim_devices

    def run(name: str, t_end: float):
        clock = VirtualClock()
        sink = CollectingSink(clock)
        planner = build_planner(name, planner_config(), bundle, Observations(arm, ft, cam), sink)
        # Physics: hold under gravity compensation, one 1 ms period per tick (lockstep arm).
        physics = FunctionComponent("physics", arm.sim.control_dt, lambda c: arm.command_torque(arm.bias_torque()))
        VirtualTimeExecutor([physics, *planner.components], clock).run_until(t_end)
        return planner, sink

    return run


def test_lag_planner_on_the_mujoco_drivers(run_sim):
    planner, sink = run_sim("lag", 1.0)
    summary = planner.summary()
    vision, force = planner.log.records("vision"), planner.log.records("force")
    assert summary["vision"]["errors"] == summary["force"]["errors"] == 0, summary
    assert summary["vision"]["skipped_stale"] == 0 and summary["force"]["skipped_stale"] == 0, summary
    # vision at 0 and 0.5 s (rendered frames), force every 40 ms once the first plan is there
    assert [round(r.t_delivered, 6) for r in vision] == [0.15, 0.65]
    assert len(force) == summary["force"]["delivered"] > 15
    assert summary["recorder"]["ft_recorded"] >= 999 and summary["recorder"]["ft_missed"] == 0
    for r in force:
        assert r.segment_start == round((r.t_query - r.t_vision) * 50)
    T0 = planner.recorder.pose_at(planner.recorder.poses.oldest)
    for c in sink.chunks:
        assert np.all(np.isfinite(c.T_base_tcp)) and np.linalg.norm(c.T_base_tcp[0, :3, 3] - T0[:3, 3]) < 2.0
