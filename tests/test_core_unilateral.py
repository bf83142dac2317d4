"""Unilateral contact: free flight, contact onset, a static push balanced by the wall, release.

Independent expectations: Newton's law along the wall normal (at rest on the wall, lambda equals the
thrust pushing into it; after release the vehicle accelerates away at F / (m + m_a,x)), lambda >= 0
always, and lambda == 0 off the wall.
"""

import numpy as np
import pytest

from subcontact.core.contact import Wall
from subcontact.core.plant import Plant
from subcontact.core.vehicle import load_vehicle

H = 1e-3


@pytest.fixture(scope="module")
def run():
    veh = load_vehicle("bluerov2_heavy")
    plant = Plant(veh, Wall(n=(1.0, 0.0, 0.0), d=2.0, mode="unilateral"))
    # level attitude: the restoring forces have no x component; start 5 cm off the wall, moving towards it
    x = (2.05, 0.0, 1.0, 0.0, 0.0, 0.0, -0.1, 0.0, 0.0, 0.0, 0.0, 0.0)
    # keep heave neutral: the net weight W - B acts along body z (down when positive); cancel it
    WB = veh.weight - veh.buoyancy
    rows = []
    for k in range(9000):
        t = k * H
        push = -20.0 if t < 8.0 else 20.0          # N along body x: into the wall, then away from it
        u = (push, 0.0, -WB, 0.0, 0.0, 0.0)
        lam = plant.contact_force(x, u)
        rows.append((t, x[0], x[6], lam, plant.constraint_error(x)[0], x[4]))
        x = plant.step(x, u, H)
    return veh, np.array(rows)


def test_no_force_off_the_wall_and_never_tensile(run):
    _, r = run
    t, xpos, u, lam, phi, theta = r.T
    assert np.all(lam[phi > 0.0] == 0.0)
    assert np.all(lam >= 0.0)
    assert lam[0] == 0.0 and phi[0] == pytest.approx(0.05)


def test_contact_is_reached_and_penetration_stays_small(run):
    _, r = run
    t, xpos, u, lam, phi, theta = r.T
    first = np.argmax(phi <= 0.0)
    assert first > 0, "the vehicle never reached the wall"
    print(f"contact at t = {t[first]:.3f} s, max penetration {(-phi.min()) * 1e3:.4f} mm")
    assert -phi.min() < 1e-3            # the stabilised constraint admits sub-millimetre penetration


def test_static_push_is_balanced_by_the_wall(run):
    """Held on the wall (7 s < t < 8 s), lambda = the thrust pushing into it (20 N). The impact leaves a
    lightly damped pitch oscillation (BlueROV2: M_q = -0.8 N m s) that couples into surge through the
    added mass taken at the centre of buoyancy; 7 s after the impact it is below 1e-3 deg and moves lambda by < 1e-4 N."""
    _, r = run
    t, xpos, u, lam, phi, theta = r.T
    m = (t > 7.0) & (t < 7.99)
    print(f"max |theta| on the wall: {np.degrees(np.abs(theta[m]).max()):.2e} deg, "
          f"max |lambda - 20| = {np.abs(lam[m] - 20.0).max():.2e} N")
    assert np.all(np.abs(u[m]) < 1e-5)
    assert np.degrees(np.abs(theta[m]).max()) < 1e-3
    np.testing.assert_allclose(lam[m], 20.0, atol=1e-4)


def test_release_then_accelerates_away(run):
    veh, r = run
    t, xpos, u, lam, phi, theta = r.T
    m = t > 8.0 + 2 * H
    assert np.all(lam[m] == 0.0)
    i = np.argmax(t > 8.0 + 0.05)
    j = np.argmax(t > 8.0 + 0.1)
    acc = (u[j] - u[i]) / (t[j] - t[i])
    M = veh.M_v()
    # surge, level attitude: (m + m_a,x) u_dot = X - (|X_u| + |X_u|u|| |u|) u, at the mean speed
    um = 0.5 * (u[i] + u[j])
    lin, quad = veh.damping_linear[0], veh.damping_quadratic[0]
    expected = (20.0 + (lin + quad * abs(um)) * um) / M[0, 0]
    print(f"release acceleration {acc:.5f} m/s^2, expected about {expected:.5f}")
    assert acc == pytest.approx(expected, rel=0.01)
    assert xpos[-1] > 2.0 + 1e-3
