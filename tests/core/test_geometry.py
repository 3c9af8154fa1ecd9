"""Geometry round trips (hypothesis)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from lag_hw import geometry as g

finite = st.floats(-10, 10, allow_nan=False, allow_infinity=False)
vec3 = arrays(np.float64, 3, elements=finite)
quat = arrays(np.float64, 4, elements=st.floats(-1, 1, allow_nan=False)).filter(lambda q: np.linalg.norm(q) > 1e-3)


def rot(q):
    return g.quat_to_matrix(q)


@given(quat)
def test_quat_matrix_round_trip(q):
    R = rot(q)
    assert g.is_rotation(R)
    q2 = g.matrix_to_quat(R)
    qn = q / np.linalg.norm(q)
    assert np.allclose(q2, qn, atol=1e-9) or np.allclose(q2, -qn, atol=1e-9)
    np.testing.assert_allclose(g.quat_to_matrix(q2), R, atol=1e-9)


def test_quat_order_is_wxyz():
    # 90 deg about z: w = cos(45), z = sin(45)
    R = g.quat_to_matrix([np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)])
    np.testing.assert_allclose(R @ [1, 0, 0], [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(g.quat_wxyz_to_xyzw([1, 2, 3, 4]), [2, 3, 4, 1])
    np.testing.assert_allclose(g.quat_xyzw_to_wxyz([2, 3, 4, 1]), [1, 2, 3, 4])


@given(quat)
def test_rot6d_is_first_two_columns_and_round_trips(q):
    R = rot(q)
    r6 = g.matrix_to_rot6d(R)
    np.testing.assert_allclose(r6[:3], R[:, 0])
    np.testing.assert_allclose(r6[3:], R[:, 1])
    np.testing.assert_allclose(g.rot6d_to_matrix(r6), R, atol=1e-9)


@given(quat, arrays(np.float64, 6, elements=st.floats(-0.05, 0.05)))
def test_rot6d_gram_schmidt_gives_a_rotation_keeping_the_first_column_direction(q, noise):
    r6 = g.matrix_to_rot6d(rot(q)) + noise
    R = g.rot6d_to_matrix(r6)
    assert g.is_rotation(R, atol=1e-9)
    np.testing.assert_allclose(R[:, 0], r6[:3] / np.linalg.norm(r6[:3]), atol=1e-9)


def test_rot6d_batched():
    Rs = np.stack([g.so3_exp(w) for w in np.random.default_rng(0).normal(size=(5, 3))])
    np.testing.assert_allclose(g.rot6d_to_matrix(g.matrix_to_rot6d(Rs)), Rs, atol=1e-9)


@given(quat, vec3, quat, vec3)
def test_compose_invert(q1, p1, q2, p2):
    A = g.make_transform(rot(q1), p1)
    B = g.make_transform(rot(q2), p2)
    np.testing.assert_allclose(g.compose(A, g.invert(A)), np.eye(4), atol=1e-9)
    np.testing.assert_allclose(g.invert(g.compose(A, B)), g.compose(g.invert(B), g.invert(A)), atol=1e-9)
    pts = np.array([[0.1, 0.2, 0.3], [1.0, -1.0, 0.5]])
    np.testing.assert_allclose(g.transform_points(g.compose(A, B), pts),
                               g.transform_points(A, g.transform_points(B, pts)), atol=1e-9)


@given(arrays(np.float64, 3, elements=st.floats(-3.1, 3.1)))
def test_so3_exp_log_round_trip(w):
    if np.linalg.norm(w) >= np.pi - 1e-3:
        w = w / np.linalg.norm(w) * (np.pi - 1e-3)
    R = g.so3_exp(w)
    assert g.is_rotation(R)
    np.testing.assert_allclose(g.so3_log(R), w, atol=1e-6)


def test_so3_log_near_pi():
    for axis in (np.array([1.0, 0, 0]), np.array([0, 1.0, 1.0]) / np.sqrt(2)):
        R = g.so3_exp(axis * (np.pi - 1e-7))
        w = g.so3_log(R)
        np.testing.assert_allclose(g.so3_exp(w), R, atol=1e-6)
        assert abs(np.linalg.norm(w) - np.pi) < 1e-5


@settings(max_examples=50)
@given(quat, quat, st.floats(0, 1))
def test_slerp_endpoints_and_constant_speed(q0, q1, s):
    R0, R1 = rot(q0), rot(q1)
    np.testing.assert_allclose(g.slerp(R0, R1, 0.0), R0, atol=1e-9)
    np.testing.assert_allclose(g.slerp(R0, R1, 1.0), R1, atol=1e-6)
    Rs = g.slerp(R0, R1, s)
    total = g.rotation_angle(R0.T @ R1)
    assert abs(g.rotation_angle(R0.T @ Rs) - s * total) < 1e-6
    # The quaternion slerp agrees with the matrix one.
    Rq = g.quat_to_matrix(g.quat_slerp(g.matrix_to_quat(R0), g.matrix_to_quat(R1), s))
    if total < np.pi - 1e-3:
        np.testing.assert_allclose(Rq, Rs, atol=1e-6)


def test_interpolate_transform_midpoint():
    T0 = g.make_transform(np.eye(3), [0, 0, 0])
    T1 = g.make_transform(g.so3_exp([0, 0, np.pi / 2]), [1, 2, 3])
    Tm = g.interpolate_transform(T0, T1, 0.5)
    np.testing.assert_allclose(Tm[:3, 3], [0.5, 1, 1.5])
    np.testing.assert_allclose(Tm[:3, :3], g.so3_exp([0, 0, np.pi / 4]), atol=1e-12)


def test_is_rotation_rejects_bad_matrices():
    assert not g.is_rotation(np.diag([1.0, 1.0, -1.0]))
    assert not g.is_rotation(2 * np.eye(3))
    assert not g.is_rotation(np.full((3, 3), np.nan))
    assert not g.is_rotation(np.eye(4))


@given(quat, vec3, arrays(np.float64, 6, elements=finite))
def test_transform_wrench_preserves_power_and_batches(q, p, w):
    T_a_b = g.make_transform(rot(q), p)
    w_a = g.transform_wrench(T_a_b, w)
    # Power is frame independent: a twist V_a = Ad(T_a_b) V_b does the same work on w_a as V_b on w_b.
    R = T_a_b[:3, :3]
    v_b, om_b = np.array([0.3, -0.1, 0.2]), np.array([0.05, 0.4, -0.2])
    om_a = R @ om_b
    v_a = R @ v_b + np.cross(p, om_a)
    assert np.isclose(w_a[:3] @ v_a + w_a[3:] @ om_a, w[:3] @ v_b + w[3:] @ om_b, atol=1e-6)
    np.testing.assert_allclose(g.transform_wrench(g.invert(T_a_b), w_a), w, atol=1e-6)
    np.testing.assert_allclose(g.transform_wrench(T_a_b, np.stack([w, w]))[1], w_a, atol=1e-9)
