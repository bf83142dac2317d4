"""Sampled force-loop bound (issue item 10): G formula, and the closed loop either side of h_max."""

from __future__ import annotations

import math

import numpy as np
import pytest

from subcontact.core.contact import Wall
from subcontact.core.control import ControllerState, Measurement, SlidingPD, SlidingPDGains
from subcontact.core.plant import Plant
from subcontact.core.reference import Profile, Reference
from subcontact.core.stability import force_loop_bound, force_loop_gain
from subcontact.oracle import run_loop

Q0 = (2.0, 0.0, 1.0, 0.0, math.radians(5.0), 0.0)
TILTED = dict(n=(1.0, 0.3, -0.2), d=1.5, r_c=(0.4, -0.2, 0.3))


@pytest.fixture(scope="module")
def gains(rexrov):
    return SlidingPDGains(M_hat=rexrov.M_hat())


def test_G_paper_wall_formula(rexrov, gains):
    """n = e_x, r_c = 0: G = 1 + gamma2 mu + beta k_d M_hat_x at any attitude."""
    wall = Wall()
    expected = 1.0 + gains.gamma2 * gains.mu + gains.beta * gains.k_d * rexrov.M_v()[0, 0]
    rng = np.random.default_rng(2)
    for q in [Q0] + [tuple(np.concatenate([rng.uniform(-1, 3, 3), rng.uniform(-0.8, 0.8, 3)]))
                     for _ in range(10)]:
        assert force_loop_gain(gains, rexrov, wall, q) == pytest.approx(expected, rel=1e-12)
    # ... and whatever the inertia: a controller knowing only M_hat gets the same G (diag(M_hat) as M)
    assert force_loop_gain(gains, np.diag(rexrov.M_hat()), wall, Q0) == pytest.approx(expected, rel=1e-12)
    gs = force_loop_bound(gains, rexrov, wall, Q0, "gauss-seidel")
    ja = force_loop_bound(gains, rexrov, wall, Q0, "jacobi")
    assert gs.h_max == pytest.approx(2.0 / expected, rel=1e-12)
    assert ja.h_max == pytest.approx(1.0 / expected, rel=1e-12)
    print(f"\n[bound] rexrov paper wall: G = {expected:.6g} 1/s, h_max GS = {gs.h_max:.6g} s, "
          f"Jacobi = {ja.h_max:.6g} s")
    assert 50e-6 < ja.h_max < gs.h_max                        # the paper runs (h = 50 us) are inside
    with pytest.raises(ValueError, match="algorithm"):
        force_loop_bound(gains, rexrov, wall, Q0, "euler")


@pytest.mark.parametrize("vehname", ["rexrov", "bluerov"])
def test_G_is_the_actual_loop_gain(vehname, request):
    """G = -d lambda / d S_F through the real controller and plant, for a tilted wall with r_c != 0."""
    veh = request.getfixturevalue(vehname)
    wall = Wall(**TILTED)
    g = SlidingPDGains(M_hat=veh.M_hat())
    ctrl = SlidingPD(g, wall)
    plant = Plant(veh, wall)
    q = (1.9, -0.3, 1.2, 0.1, 0.15, -0.4)
    v = (0.02, -0.01, 0.03, 0.01, 0.02, -0.01)
    t = 0.01

    def lam_for(S_F):
        # t == t_prev: nothing is integrated at this sample, so S_F enters u exactly as given
        st = ControllerState(k=5, t0=0.0, t_prev=t, S_p0=(0.01,) * 6, S_F=S_F, I_p=(1e-3,) * 6, I_F=2e-3)
        out, _ = ctrl.output(st, t, Measurement(q, v, 170.0), q, (0.0,) * 6, 170.0)
        return plant.contact_force(q + v, out.u)

    d = 1e-3
    G_num = -(lam_for(d) - lam_for(-d)) / (2 * d)
    G = force_loop_gain(g, veh, wall, q)
    print(f"\n[bound] {vehname} tilted wall: G formula {G:.10g}, numerical {G_num:.10g}")
    assert G_num == pytest.approx(G, rel=1e-7)


def _set_point_reference():
    return Reference(q=(Profile(value=2.0), Profile(), Profile(value=1.5), Profile(), Profile(), Profile()),
                     lam=Profile(value=170.0))


def _run(rexrov, gains, algorithm, factor, horizon):
    wall = Wall()
    plant = Plant(rexrov, wall)
    ctrl = SlidingPD(gains, wall)
    bound = force_loop_bound(gains, rexrov, wall, Q0, algorithm)
    h = factor * bound.h_max
    n = int(round(horizon / h))
    try:
        res = run_loop(plant, ctrl, _set_point_reference(), Q0 + (0.0,) * 6, 0.0, n * h, h,
                       algorithm=algorithm)
    except (OverflowError, FloatingPointError) as exc:    # non-finite arithmetic: divergence
        return None, h, exc
    except ValueError as exc:                             # only "math domain error" from inf/nan
        if "math domain" not in str(exc):
            raise
        return None, h, exc
    return res, h, None


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("factor", [0.8, 0.95])
def test_loop_converges_below_bound(rexrov, gains, algorithm, factor):
    res, h, exc = _run(rexrov, gains, algorithm, factor, 0.1)
    assert exc is None, f"run raised {exc!r}"
    assert np.isfinite(res.data).all()
    t, lam, SqF = res["time"], res["lambda"], res["S_qF"]
    late = t >= 0.02
    err = np.abs(lam[late] - 170.0)
    print(f"\n[bound] {algorithm} h = {factor} h_max = {h:.4g} s: max |lambda-170| for t in [20,100] ms "
          f"= {err.max():.3g} N, final {abs(lam[-1] - 170):.3g} N, max |S_qF| = {np.abs(SqF).max():.3g}")
    assert err.max() < 0.1 * 170.0            # within 10 % of lambda_d once the sampled loop has settled
    assert np.abs(SqF).max() < 1.0            # S_qF stays bounded (it is O(0.2 N s) in the transient)
    assert np.abs(res["q.x"] - 2.0).max() < 1e-9   # the vehicle stays on the wall


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("factor, horizon", [(1.2, 0.02), (1.05, 0.05)])
def test_loop_diverges_above_bound(rexrov, gains, algorithm, factor, horizon):
    res, h, exc = _run(rexrov, gains, algorithm, factor, horizon)
    if exc is not None:
        print(f"\n[bound] {algorithm} h = {factor} h_max: diverged with {exc!r}")
        return
    t, err = res["time"], np.abs(res["lambda"] - 170.0)
    bad = ~(err < 1e4)                         # also catches nan
    first = t[np.argmax(bad)] if bad.any() else None
    print(f"\n[bound] {algorithm} h = {factor} h_max = {h:.4g} s: |lambda-170| > 1e4 N first at "
          f"{first if first is None else f'{first * 1e3:.2f} ms'}")
    assert bad.any(), f"no divergence within {horizon} s (max |lambda-170| = {np.nanmax(err):.3g})"
    # It is the sampled force loop that diverges, at the rate the linear analysis predicts:
    # GS root 1 - hG (real, alternating sign), Jacobi roots of z^2 - z + hG (modulus sqrt(hG)).
    # Differences of lambda remove the slow posture-driven part; for Jacobi's complex roots the
    # envelope (max over 12 samples, about two oscillation periods) is used.
    G = force_loop_bound(gains, rexrov, Wall(), Q0).G
    dl = np.diff(res["lambda"])
    if algorithm == "gauss-seidel":
        predicted, W, a, b = abs(1.0 - h * G), 1, 10, 40
        sg = np.sign(dl[a:b + 1])
        assert np.all(sg[1:] == -sg[:-1])                         # alternating sign
    else:
        predicted, W, a, b = math.sqrt(h * G), 12, 10, 130
    env = lambda i: np.abs(dl[i:i + W]).max()
    measured = (env(b) / env(a)) ** (1.0 / (b - a))
    print(f"[bound]   growth per step: measured {measured:.5f}, linear analysis {predicted:.5f}")
    assert np.isfinite(measured)
    assert math.log(measured) == pytest.approx(math.log(predicted), rel=0.1)


def test_h_no_ringing_jacobi(rexrov, gains):
    """Below h_no_ringing the linearised loop must have real non-negative roots (no oscillating transient)."""
    b = force_loop_bound(gains, rexrov, Wall(), Q0, "jacobi")
    h = 0.99 * b.h_no_ringing
    roots = np.roots([1.0, -1.0, h * b.G])
    assert np.all(np.abs(roots.imag) < 1e-12) and np.all(roots.real >= 0)
    # and the bound is tight: just above it the roots are complex (oscillating transient)
    roots = np.roots([1.0, -1.0, 1.01 * b.h_no_ringing * b.G])
    assert np.all(np.abs(roots.imag) > 1e-3)


def test_h_no_ringing_gauss_seidel(rexrov, gains):
    b = force_loop_bound(gains, rexrov, Wall(), Q0, "gauss-seidel")
    # root 1 - hG: non-negative (no alternating sign) iff h <= 1/G
    assert 1.0 - 0.99 * b.h_no_ringing * b.G > 0 > 1.0 - 1.01 * b.h_no_ringing * b.G
