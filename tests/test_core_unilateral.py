"""Unilateral contact: free flight, contact onset, a static push balanced by the wall, release.

Independent expectations: Newton's law along the wall normal (at rest on the wall, lambda equals the
thrust pushing into it; after release the vehicle accelerates away at F / (m + m_a,x)), lambda >= 0
always, and lambda == 0 off the wall.
"""

import numpy as np
import pytest

from subcontact.core.contact import Wall, varphi_tolerance
from subcontact.core.kinematics import rotation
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


# ------------------------------------------------------------------------------------------------
# A steady push held on the wall with the contact point off the body origin: varphi is then a sum of
# terms of the wall's scale (|x| ~ 1.6 m, |d| = 2 m) and rounds to a few 1e-16 m either side of zero
# every step. The contact must not release on that rounding (contact.varphi_tolerance); it must release
# at once when the force would be tensile.

def _held_push(r_c, mu, push, n_steps, h=5e-5):
    veh = load_vehicle("rexrov")
    plant = Plant(veh, Wall(n=(1.0, 0.0, 0.0), d=2.0, r_c=r_c, mode="unilateral", mu_s=mu, mu_d=mu))
    theta = np.radians(5.0)
    R = np.array(rotation(0.0, theta, 0.0)).reshape(3, 3)
    x = (2.0 - float((R @ np.array(r_c))[0]), 0.0, 1.0, 0.0, theta, 0.0) + (0.0,) * 6   # varphi = 0
    u = (push, 0.0, 0.0, 0.0, 0.0, 0.0)
    lam, phi = [], []
    for _ in range(n_steps):
        x = plant.step(x, u, h)
        o = plant.outputs(x, u, h=h)
        lam.append(o[1])
        phi.append(o[2])
    return plant, x, np.array(lam), np.array(phi)


@pytest.mark.parametrize("r_c", [(0.0, 0.0, 0.0), (0.4, 0.15, -0.2)])
@pytest.mark.parametrize("mu", [0.0, 0.3])
def test_a_steady_push_is_never_released_on_rounding(r_c, mu):
    """2500 N into the wall, h = 50 us: the contact force stays compressive and continuous at every sample
    (before the tolerance, r_c != 0 released the contact for single samples, lambda 1921 -> 0 -> 5401 N)."""
    plant, x, lam, phi = _held_push(r_c, mu, -2500.0, 600)
    tol = varphi_tolerance(plant.wall, x, 5e-5)
    print(f"r_c {r_c}, mu {mu}: lambda {lam.min():.1f}..{lam.max():.1f} N, max |dlambda| "
          f"{np.abs(np.diff(lam)).max():.3f} N, |varphi| <= {np.abs(phi).max():.2e} m, tolerance {tol:.2e} m")
    assert np.all(lam > 1000.0)
    # the push and the pose change slowly: lambda moves by under 1 N per 50 us sample (10 N asserted)
    assert np.abs(np.diff(lam)).max() < 10.0
    assert np.abs(phi).max() < tol
    # the tolerance is far below anything physical: a picometre at most
    assert tol < 1e-12


def test_rounding_tolerance_bounds_the_computed_varphi():
    """varphi_tolerance(h = None) bounds the rounding of varphi computed at random poses against its exact
    value (fractions), and with h it is that bound over the stabilisation's restoring per step, 1 - exp(s1 h)."""
    from fractions import Fraction
    from subcontact.core.contact import contact_geometry

    wall = Wall(n=(1.0, 0.0, 0.0), d=2.0, r_c=(0.4, 0.15, -0.2), mode="unilateral")
    rng = np.random.default_rng(7)
    worst = 0.0
    for _ in range(300):
        q = (2.0 + rng.uniform(-0.5, 0.5), rng.uniform(-1, 1), rng.uniform(0, 3)) + tuple(rng.uniform(-0.5, 0.5, 3))
        R = rotation(q[3], q[4], q[5])
        phi = contact_geometry(wall, q, (0.0,) * 6, R)[0]
        # exact in rationals from the same rotation entries (the trig values' own rounding is <= 1 ulp each)
        exact = (sum(Fraction(n) * Fraction(p) for n, p in zip(wall.n, q[:3]))
                 + sum(Fraction(wall.n[i]) * Fraction(R[3 * i + j]) * Fraction(wall.r_c[j])
                       for i in range(3) for j in range(3)) - Fraction(wall.d))
        worst = max(worst, abs(float(Fraction(phi) - exact)) / varphi_tolerance(wall, q))
    assert worst < 0.5                     # the bound holds with margin
    s1 = wall.eigenvalues()[0].real
    assert s1 == pytest.approx(-252.0, abs=0.5)
    q = (1.6, 0.0, 1.0, 0.0, 0.1, 0.0)
    assert varphi_tolerance(wall, q, 5e-5) == pytest.approx(varphi_tolerance(wall, q) / (1.0 - np.exp(s1 * 5e-5)))


@pytest.mark.parametrize("mu", [0.0, 0.3])
def test_a_pull_releases_at_once_with_the_contact_point_off_the_origin(mu):
    """The tolerance does not hold a body that leaves: pulled away with 2500 N it is free after one step."""
    _, x, lam, phi = _held_push((0.4, 0.15, -0.2), mu, 2500.0, 40)
    assert np.all(lam == 0.0)
    assert phi[-1] > 1e-6 and np.all(np.diff(phi) > 0.0)
