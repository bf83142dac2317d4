"""Curved contact surfaces (pipe, hull): varphi, its Jacobian, the curvature term of adot^T v, the
conservation of energy on a frictionless rigid pipe, and the flat wall as the limit of a large radius
(docs/physics.md, "Curved contact surfaces", (S1)-(S6)).

The independent side: varphi written with numpy from the surface's definition (distance of the contact
point from the axis or centre, minus the radius) and differentiated numerically; the motion integrated by
scipy; the potential energy of gravity and buoyancy written out."""

from __future__ import annotations

import math

import numpy as np
import pytest

from subcontact.core.contact import Wall, WallError, surface_geometry
from subcontact.core.control import SlidingPD, SlidingPDGains
from subcontact.core.plant import Plant
from subcontact.core.reference import Profile, Reference
from subcontact.core.vehicle import with_overrides

R_C = np.array([0.4, -0.2, 0.3])
PIPE = dict(surface="pipe", center=(0.3, -0.5, 1.2), axis=(0.3, 1.0, 0.2), radius=0.8, r_c=tuple(R_C))
HULL = dict(surface="hull", center=(-4.0, 0.5, 1.0), radius=6.0, r_c=tuple(R_C))


def varphi_np(spec: dict, q, indep) -> float:
    """The signed distance of the contact point p + R r_c from the surface, from the definition."""
    p = np.asarray(q[:3]) + indep.R(*q[3:6]) @ np.asarray(spec["r_c"])
    w = p - np.asarray(spec["center"])
    if spec["surface"] == "pipe":
        e = np.asarray(spec["axis"]) / np.linalg.norm(spec["axis"])
        w = w - (w @ e) * e
    return float(np.linalg.norm(w) - spec["radius"])


def _states(spec: dict, seed: int, indep, n: int = 40):
    """Random poses with the contact point within 5 cm of the surface, and random velocities."""
    rng = np.random.default_rng(seed)
    c = np.asarray(spec["center"])
    for _ in range(n):
        att = np.concatenate([rng.uniform(-1.0, 1.0, 2), rng.uniform(-3.0, 3.0, 1)])
        R = indep.R(*att)
        d = rng.normal(size=3)
        if spec["surface"] == "pipe":
            e = np.asarray(spec["axis"]) / np.linalg.norm(spec["axis"])
            d = d - (d @ e) * e
        d /= np.linalg.norm(d)
        pc = c + (spec["radius"] + rng.uniform(-0.05, 0.05)) * d + rng.uniform(-2, 2) * (
            e if spec["surface"] == "pipe" else 0.0)
        q = np.concatenate([pc - R @ np.asarray(spec["r_c"]), att])
        yield q, rng.normal(size=6)


@pytest.mark.parametrize("spec", [PIPE, HULL], ids=["pipe", "hull"])
def test_varphi_and_normal_against_the_definition(spec, indep):
    wall = Wall(**spec)
    for q, _ in _states(spec, 1, indep):
        phi, _, a, _, n = surface_geometry(wall, q, (0.0,) * 6)
        assert phi == pytest.approx(varphi_np(spec, q, indep), abs=1e-13)
        # n: the normalised gradient of varphi with respect to the contact point's position (NED)
        eps = 1e-6
        grad = np.array([(varphi_np(spec, q + eps * np.r_[e, 0, 0, 0], indep)
                          - varphi_np(spec, q - eps * np.r_[e, 0, 0, 0], indep)) / (2 * eps) for e in np.eye(3)])
        np.testing.assert_allclose(n, grad, atol=1e-9)
        assert np.linalg.norm(n) == pytest.approx(1.0, abs=1e-15)
        # a = (n_b, r_c x n_b)
        nb = indep.R(*q[3:6]).T @ np.asarray(n)
        np.testing.assert_allclose(a, np.r_[nb, np.cross(R_C, nb)], atol=1e-15)


@pytest.mark.parametrize("spec", [PIPE, HULL], ids=["pipe", "hull"])
def test_J_varphi_is_the_numerical_gradient(spec, indep):
    """J_varphi = a^T J_v (eq. (8)) against central differences of the numpy varphi in all six q."""
    wall = Wall(**spec)
    eps = 1e-6
    for q, v in _states(spec, 2, indep):
        _, phid, a, _, _ = surface_geometry(wall, q, v)
        J = np.asarray(a) @ indep.J_v(q)
        grad = np.array([(varphi_np(spec, q + eps * e, indep) - varphi_np(spec, q - eps * e, indep)) / (2 * eps)
                         for e in np.eye(6)])
        np.testing.assert_allclose(J, grad, atol=2e-9)
        # varphi_dot = J_varphi q_dot = a^T v
        q_dot = np.linalg.solve(indep.J_v(q), v)
        assert phid == pytest.approx(grad @ q_dot, abs=1e-8)


@pytest.mark.parametrize("spec", [PIPE, HULL], ids=["pipe", "hull"])
def test_curvature_term_is_the_second_derivative_of_varphi(spec, indep):
    """With v held (v_dot = 0), varphi'' = a^T v_dot + adot^T v = adot^T v: the kernel's adot_v against the
    second central difference of the numpy varphi along the motion q(t) that scipy integrates."""
    wall = Wall(**spec)
    tau = 2e-3
    worst = 0.0
    for q, v in _states(spec, 3, indep, n=15):
        v = 0.5 * v
        adv = surface_geometry(wall, q, v)[3]
        f = [varphi_np(spec, indep.flow(q, v, s), indep) for s in (-tau, 0.0, tau)]
        fd = (f[0] - 2.0 * f[1] + f[2]) / tau**2
        worst = max(worst, abs(adv - fd) / (1.0 + abs(fd)))
        assert adv == pytest.approx(fd, rel=1e-4, abs=1e-5)
    assert worst < 1e-4


def test_curvature_term_is_not_the_plane_s(indep):
    """On a pipe the curvature part |t|^2 / r is there: sliding round a pipe of radius 0.8 m at 1 m/s with no
    rotation, adot^T v = v^2 / r."""
    wall = Wall(surface="pipe", center=(0.0, 0.0, 0.0), axis=(0.0, 1.0, 0.0), radius=0.8)
    q = (0.8, 0.0, 0.0, 0.0, 0.0, 0.0)
    g = surface_geometry(wall, q, (0.0, 0.0, 1.0, 0.0, 0.0, 0.0))
    assert g[0] == pytest.approx(0.0, abs=1e-16)
    assert g[3] == pytest.approx(1.0 / 0.8, rel=1e-15)
    # along the axis: no curvature
    assert surface_geometry(wall, q, (0.0, 1.0, 0.0, 0.0, 0.0, 0.0))[3] == 0.0


def test_surface_validation():
    with pytest.raises(WallError, match="'surface'"):
        Wall(surface="torus")
    with pytest.raises(WallError, match="'radius'"):
        Wall(surface="pipe", radius=0.0)
    with pytest.raises(WallError, match="'axis'"):
        Wall(surface="pipe", axis=(0.0, 0.0, 0.0))
    with pytest.raises(WallError, match="finite"):
        Wall(surface="hull", center=(math.nan, 0.0, 0.0))


# -- energy on a frictionless rigid pipe ------------------------------------------------------------
def _energy(veh, plant, x, indep) -> float:
    """Kinetic (1/2 v^T M_v v) plus the potential of gravity and buoyancy, -W z_g + B z_b (NED, z down)."""
    q, v = np.asarray(x[:6]), np.asarray(x[6:])
    R = indep.R(*q[3:6])
    W, B = veh.mass * veh.g, veh.rho * veh.g * veh.volume
    z_g = q[2] + (R @ np.asarray(veh.r_g))[2]
    z_b = q[2] + (R @ np.asarray(veh.r_b))[2]
    return 0.5 * v @ plant.M @ v - W * z_g + B * z_b


def _pipe_run(veh, wall, h, t_end, indep):
    plant = Plant(veh, wall)
    # on the pipe (its top, NED z up is -z), pitched and rolled, moving tangentially with a rotation
    R = indep.R(0.1, 0.2, 0.3)
    pc = np.asarray(wall.center) + np.array([0.0, 0.0, -wall.radius])
    q = np.r_[pc - R @ np.asarray(wall.r_c), 0.1, 0.2, 0.3]
    n_b = R.T @ np.array([0.0, 0.0, -1.0])
    a = np.r_[n_b, np.cross(wall.r_c, n_b)]
    v = np.array([0.4, 0.3, -0.2, 0.05, -0.1, 0.08])
    # remove the normal velocity in the M_v metric so that varphi_dot = 0 at the start
    w = plant.M_inv @ a
    v = v - (a @ v) / (a @ w) * w
    x = tuple(q) + tuple(v)
    E0 = _energy(veh, plant, x, indep)
    drift, phimax = 0.0, 0.0
    for k in range(round(t_end / h)):
        x = plant.step(x, (0.0,) * 6, h)
        if k % 10 == 9:
            drift = max(drift, abs(_energy(veh, plant, x, indep) - E0))
            phimax = max(phimax, abs(plant.constraint_error(x)[0]))
    return E0, drift, phimax, x


def test_energy_is_conserved_on_a_frictionless_pipe(rexrov, indep):
    """Bilateral rigid pipe, no friction, no damping, no thrust: the contact force does no work (it is
    normal to the contact point's motion), so kinetic plus potential energy is conserved up to the
    stepper's error. RK4 is fourth order: halving h divides the drift by ~16 (measured 9.5e-11 J at
    h = 4 ms, 7.3e-12 J at 2 ms, 1.1e-11 J at 1 ms: the rounding floor of |E| = 4747 J)."""
    veh = with_overrides(rexrov, damping_linear=(0.0,) * 6, damping_quadratic=(0.0,) * 6)
    wall = Wall(surface="pipe", center=(2.5, 0.0, 1.5), axis=(0.0, 1.0, 0.0), radius=0.5, r_c=(0.3, 0.1, -0.2))
    E0, d1, phi1, x1 = _pipe_run(veh, wall, 4e-3, 1.0, indep)
    _, d2, phi2, _ = _pipe_run(veh, wall, 2e-3, 1.0, indep)
    # the motion is not trivial: the contact point went round the pipe by a fair angle
    assert np.linalg.norm(np.asarray(x1[:3]) - np.array([2.5, 0.0, 1.0])) > 0.05
    assert d1 / abs(E0) < 1e-12
    assert d2 < d1 / 8.0 or d2 / abs(E0) < 1e-14          # fourth order (or at the rounding floor already)
    # on the surface throughout: the curvature term keeps varphi'' = 0 (without it varphi ~ v^2 / (r P))
    assert phi1 < 1e-10 and phi2 < 1e-10


# -- the flat wall as the limit of a large radius ----------------------------------------------------
BIG = 1e6


def _setpoint_run(veh, wall, t_end=1.0, h=5e-5):
    """The paper's set-point task (sliding PD, paper gains) from the paper's start, moved onto the surface
    along x by its varphi there (1.8e-12 m for a radius of 1e6 m: its centre is known to an ulp of 1e6)."""
    from subcontact.oracle import run_loop
    ref = Reference(q=(Profile(value=2.0), Profile(), Profile(value=1.5), Profile(), Profile(), Profile()),
                    lam=Profile(value=170.0))
    plant = Plant(veh, wall)
    x0 = [2.0, 0.0, 1.0, 0.0, math.radians(5.0), 0.0] + [0.0] * 6
    x0[0] -= plant.constraint_error(x0)[0]
    law = SlidingPD(SlidingPDGains(M_hat=veh.M_hat()), Wall())   # J_varphi from the plant's normal
    return run_loop(plant, law, ref, x0, 0.0, t_end, h)


@pytest.fixture(scope="module")
def wall_run(rexrov):
    return _setpoint_run(rexrov, Wall())


def test_large_radius_pipe_is_the_wall(rexrov, wall_run):
    """A pipe of radius 1e6 m whose surface is the paper's wall x = 2 along the motion (axis vertical, the
    depth change runs along it): the paper's set-point run (1 s at the paper's step) equals the wall's to
    1e-6 in lambda (N) and q (m, rad). Measured: 1.1e-9 N, 1.8e-14."""
    pipe = Wall(surface="pipe", center=(2.0 - BIG, 0.0, 0.0), axis=(0.0, 0.0, 1.0), radius=BIG)
    b = _setpoint_run(rexrov, pipe)
    assert np.abs(wall_run.block("q") - b.block("q")).max() < 1e-6
    assert np.abs(wall_run["lambda"] - b["lambda"]).max() < 1e-6
    assert abs(b["lambda"][-1] - 170.0) < 0.1      # the paper's task: 170 N held


@pytest.mark.parametrize("surface", ["pipe", "hull"])
def test_large_radius_across_the_motion_is_the_wall(rexrov, wall_run, surface):
    """Curved along the motion (a pipe with a horizontal axis, a hull), tangent to x = 2 at the start: the
    contact point moves 0.5 m in depth over the surface, which departs from the plane by dz^2 / (2 R)
    (1.25e-7 m) and tilts its normal by dz / R; the normal force then differs from the wall's by at most the
    tilt times the largest thrust, (dz / R) max|u| (0.074 N here). Measured: q 1.1e-7 m, lambda 2.1e-3 N."""
    if surface == "pipe":
        curved = Wall(surface="pipe", center=(2.0 - BIG, 0.0, 1.0), axis=(0.0, 1.0, 0.0), radius=BIG)
    else:
        curved = Wall(surface="hull", center=(2.0 - BIG, 0.0, 1.0), radius=BIG)
    b = _setpoint_run(rexrov, curved)
    dz = np.abs(b["q.z"] - 1.0).max()
    dq = np.abs(wall_run.block("q") - b.block("q")).max(axis=0)
    assert dq[0] < 2.0 * dz**2 / (2.0 * BIG) and dq.max() < 1e-6
    tilt = dz / BIG
    assert np.abs(wall_run["lambda"] - b["lambda"]).max() < tilt * np.abs(wall_run.block("u")).max()


def test_smooth_sinusoid_pair_moves_along_the_arc():
    """A path over a hull (the reference kind smooth_sinusoid): x_d = c_x + rho sin(a + pi/2), z_d = c_z + rho sin(a)
    with the same smoothed argument a(t) stays on the circle of radius rho, sweeps 2 pi duration / period
    from the phase, and starts and stops at rest; its rates are the derivative of the values."""
    rho, c_x, c_z, a0, sweep = 5.0, -3.0, 1.0, 0.0, 0.1
    period = 2 * math.pi * 4.0 / sweep
    x = Profile(kind="smooth_sinusoid", value=c_x, amplitude=rho, t0=1.0, duration=4.0, period=period,
                phase=a0 + math.pi / 2)
    z = Profile(kind="smooth_sinusoid", value=c_z, amplitude=rho, t0=1.0, duration=4.0, period=period, phase=a0)
    for t in np.linspace(0.0, 6.0, 61):
        (xv, xr), (zv, zr) = x.evaluate(t), z.evaluate(t)
        assert math.hypot(xv - c_x, zv - c_z) == pytest.approx(rho, abs=1e-14)
        assert (xv - c_x) * xr + (zv - c_z) * zr == pytest.approx(0.0, abs=1e-12)   # tangent to the circle
    assert x.evaluate(0.5) == (pytest.approx(c_x + rho), 0.0)
    assert z.evaluate(5.5)[0] == pytest.approx(c_z + rho * math.sin(sweep), abs=1e-14)
    assert z.evaluate(5.5)[1] == 0.0 and z.evaluate(1.0)[1] == 0.0


# -- the contact modes and friction on a curved surface ----------------------------------------------
def _on_pipe(wall, att=(0.1, -0.15, 0.2)):
    """A pose with the contact point on the pipe's top (NED up: -z), at rest."""
    from conftest import R_scipy
    R = R_scipy(*att)
    pc = np.asarray(wall.center) + np.array([0.0, 0.0, -wall.radius])
    return tuple(pc - R @ np.asarray(wall.r_c)) + tuple(att) + (0.0,) * 6


def test_unilateral_pipe_holds_a_push_and_releases_a_pull(rexrov):
    """A body pressed onto a pipe (r_c != 0, tilted) with 2500 N along the normal stays on it, the force
    compressive and steady (no release from varphi's rounding: the tolerance of the curved surface), and a
    pull of 2500 N releases it at the first step (lambda = 0, varphi growing)."""
    from subcontact.core.kinematics import rotation
    wall = Wall(surface="pipe", center=(2.0, 0.0, 1.5), axis=(0.2, 1.0, 0.0), radius=0.4, r_c=(0.4, 0.15, -0.2),
                mode="unilateral")
    plant = Plant(rexrov, wall)
    x = _on_pipe(wall)
    R = np.array(rotation(*x[3:6])).reshape(3, 3)
    n_b = R.T @ np.array(plant.contact_normal(x))
    h = 5e-5

    def push(F):   # the wrench of F along -n at the contact point, plus the restoring forces' cancellation
        f = -F * n_b
        from subcontact.core.vehicle import skew
        return tuple(np.r_[f, skew(wall.r_c) @ f])
    lam = []
    xs = x
    for k in range(600):
        u = push(2500.0)
        lam.append(plant.contact_force(xs, u, h=None if k == 0 else h))
        xs = plant.step(xs, u, h)
        assert plant.is_active(xs, u, h=h), k
    lam = np.array(lam)
    assert lam.min() > 0.0
    assert np.abs(np.diff(lam)).max() < 5.0           # steady: no release-and-impact spikes (kN)
    assert abs(plant.constraint_error(xs)[0]) < 1e-12
    pull = push(-2500.0)
    x1 = plant.step(xs, pull, h)
    assert not plant.is_active(xs, pull, h=h)
    assert plant.constraint_error(x1)[0] > 0.0


def test_compliant_hull_force_is_hunt_crossley_of_the_distance(rexrov):
    """mode compliant: lambda = k delta^n (1 + chi delta_dot), delta = -varphi the penetration into the sphere;
    at rest, k delta^n."""
    wall = Wall(surface="hull", center=(-3.0, 0.5, 1.0), radius=5.0, mode="compliant", k=2e6, exponent=1.5)
    plant = Plant(rexrov, wall)
    d = np.array([1.0, 0.2, -0.3]) / np.linalg.norm([1.0, 0.2, -0.3])
    for delta in (1e-4, 1e-3, 4e-3):
        p = np.asarray(wall.center) + (wall.radius - delta) * d
        x = tuple(p) + (0.0,) * 9
        phi = plant.constraint_error(x)[0]
        assert phi == pytest.approx(-delta, rel=1e-10)      # the position's rounding, 1e-16 m of 1e-4 m
        assert plant.contact_force(x, (0.0,) * 6) == pytest.approx(2e6 * (-phi)**1.5, rel=1e-13)
        np.testing.assert_allclose(plant.contact_normal(x), d, atol=1e-15)


def test_friction_on_a_pipe_opposes_the_slip_along_the_surface(rexrov, indep):
    """The friction force (F_c minus the normal force lambda n) lies in the tangent plane at the contact point
    and opposes the contact point's velocity there, with magnitude mu |lambda| (sliding well above v_eps)."""
    wall = Wall(surface="pipe", center=(2.0, 0.0, 1.5), axis=(0.0, 1.0, 0.0), radius=0.4, r_c=(0.3, 0.0, 0.1),
                mu_s=0.3, mu_d=0.3)
    plant = Plant(rexrov, wall)
    x = list(_on_pipe(wall, att=(0.0, 0.1, 0.0)))
    x[6:12] = [0.2, 0.3, 0.0, 0.0, 0.0, 0.0]
    n = np.array(plant.contact_normal(x))
    R = indep.R(*x[3:6])
    v_c = R @ (np.array(x[6:9]) + np.cross(x[9:12], wall.r_c))
    v_t = v_c - (v_c @ n) * n
    lam = 500.0
    F = np.array(plant.contact_wrench_inertial(x, lam)[:3])
    f = F - lam * n
    assert abs(f @ n) < 1e-9
    np.testing.assert_allclose(f, -0.3 * lam * v_t / np.sqrt(v_t @ v_t + wall.v_eps**2), rtol=1e-9)


def test_sliding_pd_takes_J_varphi_from_the_measured_normal(rexrov):
    """The paper's J_varphi(q) at a curved surface's contact point is the J_varphi of its tangent plane there:
    the sliding PD given the contact normal n (Measurement.n) computes exactly what the sliding PD of the plane
    with normal n computes, sample by sample; given the wall's own normal, exactly what it computes without."""
    from subcontact.core.control import Measurement
    gains = SlidingPDGains(M_hat=rexrov.M_hat())
    r_c = (0.3, -0.1, 0.2)
    n = np.array([0.8, 0.1, -0.5])
    n = tuple(n / np.linalg.norm(n))
    on_curve = SlidingPD(gains, Wall(r_c=r_c))
    tangent = SlidingPD(gains, Wall(n=n, d=0.0, r_c=r_c))
    plane = SlidingPD(gains, Wall(r_c=r_c))
    rng = np.random.default_rng(7)
    s1 = s2 = s3 = s4 = on_curve.initial_state()
    for k in range(20):
        q = tuple(rng.uniform(-0.3, 0.3, 6) + np.array([2.0, 0.0, 1.0, 0.0, 0.0, 0.0]))
        v = tuple(rng.normal(size=6) * 0.1)
        lam = 170.0 + rng.normal() * 5.0
        qd, qdd = tuple(rng.uniform(-0.1, 0.1, 6)), tuple(rng.uniform(-0.1, 0.1, 6))
        o1, s1 = on_curve.output(s1, k * 1e-3, Measurement(q, v, lam, n), qd, qdd, 170.0)
        o2, s2 = tangent.output(s2, k * 1e-3, Measurement(q, v, lam), qd, qdd, 170.0)
        assert o1 == o2
        o3, s3 = plane.output(s3, k * 1e-3, Measurement(q, v, lam, (1.0, 0.0, 0.0)), qd, qdd, 170.0)
        o4, s4 = plane.output(s4, k * 1e-3, Measurement(q, v, lam), qd, qdd, 170.0)
        assert o3 == o4
        assert o1.u != o4.u
