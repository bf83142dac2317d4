"""Wall constraint (issue item 7): J_varphi, normalisation, validation, contact wrench."""

from __future__ import annotations

import math

import numpy as np
import pytest

from subcontact.core.contact import J_varphi, J_varphi_normalized, Wall, WallError, contact_geometry
from subcontact.core.plant import Plant

TILTED = dict(n=(1.0, 0.3, -0.2), d=1.5, r_c=(0.4, -0.2, 0.3))


def _poses(seed, n=50):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield np.concatenate([rng.uniform(-3, 3, 3), rng.uniform(-1.2, 1.2, 2), rng.uniform(-3, 3, 1)])


def test_varphi_is_signed_distance_of_contact_point(indep):
    wall = Wall(**TILTED)
    n = np.array(TILTED["n"]) / np.linalg.norm(TILTED["n"])
    for q in _poses(1):
        c = q[:3] + indep.R(*q[3:6]) @ np.array(TILTED["r_c"])
        # distance of c from the plane {p : n_raw . p = d_raw}
        dist = (np.dot(TILTED["n"], c) - TILTED["d"]) / np.linalg.norm(TILTED["n"])
        assert contact_geometry(wall, q, (0.0,) * 6)[0] == pytest.approx(dist, abs=1e-13)
        assert dist == pytest.approx(n @ c - wall.d, abs=1e-13)


def test_J_varphi_is_numerical_gradient():
    wall = Wall(**TILTED)
    varphi = lambda q: contact_geometry(wall, q, (0.0,) * 6)[0]
    for q in _poses(2):
        eps = 1e-6
        grad = np.array([(varphi(q + eps * e) - varphi(q - eps * e)) / (2 * eps) for e in np.eye(6)])
        np.testing.assert_allclose(J_varphi(wall, q), grad, rtol=0, atol=1e-9)
        Jn = np.array(J_varphi_normalized(wall, q))
        assert np.linalg.norm(Jn) == pytest.approx(1.0, abs=1e-15)
        np.testing.assert_allclose(Jn, grad / np.linalg.norm(grad), rtol=0, atol=1e-9)
        # rotation part really depends on the pose (r_c != 0)
        assert np.linalg.norm(grad[3:]) > 1e-3


def test_varphi_dot_is_J_varphi_q_dot():
    """eq. (8): varphi_dot = J_varphi q_dot = a^T v."""
    from subcontact.core.kinematics import q_dot_from_v

    wall = Wall(**TILTED)
    rng = np.random.default_rng(3)
    for q in _poses(3):
        v = rng.normal(size=6)
        _, phid, a, _ = contact_geometry(wall, q, v)
        assert phid == pytest.approx(np.dot(J_varphi(wall, q), q_dot_from_v(q, v)), rel=1e-12, abs=1e-12)
        assert phid == pytest.approx(np.dot(a, v), rel=1e-12, abs=1e-12)


def test_paper_wall():
    """eq. (48): varphi = x - 2, J_varphi = e_x for r_c = 0 at any attitude."""
    wall = Wall()
    for q in _poses(4):
        assert contact_geometry(wall, q, (0.0,) * 6)[0] == pytest.approx(q[0] - 2.0, abs=1e-14)
        np.testing.assert_array_equal(J_varphi_normalized(wall, q), (1.0, 0, 0, 0, 0, 0))


def test_wall_normalizes_n():
    w = Wall(n=(3.0, 0.0, 4.0), d=10.0)
    np.testing.assert_allclose(w.n, (0.6, 0.0, 0.8), rtol=0, atol=1e-15)
    assert w.d == pytest.approx(2.0, abs=1e-15)        # same plane: 3x + 4z = 10  <=>  0.6x + 0.8z = 2
    on_plane = np.array([2.0, 5.0, 1.0])                # 3*2 + 4*1 = 10
    assert contact_geometry(w, tuple(on_plane) + (0.0,) * 3, (0.0,) * 6)[0] == pytest.approx(0.0, abs=1e-14)
    s1, s2 = w.eigenvalues()
    assert (s1 * s2).real == pytest.approx(w.P, rel=1e-12) and (-(s1 + s2)).real == pytest.approx(w.D, rel=1e-12)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(n=(0.0, 0.0, 0.0)), "'n'"),
        (dict(n=(1e-14, 0.0, 0.0)), "'n'"),
        (dict(P=-1.0), "'P'"),
        (dict(D=-1.0), "'D'"),
        (dict(mode="sticky"), "'mode'"),
        (dict(d=float("nan")), "'d'"),
        (dict(r_c=(0.0, float("inf"), 0.0)), "'r_c.y'"),
    ],
)
def test_wall_rejects(kwargs, name):
    with pytest.raises(WallError) as exc:
        Wall(**kwargs)
    assert name in str(exc.value)


def test_contact_wrench_inertial(rexrov, indep):
    wall = Wall(**TILTED)
    plant = Plant(rexrov, wall)
    rng = np.random.default_rng(5)
    n = np.asarray(wall.n)
    for q in _poses(6, 20):
        lam = rng.normal(scale=300.0)
        F = np.array(plant.contact_wrench_inertial(tuple(q) + (0.0,) * 6, lam))
        assert np.linalg.norm(F[:3]) == pytest.approx(abs(lam), rel=1e-14)
        np.testing.assert_allclose(F[:3], lam * n, rtol=0, atol=1e-12 * abs(lam))
        R = indep.R(*q[3:6])
        np.testing.assert_allclose(F[3:], np.cross(R @ np.asarray(wall.r_c), lam * n), rtol=0,
                                   atol=1e-12 * abs(lam))
        # in the body frame it is a lambda (paper eq. (10)): J_R F^(0) = F^(v)
        _, _, a, _ = contact_geometry(wall, q, (0.0,) * 6)
        np.testing.assert_allclose(np.concatenate([R.T @ F[:3], R.T @ F[3:]]), np.asarray(a) * lam,
                                   rtol=0, atol=1e-12 * abs(lam))


def test_tau_c_equals_Jq_T_Fc(rexrov, indep):
    """eq. (5): tau_c = J_v^T F^(v) = J_q^T F^(0) = J_varphi^T lambda (the generalized contact force)."""
    wall = Wall(**TILTED)
    plant = Plant(rexrov, wall)
    for q in _poses(7, 20):
        lam = 123.0
        F0 = np.array(plant.contact_wrench_inertial(tuple(q) + (0.0,) * 6, lam))
        R = indep.R(*q[3:6])
        Jq = np.eye(6)
        Jq[3:, 3:] = R @ indep.T_inv(q[3], q[4])          # J_theta = R T^{-1}: omega^(0) = J_theta Theta_dot
        np.testing.assert_allclose(Jq.T @ F0, lam * np.array(J_varphi(wall, q)), rtol=1e-12, atol=1e-9)
