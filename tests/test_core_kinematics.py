"""Kinematics (issue item 6): paper eqs. (2), (4), (35); rotation matrix; angular velocity."""

from __future__ import annotations

import numpy as np
import pytest

from subcontact.core import kinematics as kin


def _random_poses(seed, n=100):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        q = np.concatenate([rng.uniform(-5, 5, 3), rng.uniform(-1.3, 1.3, 2), rng.uniform(-3.1, 3.1, 1)])
        yield q, rng.normal(size=6)


def test_q_dot_and_v_are_inverse_maps():
    for q, v in _random_poses(1):
        qd = kin.q_dot_from_v(q, v)
        np.testing.assert_allclose(kin.v_from_q_dot(q, qd), v, rtol=0, atol=1e-12 * (1 + np.abs(qd).max()))
        np.testing.assert_allclose(kin.q_dot_from_v(q, kin.v_from_q_dot(q, v)), v, rtol=0,
                                   atol=1e-11 * (1 + np.abs(v).max() / np.cos(q[4]) ** 2))


def test_J_v_matrix(indep):
    for q, v in _random_poses(2):
        qd = np.array(kin.q_dot_from_v(q, v))
        J = kin.J_v_matrix(q)
        np.testing.assert_allclose(J @ qd, v, rtol=0, atol=1e-12 * (1 + np.abs(qd).max()))
        np.testing.assert_allclose(J, indep.J_v(q), rtol=0, atol=1e-12)


def test_input_map_inverts_eq4():
    """u_q = J_v^T u (4) and u = J_v^{-T} u_q (35) are inverses; power is invariant: u_q.q_dot = u.v."""
    rng = np.random.default_rng(33)
    for q, u in _random_poses(3):
        J = kin.J_v_matrix(q)
        u_q = J.T @ u
        np.testing.assert_allclose(kin.map_u_q_to_u(q, u_q), u, rtol=0, atol=1e-12 * (1 + np.abs(u_q).max()))
        v = rng.normal(size=6)
        qd = np.array(kin.q_dot_from_v(q, v))
        assert u_q @ qd == pytest.approx(u @ v, rel=1e-11, abs=1e-11)


def test_rotation_orthonormal_det1_matches_scipy(indep):
    for q, _ in _random_poses(4):
        R = kin.rotation_matrix(*q[3:6])
        np.testing.assert_allclose(R @ R.T, np.eye(3), rtol=0, atol=1e-14)
        assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-14)
        np.testing.assert_allclose(R, indep.R(*q[3:6]), rtol=0, atol=1e-14)
        np.testing.assert_allclose(np.array(kin.rotation(*q[3:6])), R.ravel(), rtol=0, atol=0)


def test_angular_velocity_from_rotation_derivative(indep):
    """omega_body from S(omega) = R^T R_dot (numerical R_dot along Theta(t) = Theta + t Theta_dot)."""
    for q, w in _random_poses(5, 40):
        Th, Thd = q[3:6], w[3:6]
        eps = 1e-6
        Rdot = (indep.R(*(Th + eps * Thd)) - indep.R(*(Th - eps * Thd))) / (2 * eps)
        S = indep.R(*Th).T @ Rdot
        omega = np.array([S[2, 1], S[0, 2], S[1, 0]])
        v = kin.v_from_q_dot(q, np.concatenate([[0, 0, 0], Thd]))
        np.testing.assert_allclose(v[3:], omega, rtol=0, atol=1e-8 * (1 + np.abs(Thd).max()))
        # linear part: v_1 = R^T p_dot
        pd = w[:3]
        np.testing.assert_allclose(kin.v_from_q_dot(q, np.concatenate([pd, [0, 0, 0]]))[:3],
                                   indep.R(*Th).T @ pd, rtol=0, atol=1e-13)
