"""Friction at the contact point (core/contact.py (F1), (F2); docs/physics.md).

Independent expectations: the direction and size of the force from the slip velocity (geometry by
numpy), Coulomb's sticking bound (a push below mu_s lambda creeps at no more than the regularised
creep speed v_eps F / sqrt((mu_s lambda)^2 - F^2)), the sliding motion of a decoupled vehicle against a
one-degree-of-freedom ODE integrated by scipy, and the energy balance (kinetic energy lost = friction
work + thrust work, by Simpson's rule), in the bilateral, unilateral and compliant modes.
"""

import math

import numpy as np
import pytest
from scipy.integrate import simpson, solve_ivp

from subcontact.core.contact import Wall, friction_coefficient, friction_unit_cs
from subcontact.core.kinematics import rotation_matrix
from subcontact.core.plant import Plant
from subcontact.core.vehicle import load_vehicle

FRICTION = dict(mu_s=0.6, mu_d=0.4, v_eps=1e-3, v_stribeck=0.0316)


def decoupled_rexrov(damping=True):
    """RexROV with a diagonal M_v (no added-mass or product-of-inertia couplings), neutrally buoyant with
    r_b = r_g: its motions along body x, y, z are independent (a 1-DOF hand computation holds)."""
    veh = load_vehicle("rexrov")
    flat = veh.to_flat()
    over = {k: 0.0 for k in flat if (k.startswith("M_A_") and k[4] != k[5]) or k in ("I_o_12", "I_o_13", "I_o_23")}
    over.update({"r_b.z": 0.0, "volume": flat["mass"] / flat["rho"]})
    if not damping:
        over.update({k: 0.0 for k in flat if k.startswith("D_")})
    return veh.with_flat(over)


def test_friction_opposes_the_slip_and_its_moment_acts_through_r_c():
    veh = load_vehicle("rexrov")
    r_c = (0.4, -0.2, 0.3)
    wall = Wall(n=(1.0, 0.0, 0.0), d=2.0, r_c=r_c, mode="bilateral", **FRICTION)
    plant = Plant(veh, wall)
    att = (0.1, -0.05, 0.3)
    R = rotation_matrix(*att)
    pos = np.array([2.0, 0.3, 1.0]) - R @ np.array(r_c)          # contact point on the wall
    v = np.array([0.02, 0.15, -0.1, 0.05, -0.1, 0.2])
    x = tuple(pos) + att + tuple(v)
    u = (-800.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    q_dot, lam, varphi, F_c, F_t, slip = plant.outputs(x, u)
    assert abs(varphi) < 1e-12 and lam > 100.0
    # independent: contact-point velocity in NED, its tangential part, Coulomb with (F2)
    vc = R @ (v[:3] + np.cross(v[3:], r_c))
    n = np.array([1.0, 0.0, 0.0])
    vt = vc - (vc @ n) * n
    s = np.linalg.norm(vt)
    mu = FRICTION["mu_d"] + (FRICTION["mu_s"] - FRICTION["mu_d"]) / (1.0 + (s / FRICTION["v_stribeck"]) ** 2)
    f_exp = -mu * lam * vt / math.sqrt(s * s + FRICTION["v_eps"] ** 2)
    force = np.array(F_c[:3])
    assert slip == pytest.approx(s, rel=1e-12)
    np.testing.assert_allclose(force - n * lam, f_exp, rtol=1e-12, atol=1e-9)
    assert (force - n * lam) @ vt < 0.0                             # opposes the slip
    assert F_t == pytest.approx(np.linalg.norm(f_exp), rel=1e-12)
    np.testing.assert_allclose(F_c[3:], np.cross(R @ np.array(r_c), force), rtol=1e-12, atol=1e-9)
    # the Stribeck form: mu_s at rest, -> mu_d when sliding fast
    assert friction_coefficient(0.6, 0.4, 1000.0, 0.0) == 0.6
    assert friction_coefficient(0.6, 0.4, 1000.0, 1.0) == pytest.approx(0.4 + 0.2 / 1001.0)


def _push(plant, x, u, h, T):
    rows = []
    for k in range(int(round(T / h))):
        _, lam, _, _, F_t, slip = plant.outputs(x, u)
        rows.append((k * h, x[2], x[8], lam, F_t, slip))
        x = plant.step(x, u, h)
    return np.array(rows), x


@pytest.mark.parametrize("mode", ["bilateral", "unilateral"])
def test_a_push_below_mu_s_lambda_creeps_no_faster_than_the_regularisation_allows(mode):
    veh = load_vehicle("rexrov").with_flat({"volume": 1862.87 / 1028.0})   # neutral: the push is the only load
    wall = Wall(n=(1.0, 0.0, 0.0), d=2.0, mode=mode, **FRICTION)
    plant = Plant(veh, wall)
    x = (2.0, 0.0, 1.0, 0.0, 0.0, 0.0) + (0.0,) * 6
    F = 300.0                                           # along the wall (body z = down), half of mu_s lambda
    r, x = _push(plant, x, (-1000.0, 0.0, F, 0.0, 0.0, 0.0), 1e-3, 5.0)
    t, z, w, lam, F_t, slip = r.T
    late = t > 1.0
    assert np.all(lam > 900.0)
    creep = FRICTION["v_eps"] * F / np.sqrt((FRICTION["mu_s"] * lam) ** 2 - F ** 2)
    assert np.all(slip[late] <= 1.05 * creep[late])       # 1.05: the pitch coupling adds a little
    assert slip[late].max() > 0.3 * creep[late].max()     # and it does creep (the regularisation is real)
    assert z[-1] - z[0] < 1.05 * creep.max() * 5.0
    # without friction the same push slides it 0.5 F/M t^2 ~ 0.6 m away
    free = Plant(veh, Wall(n=(1.0, 0.0, 0.0), d=2.0, mode=mode))
    rf, _ = _push(free, (2.0, 0.0, 1.0, 0.0, 0.0, 0.0) + (0.0,) * 6, (-1000.0, 0.0, F, 0.0, 0.0, 0.0), 1e-2, 5.0)
    assert rf[-1, 1] - 1.0 > 100 * (z[-1] - z[0])


@pytest.mark.parametrize("mode", ["bilateral", "unilateral"])
def test_sliding_matches_the_one_degree_of_freedom_equation(mode):
    """Above mu_s lambda the vehicle slides; with a decoupled vehicle its heave obeys
    M_zz w' = Z - mu(w) lambda w / sqrt(w^2 + v_eps^2) - (l + q |w|) w, lambda = -X (scipy, rtol 1e-10)."""
    veh = decoupled_rexrov()
    plant = Plant(veh, Wall(n=(1.0, 0.0, 0.0), d=2.0, mode=mode, **FRICTION))
    X, Z = -1000.0, 900.0
    x = (2.0, 0.0, 1.0, 0.0, 0.0, 0.0) + (0.0,) * 6
    r, _ = _push(plant, x, (X, 0.0, Z, 0.0, 0.0, 0.0), 1e-3, 3.0)
    t, z, w, lam = r[:, 0], r[:, 1], r[:, 2], r[:, 3]
    np.testing.assert_allclose(lam, -X, rtol=1e-9)
    Mzz = veh.M_v()[2, 2]
    lin, quad = -veh.damping_linear[2], -veh.damping_quadratic[2]
    fr = FRICTION

    def f(_, y):
        mu = fr["mu_d"] + (fr["mu_s"] - fr["mu_d"]) / (1.0 + (y[1] / fr["v_stribeck"]) ** 2)
        return [y[1], (Z - mu * -X * y[1] / math.sqrt(y[1] ** 2 + fr["v_eps"] ** 2) - (lin + quad * abs(y[1])) * y[1]) / Mzz]

    ref = solve_ivp(f, (0.0, t[-1]), [1.0, 0.0], t_eval=t, rtol=1e-10, atol=1e-13, method="LSODA")
    np.testing.assert_allclose(w, ref.y[1], atol=2e-6 * abs(ref.y[1]).max())
    np.testing.assert_allclose(z, ref.y[0], atol=2e-6)
    assert w[-1] > 0.05                                  # it really slides
    # the slip acceleration at the start of sliding, by hand: (Z - mu_s lambda tanh-like) / M_zz at w = 0
    xd, _ = plant.rhs((2.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0), (X, 0.0, Z, 0.0, 0.0, 0.0))
    mu = friction_coefficient(fr["mu_s"], fr["mu_d"], 1.0 / fr["v_stribeck"] ** 2, 0.1)
    hand = (Z + mu * X * 0.1 / math.sqrt(0.01 + fr["v_eps"] ** 2) - (lin + quad * 0.1) * 0.1) / Mzz
    assert xd[8] == pytest.approx(hand, rel=1e-12)


def _kinetic(M, x):
    v = np.array(x[6:12])
    return 0.5 * v @ M @ v


@pytest.mark.parametrize("mode,rel", [("bilateral", 1e-6), ("unilateral", 1e-2), ("compliant", 1e-6)])
def test_energy_lost_equals_the_friction_work(mode, rel):
    """No damping, neutral buoyancy, r_b = r_g: d/dt (v^T M_v v / 2) = u^T v + lambda varphi_dot + |lambda| beta^T v.

    Unilateral: the contact switches at communication points (first order in time, docs/physics.md), and
    the vehicle, rolling on its contact point, lifts off and touches again: the powers jump between
    samples and Simpson's rule is only good to ~1e-3 there (measured: 5e-3 at h = 1e-4 s, 5e-4 at 5e-5 s)."""
    veh = decoupled_rexrov(damping=False)
    # the full RexROV added mass (couplings included): the balance must hold for any M_v
    flat = load_vehicle("rexrov").to_flat()
    veh = veh.with_flat({k: v for k, v in flat.items() if k.startswith("M_A_")})
    r_c = (0.2, 0.1, -0.3)
    wall = Wall(n=(1.0, 0.0, 0.0), d=2.0, r_c=r_c, mode=mode, k=1e7, exponent=1.5, restitution=0.9, **FRICTION)
    plant = Plant(veh, wall)
    h = 1e-4
    x = (2.0 - r_c[0], 0.0, 1.0 - r_c[2], 0.0, 0.0, 0.0, -0.01, 0.15, 0.3, 0.05, 0.0, -0.1)
    u = (-1500.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    env = plant.environment(x)
    P_u, P_c, P_f, E = [], [], [], []
    n = int(round(0.4 / h))
    for k in range(n + 1):
        _, lam, varphi, F_c, F_t, slip = plant.outputs(x, u, env)
        R = rotation_matrix(x[3], x[4], x[5])
        v = np.array(x[6:12])
        nb = R.T @ np.array(wall.n)
        phid = nb @ (v[:3] + np.cross(v[3:], r_c))
        beta = np.array(friction_unit_cs((wall.mu_s, wall.mu_d, wall.v_eps, 1 / wall.v_stribeck ** 2), r_c,
                                         *nb, phid, tuple(v))[:6])
        P_u.append(np.dot(u, v))
        P_c.append(lam * phid)
        P_f.append(abs(lam) * beta @ v)
        E.append(_kinetic(plant.M, x))
        if k < n:
            x, env = plant.step_env(x, u, h, env)
    t = h * np.arange(n + 1)
    W_f = simpson(P_f, x=t)
    W = simpson(P_u, x=t) + simpson(P_c, x=t) + W_f
    assert W_f < -30.0                                  # friction dissipates a real amount of energy
    assert E[-1] - E[0] == pytest.approx(W, rel=rel)
    assert all(p <= 0.0 for p in P_f)


def test_zero_friction_is_the_frictionless_plant_bit_for_bit():
    veh = load_vehicle("rexrov")
    a = Plant(veh, Wall(r_c=(0.1, 0.0, 0.2)))
    b = Plant(veh, Wall(r_c=(0.1, 0.0, 0.2), mu_s=0.0, mu_d=0.0, v_eps=0.1, v_stribeck=0.5))
    rng = np.random.default_rng(4)
    for _ in range(20):
        x = (1.9 + rng.uniform(-1e-4, 1e-4), 0.0, 1.0) + tuple(rng.uniform(-0.3, 0.3, 9))
        u = tuple(rng.uniform(-500, 500, 6))
        assert a.step(x, u, 1e-3) == b.step(x, u, 1e-3)
        assert a.outputs(x, u) == b.outputs(x, u)


def test_friction_parameters_are_validated():
    from subcontact.core.contact import WallError
    with pytest.raises(WallError, match="mu_s"):
        Wall(mu_s=0.2, mu_d=0.3)
    with pytest.raises(WallError, match="v_eps"):
        Wall(mu_s=0.2, v_eps=0.0)
    with pytest.raises(WallError, match="mu_d"):
        Wall(mu_s=0.2, mu_d=float("nan"))
