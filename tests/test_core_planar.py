"""Planar reduction (issue item 4): the 6-DOF plant with no lateral excitation is the paper's x-z model.

The paper's simulator is vertical-planar (Sec. 4, eqs. (46)-(47)): q = (x, z, theta), v = (u, w, q).
Vehicle: BlueROV2 Heavy, port/starboard symmetric. To exercise the coupling terms we move the CG and
CB within the x-z plane (which keeps the symmetry): M_v then couples u-q and w-q, never (u, w, q) with
(v, p, r). The reference 3-DOF model below is written from first principles (Kirchhoff's equations in
the plane), independent of the core, and integrated with scipy.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from subcontact.core.contact import Wall
from subcontact.core.plant import Plant

LON = [0, 2, 4]   # u, w, q  (and x, z, theta in q)
LAT = [1, 3, 5]   # v, p, r  (and y, phi, psi)

H = 1e-3
T_END = 5.0
TAU3 = np.array([6.0, -4.0, 0.3])          # (X, Z, M) thrust held constant; Y = K = N = 0
Q0_3 = np.array([0.2, 0.8, 0.15])          # x, z, theta
V0_3 = np.array([0.3, -0.1, 0.2])          # u, w, q


@pytest.fixture(scope="module")
def planar_vehicle(bluerov):
    return dataclasses.replace(bluerov, r_g=(0.01, 0.0, 0.02), r_b=(-0.005, 0.0, -0.01))


def test_mass_matrix_decouples(planar_vehicle):
    M = planar_vehicle.M_v()
    assert np.all(M[np.ix_(LON, LAT)] == 0.0)
    assert np.all(M[np.ix_(LAT, LON)] == 0.0)
    # ... but the planar block itself is coupled (CG offset and the CB-referenced added mass)
    M3 = M[np.ix_(LON, LON)]
    assert abs(M3[0, 2]) > 1e-3 and abs(M3[1, 2]) > 1e-3


def planar_rhs_factory(veh):
    M3 = veh.M_v()[np.ix_(LON, LON)]
    M3_inv = np.linalg.inv(M3)
    lin = -np.asarray(veh.damping_linear)[LON]
    quad = -np.asarray(veh.damping_quadratic)[LON]
    W, B = veh.weight, veh.buoyancy
    xg, _, zg = veh.r_g
    xb, _, zb = veh.r_b

    def rhs(t, y):
        x, z, th, u, w, q = y
        nu = np.array([u, w, q])
        # Kirchhoff in the x-z plane, momenta (p_u, p_w, h_q) = M3 nu, omega = (0, q, 0):
        #   surge  + (omega x p)_x = q p_w,  heave + (omega x p)_z = -q p_u,
        #   pitch  + (v_1 x p)_y   = w p_u - u p_w
        pu, pw, _ = M3 @ nu
        c = np.array([q * pw, -q * pu, w * pu - u * pw])
        d = (lin + quad * np.abs(nu)) * nu
        # restoring: weight W down at r_g, buoyancy B up at r_b; body components of e_z(NED) are
        # (-sin th, 0, cos th); pitch moment (r x f)_y = r_z f_x - r_x f_z
        s, co = math.sin(th), math.cos(th)
        fW = W * np.array([-s, co])
        fB = -B * np.array([-s, co])
        mom = (zg * fW[0] - xg * fW[1]) + (zb * fB[0] - xb * fB[1])
        g = -np.array([fW[0] + fB[0], fW[1] + fB[1], mom])
        nu_dot = M3_inv @ (TAU3 - c - d - g)
        return [u * co + w * s, -u * s + w * co, q, *nu_dot]

    return rhs


@pytest.fixture(scope="module")
def planar_runs(planar_vehicle):
    plant = Plant(planar_vehicle, Wall(mode="none"))
    x = [0.0] * 12
    for i, k in enumerate(LON):
        x[k] = Q0_3[i]
        x[6 + k] = V0_3[i]
    u = [0.0] * 6
    for i, k in enumerate(LON):
        u[k] = TAU3[i]
    x, u = tuple(x), tuple(u)
    n = int(round(T_END / H))
    traj = np.empty((n + 1, 12))
    traj[0] = x
    for k in range(n):
        x = plant.step(x, u, H)
        traj[k + 1] = x
    ref = solve_ivp(planar_rhs_factory(planar_vehicle), (0.0, T_END), np.concatenate([Q0_3, V0_3]),
                    method="DOP853", rtol=1e-11, atol=1e-13, dense_output=True)
    assert ref.success
    return traj, ref


def test_lateral_states_stay_zero(planar_runs):
    traj, _ = planar_runs
    lateral = traj[:, LAT + [6 + k for k in LAT]]
    print(f"\n[planar] max |y, phi, psi, v, p, r| over 5 s = {np.abs(lateral).max():.3e}")
    assert np.abs(lateral).max() <= 1e-12


def test_planar_motion_matches_3dof_model(planar_runs):
    traj, ref = planar_runs
    cols = LON + [6 + k for k in LON]
    t = np.linspace(0.0, T_END, traj.shape[0])
    expected = ref.sol(t).T
    err = np.abs(traj[:, cols] - expected).max(axis=0)
    print(f"\n[planar] max |6-DOF - 3-DOF| over 5 s (x z th u w q): {np.array2string(err, precision=2)}")
    # the motion is not trivial: it travels and pitches
    assert abs(expected[-1, 0] - Q0_3[0]) > 0.1 and np.ptp(expected[:, 2]) > 0.05
    np.testing.assert_allclose(traj[-1, cols], expected[-1], rtol=0, atol=1e-8)
    assert err.max() < 1e-8
