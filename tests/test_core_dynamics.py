"""Dynamics terms (issue items 2, 3): skew Coriolis, potential energy vs g_v, energy balance."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.integrate import simpson

from subcontact.core import dynamics, kinematics
from subcontact.core.contact import Wall
from subcontact.core.plant import Plant


# ---------------------------------------------------------------------------------------------
# Item 2: Coriolis
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["rexrov", "bluerov2_heavy"])
def test_coriolis_power_free(name, request):
    veh = request.getfixturevalue("rexrov" if name == "rexrov" else "bluerov")
    M = veh.M_v()
    rng = np.random.default_rng(11)
    for _ in range(200):
        v = rng.normal(scale=[1, 1, 1, 0.5, 0.5, 0.5])
        C = dynamics.coriolis_matrix(M, v)
        scale = np.linalg.norm(M) * v @ v * np.linalg.norm(v)
        assert abs(v @ C @ v) <= 1e-14 * scale
        np.testing.assert_allclose(C, -C.T, rtol=0, atol=0)       # skew-symmetric (m2c form)
        cv = dynamics.coriolis_vector(tuple(M @ v), tuple(v))
        np.testing.assert_allclose(cv, C @ v, rtol=0, atol=1e-12 * scale)


def test_coriolis_matches_kirchhoff(rexrov):
    """C(v) v from Kirchhoff's equations with momenta (p, h) = M v:
    force part omega x p, moment part omega x h + v_1 x p (Fossen 2011 eq. (6.40))."""
    M = rexrov.M_v()
    rng = np.random.default_rng(12)
    for _ in range(50):
        v = rng.normal(size=6)
        p, hmom = (M @ v)[:3], (M @ v)[3:]
        expected = np.concatenate([np.cross(v[3:], p), np.cross(v[3:], hmom) + np.cross(v[:3], p)])
        np.testing.assert_allclose(dynamics.coriolis_matrix(M, v) @ v, expected, rtol=1e-13, atol=1e-10)


# ---------------------------------------------------------------------------------------------
# Item 3a: U(q) and g_v(q) = J_v^{-T} dU/dq
# ---------------------------------------------------------------------------------------------

def test_potential_gradient_is_restoring(rexrov):
    # offsets in all three axes so every term of g_v is exercised
    veh = dataclasses.replace(rexrov, r_g=(0.02, -0.03, 0.05), r_b=(-0.04, 0.01, -0.3))
    W, B = veh.weight, veh.buoyancy
    rng = np.random.default_rng(5)
    for _ in range(30):
        q = np.concatenate([rng.uniform(-3, 3, 3), rng.uniform(-1.0, 1.0, 2), rng.uniform(-3, 3, 1)])
        U = lambda qq: dynamics.potential_energy(W, B, veh.r_g, veh.r_b, qq)
        eps = 1e-6
        grad = np.array([(U(q + eps * e) - U(q - eps * e)) / (2 * eps) for e in np.eye(6)])
        g_from_U = np.linalg.solve(kinematics.J_v_matrix(q).T, grad)
        g = np.array(dynamics.restoring_vector(W, B, veh.r_g, veh.r_b, q[3], q[4]))
        np.testing.assert_allclose(g_from_U, g, rtol=0, atol=1e-6 * (W + B) * 0.3)


def test_restoring_first_principles(rexrov, indep):
    """g_v = -(f_W + f_B, r_g x f_W + r_b x f_B) with f_W = R^T (0,0,W), f_B = -R^T (0,0,B)."""
    veh = dataclasses.replace(rexrov, r_g=(0.02, -0.03, 0.05), r_b=(-0.04, 0.01, -0.3))
    W, B = veh.weight, veh.buoyancy
    rng = np.random.default_rng(6)
    for _ in range(30):
        phi, theta, psi = rng.uniform(-1.2, 1.2, 3)
        R = indep.R(phi, theta, psi)
        fW, fB = R.T @ [0, 0, W], -R.T @ [0, 0, B]
        expected = -np.concatenate([fW + fB, np.cross(veh.r_g, fW) + np.cross(veh.r_b, fB)])
        g = dynamics.restoring_vector(W, B, veh.r_g, veh.r_b, phi, theta)
        np.testing.assert_allclose(g, expected, rtol=0, atol=1e-9 * W)


# ---------------------------------------------------------------------------------------------
# Item 3b: energy conservation (undamped) and energy balance (damped), Plant.step at h = 1 ms
# ---------------------------------------------------------------------------------------------

X0 = (0.5, -0.3, 1.0, 0.1, -0.05, 0.2,            # q: all six coordinates nonzero
      0.3, -0.2, 0.15, 0.1, -0.08, 0.12)          # v: nonzero in all 6 DOF
H = 1e-3
N_STEPS = 10_000                                   # 10 s


def _simulate_free(veh):
    plant = Plant(veh, Wall(mode="none"))
    M = veh.M_v()
    W, B = veh.weight, veh.buoyancy

    def energy(x):
        v = np.asarray(x[6:])
        return 0.5 * v @ M @ v + dynamics.potential_energy(W, B, veh.r_g, veh.r_b, x[:6])

    def power(x):
        v = np.asarray(x[6:])
        return v @ dynamics.damping_matrix(veh.damping_linear, veh.damping_quadratic, v) @ v

    x = X0
    E, P, X = [energy(x)], [power(x)], [x]
    for _ in range(N_STEPS):
        x = plant.step(x, (0.0,) * 6, H)
        E.append(energy(x))
        P.append(power(x))
        X.append(x)
    return np.array(E), np.array(P), np.array(X)


@pytest.fixture(scope="module")
def undamped_run(rexrov):
    veh = dataclasses.replace(rexrov, damping_linear=(0.0,) * 6, damping_quadratic=(0.0,) * 6)
    return veh, _simulate_free(veh)


@pytest.fixture(scope="module")
def damped_run(rexrov):
    return rexrov, _simulate_free(rexrov)


def test_energy_conserved_without_damping(undamped_run):
    veh, (E, P, X) = undamped_run
    v0 = np.asarray(X0[6:])
    KE0 = 0.5 * v0 @ veh.M_v() @ v0
    # U has an arbitrary offset, so |E| is no scale; the kinetic energy in play is.
    drift = np.abs(E - E[0]).max() / KE0
    print(f"\n[energy] undamped 10 s, h=1ms: max |E-E0|/KE0 = {drift:.3e} "
          f"(E0 = {E[0]:.6f} J, KE0 = {KE0:.6f} J)")
    assert np.all(P == 0.0)
    # the motion is a genuine 6-DOF one (energy exchanged between kinetic and potential)
    KE = 0.5 * np.einsum("ij,jk,ik->i", X[:, 6:], veh.M_v(), X[:, 6:])
    assert KE.max() - KE.min() > 0.1 * KE0
    assert np.abs(X[:, 3:5]).max() < 1.0                 # far from the Euler singularity
    assert drift < 1e-6


def test_energy_lost_equals_dissipated(damped_run):
    veh, (E, P, X) = damped_run
    lost = E[0] - E
    diss_trap = np.concatenate([[0.0], np.cumsum(0.5 * H * (P[1:] + P[:-1]))])
    rel_trap = np.abs(lost - diss_trap).max() / diss_trap[-1]
    diss_simp = simpson(P, dx=H)
    rel_simp = abs(lost[-1] - diss_simp) / diss_simp
    print(f"\n[energy] damped 10 s: lost {lost[-1]:.6f} J, int v^T D v dt = {diss_trap[-1]:.6f} J "
          f"(trapezoid, max rel err {rel_trap:.2e}); Simpson rel err {rel_simp:.2e}")
    assert lost[-1] > 0.5 * (0.5 * np.asarray(X0[6:]) @ veh.M_v() @ np.asarray(X0[6:]))
    assert np.all(np.diff(E) < 0.0)              # damping only removes energy (u = 0)
    # trapezoid truncation ~ h^2/12 |P''|/|P| ~ 1e-7 for P varying on ~0.5 s; allow 1e-6
    assert rel_trap < 1e-6
    # Simpson (O(h^4)) removes the quadrature error; what remains is the integrator's
    assert rel_simp < 1e-9
