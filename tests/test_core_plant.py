"""Constrained plant (issue item 5): lambda from (18) enforces (17); Plant.step vs scipy Radau."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from subcontact.core.contact import Wall, contact_geometry
from subcontact.core.plant import ConstraintErrorSolution, Plant

TILTED = dict(n=(1.0, 0.3, -0.2), d=1.5, r_c=(0.4, -0.2, 0.3))


def _random_states(rng, n):
    for _ in range(n):
        q = np.concatenate([rng.uniform(-2, 3, 3), rng.uniform(-0.6, 0.6, 2), rng.uniform(-3, 3, 1)])
        v = rng.normal(scale=[0.5, 0.5, 0.5, 0.3, 0.3, 0.3])
        u = rng.normal(scale=[800, 800, 800, 300, 300, 300])
        yield q, v, u


@pytest.mark.parametrize("vehname", ["rexrov", "bluerov"])
def test_lambda_enforces_constraint_dynamics(vehname, request, indep):
    """varphi'' + D varphi' + P varphi = 0 along Plant.rhs, with varphi'' from rigid-body kinematics.

    Independent of the core's a/adot: for the contact point c = p + R r_c,
        c''  = R [ omega x v_1 + v_1' + omega x (omega x r_c) + omega' x r_c ],
        varphi'' = n . c'',   varphi' = n . R (v_1 + omega x r_c),   varphi = n . c - d.
    """
    veh = request.getfixturevalue(vehname)
    wall = Wall(**TILTED)
    plant = Plant(veh, wall)
    n = np.asarray(wall.n)
    rc = np.asarray(wall.r_c)
    worst = 0.0
    for q, v, u in _random_states(np.random.default_rng(21), 50):
        xdot, lam = plant.rhs(tuple(q) + tuple(v), tuple(u))
        R = indep.R(*q[3:6])
        v1, om = v[:3], v[3:]
        v1d, omd = np.asarray(xdot[9 - 3:9]), np.asarray(xdot[9:12])
        varphi = n @ (q[:3] + R @ rc) - wall.d
        varphi_d = n @ R @ (v1 + np.cross(om, rc))
        varphi_dd = n @ R @ (np.cross(om, v1) + v1d + np.cross(om, np.cross(om, rc)) + np.cross(omd, rc))
        # the q-part of xdot is J_v^{-1} v
        np.testing.assert_allclose(xdot[:6], np.linalg.solve(indep.J_v(q), v), rtol=1e-12, atol=1e-12)
        resid = varphi_dd + wall.D * varphi_d + wall.P * varphi
        scale = wall.P * abs(varphi) + wall.D * abs(varphi_d)
        worst = max(worst, abs(resid) / scale)
        assert abs(resid) <= 1e-10 * scale
        # and the core's geometry agrees: varphi'' = a^T v' + adot^T v
        phi_c, phid_c, a, adv = contact_geometry(wall, q, v)
        assert phi_c == pytest.approx(varphi, abs=1e-12)
        assert phid_c == pytest.approx(varphi_d, abs=1e-12)
        assert np.dot(a, xdot[6:]) + adv == pytest.approx(varphi_dd, rel=1e-10, abs=1e-10 * scale)
        # the contact wrench enters M v' along a: M v' - (u - h) = a lambda  (eq. (10))
        xdot_free, lam0 = Plant(veh, Wall(**TILTED, mode="none")).rhs(tuple(q) + tuple(v), tuple(u))
        assert lam0 == 0.0
        np.testing.assert_allclose(veh.M_v() @ (np.asarray(xdot[6:]) - np.asarray(xdot_free[6:])),
                                   np.asarray(a) * lam, rtol=1e-9, atol=1e-9 * abs(lam))
    print(f"\n[plant] {vehname}: max |varphi''+D varphi'+P varphi| / (P|varphi|+D|varphi'|) = {worst:.2e}")


def test_unilateral_mode(rexrov):
    wall_b, wall_u = Wall(), Wall(mode="unilateral")
    pb, pu = Plant(rexrov, wall_b), Plant(rexrov, wall_u)
    q = (2.0, 0.0, 1.0, 0.0, 0.05, 0.0)
    v = (0.0,) * 6
    push, pull = (-500.0, 0, 0, 0, 0, 0), (500.0, 0, 0, 0, 0, 0)
    # on the wall pushing into it: compressive, same as the holonomic (bilateral) constraint
    lam_b = pb.contact_force(q + v, push)
    assert lam_b > 0.0 and pu.contact_force(q + v, push) == lam_b
    # pulling away: bilateral gives tension, unilateral releases
    assert pb.contact_force(q + v, pull) < 0.0 and pu.contact_force(q + v, pull) == 0.0
    # off the wall (free side, varphi > 0): no force
    assert pu.contact_force((2.01,) + q[1:] + v, push) == 0.0


@pytest.mark.parametrize("P, D", [(9e6, 36e3), (4e4, 100.0), (1e4, 200.0), (0.0, 0.0), (0.0, 50.0)])
def test_constraint_error_solution_matches_expm(P, D):
    """Closed form of (17) for all root kinds (real, complex, repeated, free) vs the matrix exponential."""
    e0 = np.array([1e-4, -2e-3])
    A = np.array([[0.0, 1.0], [-P, -D]])
    sol = ConstraintErrorSolution(P, D, *e0)
    for tau in (0.0, 1e-5, 1e-4, 1e-3, 1e-2, 0.1):
        expected = expm(A * tau) @ e0
        got = np.array(sol.at(tau))
        np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-14 * (1 + P * tau))
        assert sol.forcing(tau) == pytest.approx(-D * got[1] - P * got[0], rel=1e-12, abs=1e-30)


# ---------------------------------------------------------------------------------------------
# Plant.step vs scipy Radau on the original (stiff) rhs
# ---------------------------------------------------------------------------------------------

U_THRUST = (120.0, -40.0, 300.0, 15.0, -25.0, 10.0)
Q_ON = (2.0, 0.1, 1.0, 0.05, 0.087, 0.1)


def _state(plant, off: bool):
    rng = np.random.default_rng(1)
    v = rng.normal(size=6) * np.array([0.1, 0.1, 0.1, 0.05, 0.05, 0.05])
    _, _, a, _ = contact_geometry(plant.wall, Q_ON, v)
    a = np.asarray(a)
    v = v - (a @ v) / (a @ a) * a            # varphi_dot = a^T v = 0
    q = list(Q_ON)
    if off:
        q[0] += 1e-4                          # paper wall n = e_x, r_c = 0: varphi = x - 2
        v = v + 1e-3 * a / (a @ a)
    x = tuple(q) + tuple(v)
    return x


@pytest.mark.parametrize("off", [False, True], ids=["on-constraint", "off-constraint"])
@pytest.mark.parametrize("h", [1e-5, 1e-4, 1e-3, 1e-2])
def test_step_matches_radau(rexrov, h, off):
    plant = Plant(rexrov, Wall())
    x0 = _state(plant, off)
    phi, phid = plant.constraint_error(x0)
    if off:
        assert phi == pytest.approx(1e-4, rel=1e-9) and phid == pytest.approx(1e-3, rel=1e-9)
    else:
        assert phi == 0.0 and abs(phid) < 1e-16
    xs = np.array(plant.step(x0, U_THRUST, h))
    sol = solve_ivp(lambda t, y: plant.rhs(tuple(y), U_THRUST)[0], (0.0, h), np.array(x0),
                    method="Radau", rtol=1e-10, atol=1e-14)
    assert sol.success
    xr = sol.y[:, -1]
    eq = np.linalg.norm(xs[:6] - xr[:6]) / np.linalg.norm(xr[:6])
    ev = np.linalg.norm(xs[6:] - xr[6:]) / np.linalg.norm(xr[6:])
    ls, lr = plant.contact_force(tuple(xs), U_THRUST), plant.contact_force(tuple(xr), U_THRUST)
    el = abs(ls - lr) / abs(lr)
    print(f"\n[plant] h={h:g} {'off' if off else 'on'}: rel err q {eq:.1e} v {ev:.1e} lambda {el:.1e} "
          f"(lambda = {lr:.6g} N, Radau nfev {sol.nfev})")
    # the step changed the state noticeably (otherwise the comparison would be empty)
    assert np.linalg.norm(xr[6:] - np.array(x0[6:])) > 1e-6 * np.linalg.norm(x0[6:]) * (h / 1e-5)
    assert eq < 1e-6 and ev < 1e-6 and el < 1e-6
    # stronger: the increments over the step agree as well
    x0a = np.array(x0)
    dq = np.linalg.norm(xs[:6] - xr[:6]) / np.linalg.norm(xr[:6] - x0a[:6])
    dv = np.linalg.norm(xs[6:] - xr[6:]) / np.linalg.norm(xr[6:] - x0a[6:])
    print(f"[plant]   increments: rel err dq {dq:.1e} dv {dv:.1e}")
    assert dq < 1e-6 and dv < 1e-6


def test_step_rejects_bad_h(rexrov):
    plant = Plant(rexrov, Wall())
    for h in (0.0, -1e-3, float("nan")):
        with pytest.raises(ValueError, match="h"):
            plant.step(Q_ON + (0.0,) * 6, U_THRUST, h)
