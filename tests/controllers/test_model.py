"""The Pinocchio model agrees with MuJoCo (same MJCF) at random states."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from controllers.model import RobotModel
from drivers.mujoco import ARM_XML as PANDA_XML
from lag_hw.errors import ConfigurationError


@pytest.fixture(scope="module")
def mj():
    m = mujoco.MjModel.from_xml_path(str(PANDA_XML))
    return m, mujoco.MjData(m)


def _mj_terms(m, d, q, dq):
    d.qpos[:] = q
    d.qvel[:] = dq
    mujoco.mj_forward(m, d)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "tcp")
    jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    mujoco.mj_jacSite(m, d, jp, jr, sid)
    T = np.eye(4)
    T[:3, :3] = d.site_xmat[sid].reshape(3, 3)
    T[:3, 3] = d.site_xpos[sid]
    return M, d.qfrc_bias.copy(), np.vstack([jp, jr]), T


def test_terms_match_mujoco_at_random_states(panda_model, mj):
    m, d = mj
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = rng.uniform(panda_model.q_min, panda_model.q_max)
        dq = rng.normal(scale=1.5, size=7)
        M, bias, J, T = _mj_terms(m, d, q, dq)
        t = panda_model.compute(q, dq)
        np.testing.assert_allclose(t.M, M, atol=1e-8)
        np.testing.assert_allclose(t.bias, bias, atol=1e-8)
        np.testing.assert_allclose(t.J, J, atol=1e-8)
        np.testing.assert_allclose(t.T_base_tcp, T, atol=1e-8)
        np.testing.assert_allclose(t.Minv @ t.M, np.eye(7), atol=1e-8)
        # gravity alone = bias at zero velocity
        _, g, _, _ = _mj_terms(m, d, q, np.zeros(7))
        np.testing.assert_allclose(t.gravity, g, atol=1e-8)
        np.testing.assert_allclose(panda_model.gravity(q), g, atol=1e-8)
        np.testing.assert_allclose(panda_model.jacobian(q), J, atol=1e-8)
        np.testing.assert_allclose(panda_model.forward_kinematics(q), T, atol=1e-8)
        np.testing.assert_allclose(panda_model.mass_matrix(q), M, atol=1e-8)
        np.testing.assert_allclose(panda_model.bias_forces(q, dq), bias, atol=1e-8)


def test_jacobian_matches_finite_differences(panda_model):
    q = np.array([0.1, -0.5, 0.3, -2.0, 0.2, 1.4, 0.6])
    J = panda_model.jacobian(q)
    h = 1e-6
    for i in range(7):
        dq = np.zeros(7)
        dq[i] = h
        Tp, Tm = panda_model.forward_kinematics(q + dq), panda_model.forward_kinematics(q - dq)
        v = (Tp[:3, 3] - Tm[:3, 3]) / (2 * h)
        dR = (Tp[:3, :3] - Tm[:3, :3]) / (2 * h) @ panda_model.forward_kinematics(q)[:3, :3].T
        w = np.array([dR[2, 1], dR[0, 2], dR[1, 0]])
        np.testing.assert_allclose(J[:3, i], v, atol=1e-6)
        np.testing.assert_allclose(J[3:, i], w, atol=1e-6)


def test_ft_frame_and_limits(panda_model):
    T_tcp = panda_model.forward_kinematics(np.zeros(7))
    T_ft = panda_model.forward_kinematics(np.zeros(7), "ft_sensor")
    # tcp is 0.115 m along the tool's z axis from the F/T site
    np.testing.assert_allclose(np.linalg.inv(T_ft) @ T_tcp[:, 3], [0, 0, 0.115, 1], atol=1e-12)
    np.testing.assert_allclose(panda_model.q_max[3], -0.0698)


def test_unknown_frame_lists_frames():
    with pytest.raises(ConfigurationError, match="unknown frame 'flang'.*flange.*tcp"):
        RobotModel(PANDA_XML, tcp_frame="flang")


def test_unknown_joint_and_missing_file(tmp_path):
    with pytest.raises(ConfigurationError, match="joint8"):
        RobotModel(PANDA_XML, joint_names=tuple(f"joint{i}" for i in range(1, 9)))
    with pytest.raises(ConfigurationError, match="does not exist"):
        RobotModel(tmp_path / "nope.xml")


def test_wrong_state_shape_rejected(panda_model):
    with pytest.raises(ValueError, match=r"shape \(7,\)"):
        panda_model.compute(np.zeros(6), np.zeros(7))
