"""The hull as an ellipsoid (semi-axes a, b, c along NED x, y, z; docs/physics.md, (S7)-(S9)): varphi, the
normal, J_varphi and the curvature term of adot^T v at random states, the conservation of energy on a
frictionless rigid ellipsoid, and the sphere as the case of equal semi-axes.

The independent side: the signed distance from its definition, the foot point x on the ellipsoid
(sum x_i^2 / a_i^2 = 1) whose normal x / a^2 points at the contact point, found with scipy (brentq on the
foot point's equation, and for a few states the minimum distance over the surface's parametrisation by
scipy.optimize); derivatives by central differences of that; the motion integrated by scipy."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq, minimize

from subcontact.core.contact import Wall, WallError, surface_geometry
from subcontact.core.plant import Plant
from subcontact.core.vehicle import with_overrides

R_C = np.array([0.4, -0.2, 0.3])
SEMI = (5.0, 3.0, 8.0)
ELL = dict(surface="hull", center=(-4.0, 0.5, 1.0), radius=1.0, semi_axes=SEMI, r_c=tuple(R_C))


def _point(spec, q, indep):
    return np.asarray(q[:3]) + indep.R(*q[3:6]) @ np.asarray(spec["r_c"])


def varphi_np(spec: dict, q, indep) -> float:
    """The signed distance of the contact point from the ellipsoid: y = p_c - c, the foot point x_i = a_i^2
    y_i / (a_i^2 + t) with t the root of sum a_i^2 y_i^2 / (a_i^2 + t)^2 = 1 nearest 0 (scipy's brentq),
    the distance |y - x| with the sign of t."""
    A = np.asarray(spec["semi_axes"]) ** 2
    y = _point(spec, q, indep) - np.asarray(spec["center"])

    def F(t):
        return float(np.sum(A * y**2 / (A + t) ** 2) - 1.0)
    if F(0.0) > 0.0:
        t = brentq(F, 0.0, np.sqrt(A.max()) * np.linalg.norm(y), xtol=1e-300, rtol=1e-15)
    else:
        t = brentq(F, -A.min() * (1 - 1e-9), 0.0, xtol=1e-300, rtol=1e-15)
    x = A * y / (A + t)
    return math.copysign(float(np.linalg.norm(y - x)), t)


def _states(spec: dict, seed: int, indep, n: int = 40):
    """Random poses with the contact point within 5 cm of the ellipsoid (along its normal), random velocities."""
    rng = np.random.default_rng(seed)
    c, a = np.asarray(spec["center"]), np.asarray(spec["semi_axes"])
    for _ in range(n):
        att = np.concatenate([rng.uniform(-1.0, 1.0, 2), rng.uniform(-3.0, 3.0, 1)])
        R = indep.R(*att)
        d = rng.normal(size=3)
        x = a * d / np.linalg.norm(d)                    # a point of the ellipsoid
        nrm = x / a**2
        pc = c + x + rng.uniform(-0.05, 0.05) * nrm / np.linalg.norm(nrm)
        q = np.concatenate([pc - R @ np.asarray(spec["r_c"]), att])
        yield q, rng.normal(size=6)


def test_varphi_and_normal_against_the_definition(indep):
    wall = Wall(**ELL)
    assert wall.ellipsoid
    A = np.asarray(SEMI) ** 2
    for q, _ in _states(ELL, 1, indep):
        phi, _, a, _, n = surface_geometry(wall, q, (0.0,) * 6)
        assert phi == pytest.approx(varphi_np(ELL, q, indep), abs=1e-13)
        # the foot point p_c - varphi n is on the ellipsoid, and n is its outward unit normal there
        x = _point(ELL, q, indep) - phi * np.asarray(n) - np.asarray(ELL["center"])
        assert np.sum(x**2 / A) == pytest.approx(1.0, abs=1e-14)
        g = x / A
        np.testing.assert_allclose(n, g / np.linalg.norm(g), atol=1e-14)
        assert np.linalg.norm(n) == pytest.approx(1.0, abs=1e-15)
        nb = indep.R(*q[3:6]).T @ np.asarray(n)
        np.testing.assert_allclose(a, np.r_[nb, np.cross(R_C, nb)], atol=1e-15)


def test_varphi_is_the_distance_to_the_surface(indep):
    """|varphi| is the smallest distance from the contact point to the ellipsoid's points (a_1 cos u cos w,
    a_2 sin u cos w, a_3 sin w), minimised by scipy from the radial projection."""
    wall = Wall(**ELL)
    a, c = np.asarray(SEMI), np.asarray(ELL["center"])
    for q, _ in _states(ELL, 4, indep, n=10):
        y = _point(ELL, q, indep) - c
        s = y / a
        u0, w0 = math.atan2(s[1], s[0]), math.asin(np.clip(s[2] / np.linalg.norm(s), -1, 1))

        def dist2(uw, y=y):
            u, w = uw
            return float(np.sum((y - a * np.array([math.cos(u) * math.cos(w), math.sin(u) * math.cos(w),
                                                   math.sin(w)])) ** 2))
        best = minimize(dist2, [u0, w0], method="Nelder-Mead", options={"xatol": 1e-12, "fatol": 1e-30,
                                                                         "maxiter": 20000})
        phi = surface_geometry(wall, q, (0.0,) * 6)[0]
        assert abs(phi) == pytest.approx(math.sqrt(best.fun), abs=1e-9)
        assert (phi > 0) == (np.sum(s**2) > 1.0)


def test_J_varphi_is_the_numerical_gradient(indep):
    """J_varphi = a^T J_v (eq. (8)) against central differences of the scipy varphi in all six q."""
    wall = Wall(**ELL)
    eps = 1e-6
    for q, v in _states(ELL, 2, indep):
        _, phid, a, _, _ = surface_geometry(wall, q, v)
        J = np.asarray(a) @ indep.J_v(q)
        grad = np.array([(varphi_np(ELL, q + eps * e, indep) - varphi_np(ELL, q - eps * e, indep)) / (2 * eps)
                         for e in np.eye(6)])
        np.testing.assert_allclose(J, grad, atol=5e-9)
        q_dot = np.linalg.solve(indep.J_v(q), v)
        assert phid == pytest.approx(grad @ q_dot, abs=2e-8)


def test_curvature_term_is_the_second_derivative_of_varphi(indep):
    """With v held, varphi'' = adot^T v: the kernel's adot_v (S9) against the second central difference of
    the scipy varphi along the motion q(t) that scipy integrates."""
    wall = Wall(**ELL)
    tau = 2e-3
    for q, v in _states(ELL, 3, indep, n=15):
        v = 0.5 * v
        adv = surface_geometry(wall, q, v)[3]
        f = [varphi_np(ELL, indep.flow(q, v, s), indep) for s in (-tau, 0.0, tau)]
        fd = (f[0] - 2.0 * f[1] + f[2]) / tau**2
        assert adv == pytest.approx(fd, rel=1e-4, abs=1e-5)


def test_curvature_term_at_an_axis_end():
    """At the end of the x semi-axis, sliding along z at 1 m/s without rotation: the normal section's
    curvature there is a / c^2, so adot^T v = a v^2 / c^2 (the sphere's v^2 / r when a = c)."""
    a, b, c = SEMI
    wall = Wall(surface="hull", center=(0.0, 0.0, 0.0), semi_axes=SEMI)
    g = surface_geometry(wall, (a, 0.0, 0.0, 0.0, 0.0, 0.0), (0.0, 0.0, 1.0, 0.0, 0.0, 0.0))
    assert g[0] == pytest.approx(0.0, abs=1e-15)
    assert g[3] == pytest.approx(a / c**2, rel=1e-14)
    g = surface_geometry(wall, (a, 0.0, 0.0, 0.0, 0.0, 0.0), (0.0, 1.0, 0.0, 0.0, 0.0, 0.0))
    assert g[3] == pytest.approx(a / b**2, rel=1e-14)


def test_equal_semi_axes_are_the_sphere(indep):
    """Three equal semi-axes: the sphere's own code, bit for bit (the semi-axes 0: the radius, too); nearly
    equal ones (the ellipsoid's code, 1e-13 apart): the sphere's numbers to 1e-12."""
    sph = dict(surface="hull", center=(-4.0, 0.5, 1.0), radius=6.0, r_c=tuple(R_C))
    ref = Wall(**sph)
    same = Wall(**{**sph, "radius": 1.0, "semi_axes": (6.0, 6.0, 6.0)})
    zero = Wall(**{**sph, "semi_axes": (0.0, 6.0, 0.0)})
    near = Wall(**{**sph, "semi_axes": (6.0, 6.0, 6.0 * (1.0 + 1e-13))})
    assert not same.ellipsoid and not zero.ellipsoid and near.ellipsoid
    for q, v in _states({**sph, "semi_axes": (6.0,) * 3}, 5, indep):
        g = surface_geometry(ref, q, v)
        assert surface_geometry(same, q, v) == g and surface_geometry(zero, q, v) == g
        h = surface_geometry(near, q, v)
        assert h[0] == pytest.approx(g[0], abs=1e-12)
        np.testing.assert_allclose(h[2], g[2], atol=1e-12)
        np.testing.assert_allclose(h[4], g[4], atol=1e-12)
        assert h[3] == pytest.approx(g[3], abs=1e-12 * (1 + abs(g[3])))


def _energy(veh, plant, x, indep) -> float:
    """Kinetic (1/2 v^T M_v v) plus the potential of gravity and buoyancy, -W z_g + B z_b (NED, z down)."""
    q, v = np.asarray(x[:6]), np.asarray(x[6:])
    R = indep.R(*q[3:6])
    W, B = veh.mass * veh.g, veh.rho * veh.g * veh.volume
    z_g = q[2] + (R @ np.asarray(veh.r_g))[2]
    z_b = q[2] + (R @ np.asarray(veh.r_b))[2]
    return 0.5 * v @ plant.M @ v - W * z_g + B * z_b


def _ellipsoid_run(veh, wall, h, t_end, indep):
    plant = Plant(veh, wall)
    att = (0.1, 0.2, 0.3)
    R = indep.R(*att)
    a = np.asarray(wall.semi_axes)
    d = np.array([0.6, 0.3, -0.75])
    x_s = a * d / np.linalg.norm(d)                      # a point of the ellipsoid, off its axes
    pc = np.asarray(wall.center) + x_s
    q = np.r_[pc - R @ np.asarray(wall.r_c), att]
    nrm = x_s / a**2
    n_b = R.T @ (nrm / np.linalg.norm(nrm))
    av = np.r_[n_b, np.cross(wall.r_c, n_b)]
    v = np.array([0.4, 0.3, -0.2, 0.05, -0.1, 0.08])
    w = plant.M_inv @ av
    v = v - (av @ v) / (av @ w) * w                      # varphi_dot = 0 at the start
    x = tuple(q) + tuple(v)
    E0 = _energy(veh, plant, x, indep)
    drift, phimax = 0.0, 0.0
    for k in range(round(t_end / h)):
        x = plant.step(x, (0.0,) * 6, h)
        if k % 10 == 9:
            drift = max(drift, abs(_energy(veh, plant, x, indep) - E0))
            phimax = max(phimax, abs(plant.constraint_error(x)[0]))
    return E0, drift, phimax, x, pc


def test_energy_is_conserved_on_a_frictionless_ellipsoid(rexrov, indep):
    """Bilateral rigid ellipsoid, no friction, no damping, no thrust: the contact force does no work, so kinetic
    plus potential energy is conserved up to RK4's error (fourth order in h). Measured: 8.9e-11 J at h = 4 ms,
    1.3e-11 J at 2 ms (near the rounding floor of |E| = 4906 J, 1.1e-11 J at 1 ms)."""
    veh = with_overrides(rexrov, damping_linear=(0.0,) * 6, damping_quadratic=(0.0,) * 6)
    wall = Wall(surface="hull", center=(2.5, 0.0, 1.5), semi_axes=(1.2, 2.0, 0.8), r_c=(0.3, 0.1, -0.2))
    E0, d1, phi1, x1, pc = _ellipsoid_run(veh, wall, 4e-3, 1.0, indep)
    _, d2, phi2, _, _ = _ellipsoid_run(veh, wall, 2e-3, 1.0, indep)
    R = indep.R(*x1[3:6])
    assert np.linalg.norm(np.asarray(x1[:3]) + R @ np.asarray(wall.r_c) - pc) > 0.05   # it slid over the hull
    assert d1 / abs(E0) < 1e-12
    assert d2 < d1 / 8.0 or d2 / abs(E0) < 1e-14
    assert phi1 < 1e-10 and phi2 < 1e-10


def test_ellipsoid_validation(rexrov):
    with pytest.raises(WallError, match=r"'semi_axes\[1\]' must be a finite number >= 0"):
        Wall(surface="hull", semi_axes=(1.0, -2.0, 1.0))
    with pytest.raises(WallError, match=r"'semi_axes\[2\]'"):
        Wall(surface="hull", semi_axes=(1.0, 2.0, math.inf))
    from subcontact.core._plant_c import check_config
    v = rexrov       # the plant FMU's own check (sc_plant_init), naming the FMU parameter
    cfg = dict(mass=v.mass, volume=v.volume, rho=v.rho, g=v.g, r_g=v.r_g, r_b=v.r_b,
               inertia=[c for row in v.inertia for c in row], added_mass=[c for row in v.added_mass for c in row],
               damping_linear=v.damping_linear, damping_quadratic=v.damping_quadratic, surface=2,
               surf_c=(0.0, 0.0, 0.0), surf_radius=1.0)
    assert check_config(**cfg, surf_semi=(1.0, 2.0, 0.0)) is None
    msg = check_config(**cfg, surf_semi=(1.0, math.nan, 1.0))
    assert msg is not None and "'wall.semi.y' must be a finite number >= 0" in msg, msg
    msg = check_config(**cfg, surf_semi=(1.0, 1.0, -3.0))
    assert msg is not None and "'wall.semi.z'" in msg and "-3" in msg, msg


def test_scenario_semi_axes(tmp_path):
    """[wall] semi_axes: read for a hull, refused for another surface and when negative (naming the key); the
    bilateral hull needs the vehicle on the ellipsoid at t0."""
    from subcontact.scenario import ScenarioError, load_scenario
    root = __import__("pathlib").Path(__file__).resolve().parent.parent
    scen = load_scenario(root / "scenarios" / "hull_slide_ellipsoid.toml")
    assert scen.wall.ellipsoid and scen.wall.hull_semi_axes == (5.0, 8.0, 3.0)
    base = (root / "scenarios" / "hull_slide_ellipsoid.toml").read_text()
    for old, new, pattern in [
            ('surface = "hull"', 'surface = "pipe"', r"wall\.semi_axes: only a hull"),
            ("semi_axes = [5.0, 8.0, 3.0]", "semi_axes = [5.0, -8.0, 3.0]", r"semi_axes\[1\]"),
            ("semi_axes = [5.0, 8.0, 3.0]", "semi_axes = [5.5, 8.0, 3.0]", r"needs the vehicle on it")]:
        p = tmp_path / "s.toml"
        p.write_text(base.replace(old, new))
        with pytest.raises(ScenarioError, match=pattern):
            load_scenario(p)


def test_compliant_ellipsoid_force_is_hunt_crossley_of_the_distance(rexrov):
    """mode compliant on the ellipsoid: at rest, lambda = k delta^n with delta = -varphi the penetration; at
    the end of the x semi-axis, within the radius of curvature there, the nearest surface point is the axis
    end, so varphi = -delta exactly (to the position's rounding) and the normal is (1, 0, 0)."""
    wall = Wall(surface="hull", center=(-3.0, 0.5, 1.0), semi_axes=SEMI, mode="compliant", k=2e6, exponent=1.5)
    plant = Plant(rexrov, wall)
    for delta in (1e-4, 1e-3, 4e-3):
        x = (-3.0 + SEMI[0] - delta, 0.5, 1.0) + (0.0,) * 9
        phi = plant.constraint_error(x)[0]
        assert phi == pytest.approx(-delta, rel=1e-11)
        assert plant.contact_force(x, (0.0,) * 6) == pytest.approx(2e6 * (-phi)**1.5, rel=1e-13)
        np.testing.assert_allclose(plant.contact_normal(x), (1.0, 0.0, 0.0), atol=1e-15)


def test_unilateral_ellipsoid_holds_a_push_and_releases_a_pull(rexrov, indep):
    """A body pressed onto the ellipsoid off its axes (r_c != 0, tilted) with 2500 N along the normal stays on
    it with a steady compressive force (the ellipsoid's unilateral tolerance absorbs varphi's rounding and the
    Newton solve's), and a pull of 2500 N releases it at the first step."""
    from subcontact.core.vehicle import skew
    wall = Wall(surface="hull", center=(2.0, 0.0, 1.5), semi_axes=(1.2, 2.0, 0.8), r_c=(0.4, 0.15, -0.2),
                mode="unilateral")
    plant = Plant(rexrov, wall)
    att = (0.1, -0.15, 0.2)
    R = indep.R(*att)
    a = np.asarray(wall.semi_axes)
    d = np.array([0.5, -0.4, -0.75])
    pc = np.asarray(wall.center) + a * d / np.linalg.norm(d)
    x = tuple(pc - R @ np.asarray(wall.r_c)) + att + (0.0,) * 6
    n_b = R.T @ np.array(plant.contact_normal(x))
    h = 5e-5

    def push(F):
        f = -F * n_b
        return tuple(np.r_[f, skew(wall.r_c) @ f])
    lam = []
    xs = x
    for k in range(600):
        u = push(2500.0)
        lam.append(plant.contact_force(xs, u, h=None if k == 0 else h))
        xs = plant.step(xs, u, h)
        assert plant.is_active(xs, u, h=h), k
    lam = np.array(lam)
    assert lam.min() > 0.0 and np.abs(np.diff(lam)).max() < 5.0
    assert abs(plant.constraint_error(xs)[0]) < 1e-12
    pull = push(-2500.0)
    x1 = plant.step(xs, pull, h)
    assert not plant.is_active(xs, pull, h=h)
    assert plant.constraint_error(x1)[0] > 0.0
