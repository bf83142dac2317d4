"""Ocean current in relative-velocity form (core/current.py; Fossen 2011 eq. (8.1)).

Independent expectations: a free vehicle ends up moving with the water; held on the wall by a constant
current and no thrust, the contact force equals the damping of the relative velocity (hand formula),
and with friction the tangential drift settles where the drag equals the friction (scipy brentq);
the Gauss-Markov variation has the stationary deviation and correlation of its definition, and its
seed fixes it.
"""

import math
from rng_reference import Xoshiro256ss

import numpy as np
import pytest
from scipy.optimize import brentq

from subcontact.core.contact import Wall, friction_coefficient
from subcontact.core.current import Current, CurrentError, GaussMarkovCurrent
from subcontact.core.kinematics import q_dot_from_v, rotation
from subcontact.core.plant import Plant
from subcontact.core.vehicle import load_vehicle


def neutral(preset="rexrov"):
    veh = load_vehicle(preset)
    return veh.with_flat({"volume": veh.mass / veh.rho})


def test_a_free_vehicle_drifts_with_the_current():
    V = (0.5, -0.3, 0.1)
    plant = Plant(neutral(), Wall(mode="none"), current=Current(velocity=V))
    x = (0.0, 0.0, 5.0, 0.0, 0.0, 0.0) + (0.0,) * 6
    h = 0.01
    for _ in range(int(400 / h)):
        x = plant.step(x, (0.0,) * 6, h)
    p_dot = q_dot_from_v(x[:6], x[6:])[:3]
    np.testing.assert_allclose(p_dot, V, atol=2e-3 * np.linalg.norm(V))
    assert max(abs(c) for c in x[9:12]) < 1e-4          # no rotation left
    # and in still water the same vehicle stays where it is
    still = Plant(neutral(), Wall(mode="none"))
    y = still.step((0.0, 0.0, 5.0, 0.0, 0.0, 0.0) + (0.0,) * 6, (0.0,) * 6, 1.0)
    assert max(abs(c) for c in y[6:]) < 1e-12


def decoupled():
    """Neutral RexROV with a diagonal M_v and the same added mass along x, y, z (no Munk moment: the flow
    past it turns it nowhere) and r_b = r_g."""
    veh = neutral()
    flat = veh.to_flat()
    return veh.with_flat({k: 0.0 for k in flat if (k.startswith("M_A_") and k[4] != k[5])
                          or k in ("I_o_12", "I_o_13", "I_o_23")}
                         | {"r_b.z": 0.0, "M_A_22": flat["M_A_11"], "M_A_33": flat["M_A_11"]})


@pytest.mark.parametrize("mode", ["bilateral", "unilateral"])
def test_current_against_the_wall_no_thrust_steady_state_balances_damping(mode):
    veh = decoupled()
    V = (-0.4, 0.2, 0.0)                   # into the wall (n = +x) and along it
    plant = Plant(veh, Wall(n=(1.0, 0.0, 0.0), d=2.0, mode=mode), current=Current(velocity=V))
    x = (2.0, 0.0, 1.0, 0.0, 0.0, 0.0) + (0.0,) * 6
    h = 0.01
    for _ in range(int(300 / h)):
        x = plant.step(x, (0.0,) * 6, h)
    lam = plant.contact_force(x, (0.0,) * 6)
    lin, quad = -veh.damping_linear[0], -veh.damping_quadratic[0]
    # the water flows past the resting vehicle at 0.4 m/s towards the wall: drag = (l + q |v_r|) v_r
    assert lam == pytest.approx((lin + quad * 0.4) * 0.4, rel=1e-6)
    assert x[7] == pytest.approx(0.2, abs=1e-4)          # moves along the wall with the water
    assert abs(x[0] - 2.0) < 1e-9


def test_current_along_a_wall_with_friction_drifts_where_drag_equals_friction():
    veh = decoupled()
    fr = dict(mu_s=0.3, mu_d=0.2, v_eps=1e-3, v_stribeck=0.0316)
    V = (-0.5, 0.0, 0.6)                  # presses on the wall, flows down along it
    plant = Plant(veh, Wall(n=(1.0, 0.0, 0.0), d=2.0, mode="bilateral", **fr), current=Current(velocity=V))
    x = (2.0, 0.0, 1.0, 0.0, 0.0, 0.0) + (0.0,) * 6
    for _ in range(int(60 / 0.01)):
        x = plant.step(x, (0.0,) * 6, 0.01)
    lx, qx = -veh.damping_linear[0], -veh.damping_quadratic[0]
    lz, qz = -veh.damping_linear[2], -veh.damping_quadratic[2]
    lam = (lx + qx * 0.5) * 0.5

    def balance(w):                        # drag of the relative flow (0.6 - w) = friction at slip w
        vr = 0.6 - w
        mu = friction_coefficient(fr["mu_s"], fr["mu_d"], 1.0 / fr["v_stribeck"] ** 2, w)
        return (lz + qz * vr) * vr - mu * lam * w / math.sqrt(w * w + fr["v_eps"] ** 2)

    w_ss = brentq(balance, 1e-9, 0.6, xtol=1e-14)
    assert plant.contact_force(x, (0.0,) * 6) == pytest.approx(lam, rel=1e-6)
    assert x[8] == pytest.approx(w_ss, rel=1e-5)
    assert 0.05 < w_ss < 0.6                               # friction slows it, does not stop it


def test_gauss_markov_statistics_and_seed():
    c = Current(velocity=(0.3, 0.0, 0.0), tau=2.0, sigma=0.1, seed=42, interval=0.05)
    gm = GaussMarkovCurrent(c)
    T = c.interval
    vals = np.array([gm.value_at(k * T) for k in range(40000)])
    n = vals[:, 0] - 0.3
    assert np.mean(vals, axis=0) == pytest.approx((0.3, 0.0, 0.0), abs=0.01)
    assert np.std(vals, axis=0) == pytest.approx((0.1, 0.1, 0.1), rel=0.05)
    corr = np.corrcoef(n[:-1], n[1:])[0, 1]
    assert corr == pytest.approx(math.exp(-T / 2.0), abs=0.01)
    again = GaussMarkovCurrent(c)
    assert [again.value_at(k * T) for k in range(5)] == [tuple(v) for v in vals[:5]]
    # the state round-trips (FMU get/set state)
    st = gm.state()
    nxt = gm.value_at(40000.5 * T)
    gm2 = GaussMarkovCurrent(c)
    gm2.set_state(st)
    assert gm2.value_at(40000.5 * T) == nxt
    # sigma = 0: constant
    const = GaussMarkovCurrent(Current(velocity=(0.1, 0.2, 0.3)))
    assert const.value_at(0.1) == (0.1, 0.2, 0.3)


def test_zero_current_is_the_still_water_plant_bit_for_bit():
    veh = load_vehicle("rexrov")
    a, b = Plant(veh), Plant(veh, current=Current(velocity=(0.0, 0.0, 0.0), sigma=0.0, tau=5.0, seed=3))
    rng = np.random.default_rng(1)
    for _ in range(20):
        x = (2.0, 0.0, 1.0) + tuple(rng.uniform(-0.3, 0.3, 9))
        x = x[:6] + (x[6] * 0.0,) + x[7:]
        u = tuple(rng.uniform(-500, 500, 6))
        assert a.step(x, u, 1e-3) == b.step(x, u, 1e-3)
        assert a.outputs(x, u) == b.outputs(x, u)


def test_current_parameters_are_validated():
    with pytest.raises(CurrentError, match="tau"):
        Current(tau=0.0)
    with pytest.raises(CurrentError, match="sigma"):
        Current(sigma=-0.1)
    with pytest.raises(CurrentError, match="velocity.e"):
        Current(velocity=(0.0, float("inf"), 0.0))


def test_gauss_markov_starts_from_its_stationary_distribution():
    """The first knot over 4000 seeds has the stationary mean and deviation (before: every seed started at
    the mean, deviation 0), and its lag-one correlation with the next knot is exp(-T / tau)."""
    h, tau, sigma = 0.5, 2.0, 0.1
    first, second = [], []
    for seed in range(4000):
        gm = GaussMarkovCurrent(Current(velocity=(0.3, -0.2, 0.0), tau=tau, sigma=sigma, seed=seed, interval=h))
        first.append(gm.value)
        second.append(gm.value_at(h))
    first, second = np.array(first), np.array(second)
    se = sigma / math.sqrt(len(first))
    assert np.all(np.abs(first.mean(axis=0) - (0.3, -0.2, 0.0)) < 4.0 * se)
    np.testing.assert_allclose(first.std(axis=0), sigma, rtol=0.05)
    np.testing.assert_allclose(second.std(axis=0), sigma, rtol=0.05)
    corr = np.corrcoef(first[:, 0], second[:, 0])[0, 1]
    assert corr == pytest.approx(math.exp(-h / tau), abs=0.03)


def test_a_body_held_in_accelerating_water_feels_displaced_plus_added_mass():
    """Water accelerating uniformly at A_c past a body at rest: the force on it is (m_d + M_A) A_c with the
    Froude-Krylov part m_d A_c at the centre of buoyancy (Morison's inertia term C_M = 1 + C_a), for the full
    RexROV added mass and a pitched, rolled body."""
    veh = load_vehicle("rexrov")
    plant = Plant(veh, Wall(mode="none"), current=Current(velocity=(0.0, 0.0, 0.0), sigma=0.01, seed=1))
    q = (0.0, 0.0, 5.0, 0.2, -0.1, 0.7)
    x = q + (0.0,) * 6
    A = np.array([0.3, -0.2, 0.1])
    still = np.array(plant.rhs(x, (0.0,) * 6, env=plant.environment(None, (0.0, 0.0, 0.0)))[0][6:])
    acc = np.array(plant.rhs(x, (0.0,) * 6, env=plant.environment(None, (0.0, 0.0, 0.0), accel=A))[0][6:])
    F = plant.M @ (acc - still)                    # the water's extra force on the body (body frame)
    Rm = np.array(rotation(*q[3:])).reshape(3, 3)
    a_b = Rm.T @ A
    m_d = veh.rho * veh.volume
    expected = veh.M_A() @ np.concatenate([a_b, np.zeros(3)]) + m_d * np.concatenate([a_b, np.cross(veh.r_b, a_b)])
    np.testing.assert_allclose(F, expected, rtol=1e-9, atol=1e-9 * np.abs(expected).max())
    # along a principal direction of a body without added-mass couplings it is the textbook (m_d + m_a) a
    dec = decoupled()
    p2 = Plant(dec, Wall(mode="none"), current=Current(velocity=(0.0, 0.0, 0.0), sigma=0.01, seed=1))
    x0 = (0.0, 0.0, 5.0, 0.0, 0.0, 0.0) + (0.0,) * 6
    a0 = np.array(p2.rhs(x0, (0.0,) * 6, env=p2.environment(None, (0.0, 0.0, 0.0), accel=(0.5, 0.0, 0.0)))[0][6:])
    s0 = np.array(p2.rhs(x0, (0.0,) * 6, env=p2.environment(None, (0.0, 0.0, 0.0)))[0][6:])
    assert (p2.M @ (a0 - s0))[0] == pytest.approx((dec.rho * dec.volume + dec.M_A()[0, 0]) * 0.5, rel=1e-12)


def test_a_neutral_body_moves_with_a_gauss_markov_current():
    """A neutrally buoyant body with r_b = r_g in water accelerating uniformly moves with the water (its
    inertia m equals the displaced mass m_d: M_RB nu_dot = (m_d + M_A) A - M_A nu_dot). Driven by a
    Gauss-Markov current, linear over each step as the plant FMU feeds it, it has the water's velocity
    at every communication point (before: the current jumped and the body lagged behind by the drag's
    time constant), so the current it sees is continuous."""
    rex = load_vehicle("rexrov")                     # the full added mass, couplings included
    veh = rex.with_flat({"volume": rex.mass / rex.rho, "r_b.x": rex.r_g[0], "r_b.y": rex.r_g[1],
                         "r_b.z": rex.r_g[2]})
    cur = Current(velocity=(0.2, 0.1, 0.0), tau=1.0, sigma=0.2, seed=5, interval=0.037)
    plant = Plant(veh, Wall(mode="none"), current=cur)
    gm = GaussMarkovCurrent(cur)
    V = gm.value
    x = (0.0, 0.0, 5.0, 0.0, 0.0, 0.0) + tuple(V) + (0.0,) * 3     # moving with the water at t = 0
    h, worst = 0.01, 0.0
    for k in range(300):
        V1 = gm.value_at((k + 1) * h)
        env = plant.environment(None, V, accel=[(b - a) / h for a, b in zip(V, V1)])
        x = plant.step(x, (0.0,) * 6, h, env)
        V = V1
        worst = max(worst, float(np.abs(np.array(q_dot_from_v(x[:6], x[6:])[:3]) - V).max()))
    assert worst < 1e-9


# -- the current as the interpolation of Gauss-Markov knots, independent of the communication step ---------

#: the size case of docs/physics.md: sigma 0.1 m/s, tau 60 s, knots every T = 1 s
KNOT_CASE = Current(velocity=(0.3, -0.1, 0.05), tau=60.0, sigma=0.1, seed=11, interval=1.0)
STEPS = (5e-5, 1e-3, 1e-2)


def independent_knots(cur, n):
    """The knots V_0..V_n written out from the definition (stationary V_0, exact AR(1) between knots),
    with the same seeded generator (sc_rng, written out independently in tests/rng_reference.py) and draw
    order (N, E, D per knot)."""
    rng = Xoshiro256ss(cur.seed)
    a = math.exp(-cur.interval / cur.tau)
    knots = [[m + cur.sigma * rng.normal() for m in cur.velocity]]
    for _ in range(n):
        knots.append([m + a * (v - m) + cur.sigma * math.sqrt(1.0 - a * a) * rng.normal()
                      for m, v in zip(cur.velocity, knots[-1])])
    return np.array(knots)


def test_the_current_at_the_same_times_does_not_depend_on_the_step():
    """Walked with the communication steps h = 5e-5, 1e-3, 1e-2 s (as the plant FMU asks for it, at t_k and
    t_k + h), the current at the same absolute times is bit-identical for every h and to a fresh
    instance's, and it is np.interp of the knots written out from the definition (before: one sample per
    step h, so the same seed gave a different path for each h)."""
    t_end = 3.0
    checks = [0.0, 0.25, 0.5, 0.999, 1.0, 1.3, 2.0, 2.75, 3.0]
    seen = {}
    for h in STEPS:
        gm = GaussMarkovCurrent(KNOT_CASE)
        at, pending = {}, list(checks)
        for k in range(round(t_end / h)):
            t = k * h
            gm.value_at(t)
            gm.value_at(t + h)
            while pending and pending[0] <= t + h:
                c = pending.pop(0)
                at[c] = gm.value_at(c)
        seen[h] = at
    assert seen[STEPS[0]] == seen[STEPS[1]] == seen[STEPS[2]]
    fresh = GaussMarkovCurrent(KNOT_CASE)
    assert {c: fresh.value_at(c) for c in checks} == seen[STEPS[0]]
    knots = independent_knots(KNOT_CASE, 4)
    tk = np.arange(len(knots)) * KNOT_CASE.interval
    for c in checks:
        expected = [np.interp(c, tk, knots[:, i]) for i in range(3)]
        np.testing.assert_allclose(seen[STEPS[0]][c], expected, rtol=0, atol=1e-15)
    # not a constant: the variation is there (0.1 m/s deviation)
    assert np.ptp([seen[STEPS[0]][c][0] for c in checks]) > 1e-3


def test_the_knots_have_the_gauss_markov_statistics():
    """Over 400 seeds and 50 knots each (T = 1 s, tau = 5 s): mean, stationary variance and lag-one
    autocorrelation a = exp(-T / tau) of the knots are those of the process (tolerances ~4 standard errors)."""
    cur = dict(velocity=(0.3, -0.2, 0.0), tau=5.0, sigma=0.1, interval=1.0)
    n_seeds, n_knots = 400, 50
    K = np.array([[GaussMarkovCurrent(Current(seed=s, **cur)).value_at(j * 1.0) for j in range(n_knots)]
                  for s in range(n_seeds)])                       # seeds x knots x NED
    dev = K - np.array(cur["velocity"])
    a = math.exp(-1.0 / 5.0)
    n_eff = n_seeds * 3 * n_knots * (1 - a) / (1 + a)             # independent samples of a correlated series
    assert abs(dev.mean()) < 4.0 * 0.1 / math.sqrt(n_eff)
    assert dev.var() == pytest.approx(0.01, rel=4.0 * math.sqrt(2.0 / n_eff))
    lag1 = float((dev[:, 1:, :] * dev[:, :-1, :]).mean() / dev.var())
    assert lag1 == pytest.approx(a, abs=0.02)
    # the first knot of every seed is already stationary
    assert dev[:, 0, :].std() == pytest.approx(0.1, rel=0.05)


def test_the_step_acceleration_is_the_knot_slope_whatever_the_step():
    """A_c = (V(t + h) - V(t)) / h at random communication points of 400 seeds has the RMS of the knot slope,
    sigma sqrt(2 (1 - a)) / T = 18.2 mm/s^2 (T = 1 s, tau = 60 s, sigma = 0.1 m/s), at h = 5e-5, 1e-3 and
    1e-2 s (before: sigma sqrt(1 - exp(-2 h / tau)) / h, 2.58 m/s^2 at 50 us, 0.41 at 1e-2 s)."""
    T, tau, sigma = 1.0, 60.0, 0.1
    expected = sigma * math.sqrt(2.0 * (1.0 - math.exp(-T / tau))) / T
    assert expected == pytest.approx(0.01818, rel=1e-3)
    rng = np.random.default_rng(3)
    for h in STEPS:
        A = []
        for seed in range(400):
            gm = GaussMarkovCurrent(Current(velocity=(0.0, 0.0, 0.0), tau=tau, sigma=sigma, seed=seed, interval=T))
            t = int(rng.integers(0, round(40.0 / h))) * h
            A.extend((b - a) / h for a, b in zip(gm.value_at(t), gm.value_at(t + h)))
        rms = math.sqrt(np.mean(np.square(A)))
        assert rms == pytest.approx(expected, rel=0.08), h


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf])
def test_the_knot_interval_is_validated(bad):
    with pytest.raises(CurrentError, match="'interval'"):
        Current(sigma=0.1, interval=bad)


def test_the_current_before_t_0_is_refused():
    with pytest.raises(CurrentError, match="t >= 0"):
        GaussMarkovCurrent(KNOT_CASE).value_at(-1e-3)
