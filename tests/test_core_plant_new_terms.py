"""The plant stepper with the contact and environment terms against scipy's Radau (the wave-one check of tests/test_core_plant.py
extended): friction at the contact point (sliding and in the regularised sticking band), an ocean current in
relative-velocity form, and the Hunt-Crossley compliant contact, alone and together.

Independent expectation: Radau (rtol 1e-10) on the same right-hand side f(x, u); the stepper (constraint-split
RK4 with its friction/compliant substep control) agrees to 1e-6 in q, v and lambda, and in the increments."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from subcontact.core.contact import Wall, contact_geometry
from subcontact.core.current import Current
from subcontact.core.plant import Plant

U = (-400.0, 120.0, 600.0, 15.0, -60.0, 10.0)
CURRENT = Current(velocity=(0.3, -0.5, 0.1))
FRICTION = dict(mu_s=0.5, mu_d=0.3, v_eps=1e-3, v_stribeck=0.0316)

CASES = {
    "bilateral+friction, sliding": (dict(mode="bilateral", **FRICTION), None, 0.05),
    "bilateral+friction, sticking band": (dict(mode="bilateral", **FRICTION), None, 2e-4),
    "bilateral+current": (dict(mode="bilateral"), CURRENT, 0.05),
    "bilateral+friction+current": (dict(mode="bilateral", **FRICTION), CURRENT, 0.05),
    "compliant+friction+current": (dict(mode="compliant", k=1e6, exponent=1.5, restitution=0.5, **FRICTION),
                                   CURRENT, 0.05),
}


def _state(plant, slip, compliant):
    """On the wall (or 4 mm into the compliant one), pitched, with a slip velocity along the wall."""
    q = (2.0 - (4e-3 if compliant else 0.0), 0.1, 1.0, 0.02, 0.05, -0.03)
    x = q + (0.0, slip, -0.6 * slip, 0.01, -0.02, 0.015)
    _, _, a, _ = contact_geometry(plant.wall, q, x[6:])
    a = np.array(a)
    v = np.array(x[6:])
    v = v - (a @ v) / (a @ a) * a                    # varphi_dot = 0: the contact point moves along the wall
    return tuple(q) + tuple(v)


@pytest.mark.parametrize("h", [1e-4, 1e-3])
@pytest.mark.parametrize("case", list(CASES))
def test_step_with_new_terms_matches_radau(rexrov, case, h):
    wall_kw, current, slip = CASES[case]
    plant = Plant(rexrov, Wall(n=(1.0, 0.0, 0.0), d=2.0, **wall_kw), current=current)
    x0 = _state(plant, slip, wall_kw["mode"] == "compliant")
    lam0 = plant.contact_force(x0, U)
    assert lam0 > 100.0                                      # pressed on the wall: friction acts
    if "mu_s" in wall_kw:                                    # and is large
        assert plant.outputs(x0, U)[4] > 0.1 * lam0
    xs = np.array(plant.step(x0, U, h))
    sol = solve_ivp(lambda t, y: plant.rhs(tuple(y), U)[0], (0.0, h), np.array(x0), method="Radau",
                    rtol=1e-10, atol=1e-14)
    assert sol.success
    xr = sol.y[:, -1]
    x0a = np.array(x0)
    eq = np.linalg.norm(xs[:6] - xr[:6]) / np.linalg.norm(xr[:6])
    ev = np.linalg.norm(xs[6:] - xr[6:]) / np.linalg.norm(xr[6:])
    ls, lr = plant.contact_force(tuple(xs), U), plant.contact_force(tuple(xr), U)
    assert eq < 1e-6 and ev < 1e-6 and abs(ls - lr) < 1e-6 * abs(lr)
    dv = np.linalg.norm(xs[6:] - xr[6:]) / np.linalg.norm(xr[6:] - x0a[6:])
    assert dv < 1e-5
    assert np.linalg.norm(xr[6:] - x0a[6:]) > 1e-7           # the step moved the state
