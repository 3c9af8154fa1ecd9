"""The shipped MJCF: names, limits, no passive joint terms, DH kinematics, and agreement with Pinocchio."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from drivers.mujoco import ARM_XML, HOME_Q, PANDA_DQ_MAX, SCENE_XML
from lag_hw.geometry import make_transform

JOINTS = [f"joint{i}" for i in range(1, 8)]
TAU_MAX = [87, 87, 87, 87, 12, 12, 12]
DH_A = [0, 0, 0, 0.0825, -0.0825, 0, 0.088]
DH_D = [0.333, 0, 0.316, 0, 0.384, 0, 0]
DH_ALPHA = [0, -math.pi / 2, math.pi / 2, math.pi / 2, -math.pi / 2, math.pi / 2, math.pi / 2]
FLANGE_D = 0.107


@pytest.fixture(scope="module")
def arm_model():
    return mujoco.MjModel.from_xml_path(str(ARM_XML))


def _dh(a, d, alpha, theta):
    """Modified (Craig) DH: RotX(alpha) TransX(a) RotZ(theta) TransZ(d)."""
    ca, sa, ct, st = math.cos(alpha), math.sin(alpha), math.cos(theta), math.sin(theta)
    return np.array([[ct, -st, 0, a], [st * ca, ct * ca, -sa, -d * sa], [st * sa, ct * sa, ca, d * ca], [0, 0, 0, 1]])


def test_every_body_is_named_and_joints_are_the_panda_seven(arm_model):
    m = arm_model
    assert all(m.body(i).name for i in range(m.nbody))
    assert [m.joint(i).name for i in range(m.njnt)] == JOINTS


def test_joint_limits_and_no_passive_terms(arm_model):
    m = arm_model
    np.testing.assert_allclose(m.jnt_range[:, 0], [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
    np.testing.assert_allclose(m.jnt_range[:, 1], [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])
    np.testing.assert_allclose(m.jnt_actfrcrange[:, 1], TAU_MAX)
    assert np.all(m.dof_damping == 0) and np.all(m.dof_armature == 0) and np.all(m.dof_frictionloss == 0)
    np.testing.assert_allclose(m.numeric("dq_max").data, PANDA_DQ_MAX)


def test_one_gear_1_motor_per_joint_with_the_torque_limits(arm_model):
    m = arm_model
    assert m.nu == 7
    for a in range(m.nu):
        assert m.actuator_trnid[a, 0] == a and m.actuator_gear[a, 0] == 1.0
        np.testing.assert_allclose(m.actuator_ctrlrange[a], [-TAU_MAX[a], TAU_MAX[a]])


def test_explicit_inertials_are_physical(arm_model):
    m = arm_model
    for b in range(1, m.nbody):
        I = m.body_inertia[b]
        assert m.body_mass[b] > 0
        assert I[0] + I[1] >= I[2] and I[1] + I[2] >= I[0] and I[0] + I[2] >= I[1]
    tool = m.body("tool").id
    assert m.body_subtreemass[tool] == pytest.approx(0.5)
    assert np.linalg.norm(m.body_ipos[tool][:2]) > 0.005  # centre of mass off the tool axis


def test_ft_sensors_sit_on_the_ft_site_in_the_tool_body(arm_model):
    m = arm_model
    site = m.site("ft_sensor")
    assert m.body(site.bodyid[0]).name == "tool"
    assert m.sensor("ft_force").objid[0] == site.id and m.sensor("ft_torque").objid[0] == site.id


def test_flange_follows_the_dh_table(arm_model):
    m, d = arm_model, mujoco.MjData(arm_model)
    rng = np.random.default_rng(0)
    for q in rng.uniform(m.jnt_range[:, 0], m.jnt_range[:, 1], (5, 7)):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        T = np.eye(4)
        for i in range(7):
            T = T @ _dh(DH_A[i], DH_D[i], DH_ALPHA[i], q[i])
        T = T @ _dh(0, FLANGE_D, 0, 0)
        flange = make_transform(d.site("flange").xmat.reshape(3, 3), d.site("flange").xpos)
        np.testing.assert_allclose(flange, T, atol=1e-9)


def test_pinocchio_loads_the_arm_and_matches_mujoco(arm_model):
    pin = pytest.importorskip("pinocchio")
    pm = pin.buildModelFromMJCF(str(ARM_XML))
    pd = pm.createData()
    m, d = arm_model, mujoco.MjData(arm_model)
    assert pm.nq == 7
    np.testing.assert_allclose(pm.effortLimit, TAU_MAX)
    rng = np.random.default_rng(1)
    for _ in range(3):
        q = rng.uniform(m.jnt_range[:, 0], m.jnt_range[:, 1])
        v = rng.normal(size=7)
        d.qpos[:], d.qvel[:] = q, v
        mujoco.mj_forward(m, d)
        pin.framesForwardKinematics(pm, pd, q)
        for site in ("flange", "ft_sensor", "tcp"):
            oMf = pd.oMf[pm.getFrameId(site)]
            np.testing.assert_allclose(oMf.translation, d.site(site).xpos, atol=1e-10)
            np.testing.assert_allclose(oMf.rotation, d.site(site).xmat.reshape(3, 3), atol=1e-10)
        np.testing.assert_allclose(pin.nonLinearEffects(pm, pd, q, v), d.qfrc_bias, atol=1e-9)
        M = np.zeros((7, 7))
        mujoco.mj_fullM(m, d, M)
        np.testing.assert_allclose(pin.crba(pm, pd, q), M, atol=1e-9)


def test_scene_has_table_cameras_and_separate_timestep():
    m = mujoco.MjModel.from_xml_path(str(SCENE_XML))
    assert {m.camera(i).name for i in range(m.ncam)} == {"scene_camera", "wrist_camera"}
    assert m.geom("table_top").id >= 0 and m.body("box").id >= 0
    assert m.opt.timestep == pytest.approx(0.001)
    np.testing.assert_allclose(m.key("home").qpos[:7], HOME_Q)
