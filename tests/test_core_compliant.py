"""Compliant (Hunt-Crossley) normal contact, wall.mode = "compliant" (core/contact.py (HC)).

Independent expectations: the coefficient of restitution measured from a free impact (rebound speed /
impact speed of the contact point) equals the parameter; pushed onto the wall by a thrust, the restitution
obtained is scipy's for the one-degree-of-freedom impact at the true impact speed, whatever the step; the normal force is never tensile; as the
stiffness grows, the compliant contact approaches the stabilised rigid constraint (unilateral mode).
"""

import numpy as np
import pytest

from subcontact.core.contact import Wall
from subcontact.core.plant import Plant
from subcontact.core.vehicle import load_vehicle


def free_rexrov():
    """RexROV (full added-mass couplings), neutrally buoyant, without damping: a free impact."""
    veh = load_vehicle("rexrov")
    flat = veh.to_flat()
    return veh.with_flat({k: 0.0 for k in flat if k.startswith("D_")} | {"volume": veh.mass / veh.rho})


def _impact(e, k, n, v0, h=2e-4):
    plant = Plant(free_rexrov(), Wall(n=(1.0, 0.0, 0.0), d=2.0, mode="compliant", k=k, exponent=n, restitution=e))
    x = (2.02, 0.0, 1.0, 0.0, 0.0, 0.0, -v0, 0.0, 0.0, 0.0, 0.0, 0.0)
    env = plant.environment(x)
    lams, phids = [], []
    touched = False
    for _ in range(200000):
        phi, phid = plant.constraint_error(x)
        lams.append(plant.contact_force(x, (0.0,) * 6, env))
        phids.append(phid)
        touched = touched or phi < 0.0
        if touched and phi > 1e-3:
            break
        x, env = plant.step_env(x, (0.0,) * 6, h, env)
    return np.array(lams), np.array(phids), touched


@pytest.mark.parametrize("e,k,n", [(0.5, 1e6, 1.5), (0.2, 1e7, 1.0), (0.8, 1e5, 1.5)])
def test_free_impact_restitution_matches_the_parameter(e, k, n):
    v0 = 0.2
    lam, phid, touched = _impact(e, k, n, v0)
    assert touched
    e_measured = phid[-1] / v0                    # rebound speed of the contact point / impact speed
    assert e_measured == pytest.approx(e, rel=0.02)
    assert np.all(lam >= 0.0)                     # never pulls
    assert lam.max() > 100.0


def test_rigid_limit_approaches_the_stabilised_constraint():
    """A static push with a heave command: z(t) and lambda(t) of the compliant contact approach the
    unilateral rigid constraint's as k grows (n = 1)."""
    veh = load_vehicle("rexrov")
    u = (-500.0, 0.0, 300.0, 0.0, 0.0, 0.0)
    x0 = (2.0, 0.0, 1.0, 0.0, 0.0, 0.0) + (0.0,) * 6
    h, n_steps = 1e-3, 1000

    def run(wall):
        plant = Plant(veh, wall)
        x, env, rows = x0, plant.environment(x0), []
        for _ in range(n_steps):
            x, env = plant.step_env(x, u, h, env)
            rows.append((x[2], x[4], plant.contact_force(x, u, env)))
        return np.array(rows)

    rigid = run(Wall(mode="unilateral"))
    errs = []
    for k in (1e6, 1e7, 1e8):
        r = run(Wall(mode="compliant", k=k, exponent=1.0, restitution=0.5))
        errs.append((np.max(np.abs(r[:, 0] - rigid[:, 0])), np.max(np.abs(r[500:, 2] - rigid[500:, 2]))))
    dz, dlam = zip(*errs)
    assert dz[0] > dz[1] > dz[2] and dlam[0] > dlam[1] > dlam[2]
    assert dz[2] < 1e-4 and dlam[2] < 0.01 * np.max(np.abs(rigid[500:, 2]))
    assert np.max(np.abs(rigid[500:, 2])) > 100.0


def test_restitution_under_thrust_does_not_depend_on_the_step():
    """A thrust of 100 N drives a decoupled, undamped RexROV onto the wall: it accelerates between the last
    communication point off the wall and the impact. chi must come from the speed at the contact instant,
    so the restitution obtained is the one-degree-of-freedom impact's (scipy, events) at every h (before, v_0
    was the speed at the last communication point: e depended on h)."""
    from scipy.integrate import solve_ivp

    veh = free_rexrov()
    flat = veh.to_flat()
    veh = veh.with_flat({k: 0.0 for k in flat if (k.startswith("M_A_") and k[4] != k[5])
                         or k in ("I_o_12", "I_o_13", "I_o_23")} | {"r_b.z": veh.r_g[2], "r_b.x": veh.r_g[0],
                                                                     "r_b.y": veh.r_g[1]})
    e, k, n, F = 0.5, 1e6, 1.5, 100.0
    m = veh.M_v()[0, 0]
    wall = Wall(n=(1.0, 0.0, 0.0), d=2.0, mode="compliant", k=k, exponent=n, restitution=e)
    plant = Plant(veh, wall)
    gap, v_start = 0.05, 0.0
    v_imp = np.sqrt(v_start ** 2 + 2.0 * F / m * gap)         # free flight under the constant thrust
    chi = plant.alpha / v_imp

    def rhs(t, y):                                               # penetration delta, its rate
        d, dd = y
        lam = max(0.0, k * max(d, 0.0) ** n * (1.0 + chi * dd))
        return [dd, (F - lam) / m]

    out = lambda t, y: y[0]
    out.terminal, out.direction = True, -1
    sol = solve_ivp(rhs, (0.0, 1.0), [0.0, v_imp], events=out, rtol=1e-11, atol=1e-14, max_step=1e-4)
    e_ref = -sol.y_events[0][0][1] / v_imp
    u = (-F, 0.0, 0.0, 0.0, 0.0, 0.0)
    got = {}
    for h in (1e-4, 1e-3, 5e-3, 2e-2):
        x = (2.0 + gap, 0.0, 1.0, 0.0, 0.0, 0.0, -v_start, 0.0, 0.0, 0.0, 0.0, 0.0)
        env = plant.environment(x)
        touched = False
        for _ in range(100000):
            x, env = plant.step_env(x, u, h, env)
            phi, phid = plant.constraint_error(x)
            touched = touched or phi < 0.0
            if touched and phi > 0.0:
                break
        # back from the first sample off the wall to the exit instant: free flight, decelerated by F / m
        got[h] = np.sqrt(phid ** 2 + 2.0 * F / m * phi) / v_imp
    print(f"e parameter {e}, e under thrust: scipy {e_ref:.6f}, plant " + ", ".join(f"h={h:g}: {v:.6f}"
                                                                                    for h, v in got.items()))
    assert 0.05 < e_ref < e - 0.05                                 # the thrust changes it: a real test
    for h, v in got.items():
        assert v == pytest.approx(e_ref, rel=1e-4), h
