"""Fixtures of the MuJoCo backend tests: connected devices on a private simulation per test."""

from __future__ import annotations

import itertools

import pytest

import drivers.mujoco  # noqa: F401  (MUJOCO_GL=egl before mujoco is imported)
from drivers.mujoco.arm import MujocoArm
from drivers.mujoco.config import MujocoArmConfig, MujocoForceTorqueConfig
from drivers.mujoco.ft import MujocoForceTorque

_names = itertools.count()


@pytest.fixture
def sim_name() -> str:
    """A simulation name no other test uses."""
    return f"test-{next(_names)}"


@pytest.fixture
def arm(sim_name):
    with MujocoArm(MujocoArmConfig(sim=sim_name)) as a:
        yield a


@pytest.fixture
def ft(arm):
    with MujocoForceTorque(MujocoForceTorqueConfig(sim=arm.config.sim)) as f:
        yield f
