"""Generalised sampled force-loop bound (issue 13 item 3): the controller's own period, thruster lag, sensor
rate and delay. Checked against closed forms (characteristic polynomials written out here) and against the
nonlinear closed loop (core plant, sliding PD, thrusters, sensors) either side of the predicted limit."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from subcontact.core.contact import Wall
from subcontact.core.control import SlidingPD, SlidingPDGains
from subcontact.core.plant import Plant
from subcontact.core.reference import Profile, Reference
from subcontact.core.sensors import SensorGroup, Sensors
from subcontact.core.stability import force_loop_gain, sampled_force_loop
from subcontact.core.thrusters import Allocator, load_thrusters
from subcontact.oracle import run_realistic_loop

H = 5e-5
G = 13214.0
Q0 = (2.0, 0.0, 1.0, 0.0, math.radians(5.0), 0.0)


def _rho_poly(coeffs):
    return float(np.max(np.abs(np.roots(coeffs))))


@pytest.mark.parametrize("h", (5e-5, 1e-3, 1e-2))
def test_reduces_to_the_paper_bounds(h):
    gs = sampled_force_loop(G, h)
    ja = sampled_force_loop(G, h, extra_delay=1)
    assert gs.rho == pytest.approx(abs(1.0 - h * G), rel=1e-12)
    assert ja.rho == pytest.approx(_rho_poly([1.0, -1.0, h * G]), rel=1e-12)
    assert G * gs.gain_margin == pytest.approx(2.0 / h, rel=1e-9)
    assert G * ja.gain_margin == pytest.approx(1.0 / h, rel=1e-9)


@pytest.mark.parametrize("n_c", (2, 20, 200))
def test_controller_period(n_c):
    """A controller every n_c base steps is the same loop at T_c = n_c h: G_max = 2 / T_c."""
    r = sampled_force_loop(G, H, n_c=n_c)
    assert G * r.gain_margin == pytest.approx(2.0 / (n_c * H), rel=1e-9)
    assert r.rho == pytest.approx(abs(1.0 - n_c * H * G), rel=1e-9)


@pytest.mark.parametrize("T", (0.005, 0.05))
def test_thruster_lag_characteristic_polynomial(T):
    """h = T_c, lag a = exp(-h/T): z^2 - (1 + a - hG(1 - a)) z + a = 0 (derived by hand)."""
    for h in (1e-4, 1e-3, 1e-2):
        a = math.exp(-h / T)
        r = sampled_force_loop(G, h, lag=T)
        assert r.rho == pytest.approx(_rho_poly([1.0, -(1.0 + a - h * G * (1.0 - a)), a]), rel=1e-9)


@pytest.mark.parametrize("d", (1, 2, 5))
def test_sensor_delay_characteristic_polynomial(d):
    """Force sensor every step, d samples late: S_k = S_k-1 - hG S_(k-1-d): z^d (z - 1) + hG = 0."""
    for hG in (0.05, 0.3, 0.9):
        r = sampled_force_loop(G, hG / G, sensor_delay=d)
        assert r.rho == pytest.approx(_rho_poly([1.0, -1.0] + [0.0] * (d - 1) + [hG]), rel=1e-9)


def test_paper_gains_on_a_real_loop():
    """The numbers quoted in docs/force_loop_bound.md (RexROV, paper gains G = 13 214 1/s, plant at 50 us)."""
    cases = {
        "controller 1 kHz": sampled_force_loop(G, H, n_c=20),
        "controller 1 kHz + lag 0.05 s": sampled_force_loop(G, H, n_c=20, lag=0.05),
        "controller 1 kHz + lag + F/T 100 Hz": sampled_force_loop(G, H, n_c=20, lag=0.05, n_s=200),
        "controller 100 Hz + lag + F/T 100 Hz": sampled_force_loop(G, H, n_c=200, lag=0.05, n_s=200),
    }
    for name, r in cases.items():
        print(f"\n[bound] {name}: rho = {r.rho:.4g}, G_max = {G * r.gain_margin:.4g} 1/s")
    assert not cases["controller 1 kHz"].stable and G * cases["controller 1 kHz"].gain_margin == pytest.approx(2000.0)
    assert cases["controller 1 kHz + lag 0.05 s"].stable          # the lag filters the sampled integrator ...
    assert cases["controller 1 kHz + lag 0.05 s"].rho > 0.98      # ... but barely damps it
    assert not cases["controller 1 kHz + lag + F/T 100 Hz"].stable
    assert not cases["controller 100 Hz + lag + F/T 100 Hz"].stable


# -- the nonlinear closed loop either side of the predicted limit ---------------------------------

@pytest.fixture(scope="module")
def setup():
    from subcontact.core.vehicle import load_vehicle
    veh = load_vehicle("rexrov")
    wall = Wall()
    ref = Reference(q=(Profile(value=2.0), Profile(), Profile(value=1.5), Profile(), Profile(), Profile()),
                    lam=Profile(value=170.0))
    g0 = SlidingPDGains(M_hat=veh.M_hat())
    return veh, wall, Plant(veh, wall), ref, g0


def _gains_for(veh, g0, G_target):
    """beta such that G = 1 + gamma2 mu + beta k_d M_hat_x equals G_target (the paper's wall)."""
    return replace(g0, beta=(G_target - 1.0 - g0.gamma2 * g0.mu) / (g0.k_d * veh.M_hat()[0]))


def _envelope(lam, n):
    return np.array([np.abs(lam[i:i + n] - 170.0).max() for i in range(0, len(lam) - n + 1, n)])


def test_controller_at_1kHz_either_side(setup):
    veh, wall, plant, ref, g0 = setup
    b = sampled_force_loop(force_loop_gain(g0, veh, wall, Q0), H, n_c=20)
    G_max = b.G * b.gain_margin
    ok = run_realistic_loop(plant, SlidingPD(_gains_for(veh, g0, 0.7 * G_max), wall), ref, Q0 + (0.0,) * 6, 0.0,
                            0.3, H, n_c=20, decimation=20)
    assert np.abs(ok["lambda"][-50:] - 170.0).max() < 10.0
    try:
        bad = run_realistic_loop(plant, SlidingPD(_gains_for(veh, g0, 1.3 * G_max), wall), ref, Q0 + (0.0,) * 6,
                                 0.0, 0.3, H, n_c=20, decimation=20)
    except FloatingPointError:
        return
    env = _envelope(bad["lambda"], 20)
    assert np.nanmax(env) > 1e6        # diverged: rho = |1 - 1.3 * 2| = 1.6 per ms (below: within 10 N)


def test_lag_and_force_sensor_decay_rate(setup):
    """Controller 1 kHz, thrusters with T = 0.05 s (limits removed), force sensor at 100 Hz: at 0.6 G_max the
    force error decays at the predicted rate rho per 10 ms (within 25 % in log), at 1.4 G_max it grows."""
    veh, wall, plant, ref, g0 = setup
    big = replace(load_thrusters("rexrov"), f_max=(1e9,) * 8, f_min=(-1e9,) * 8)
    sens = lambda: Sensors((SensorGroup("q", tuple("xyzabc")), SensorGroup("v", tuple("uvwpqr")),   # noqa: E731
                            SensorGroup("f", ("lambda",), period=200 * H)))
    alloc = Allocator(big)
    b = sampled_force_loop(force_loop_gain(g0, veh, wall, Q0), H, n_c=20, lag=0.05, n_s=200)
    G_max = b.G * b.gain_margin
    rates = {}
    for fac in (0.6, 1.4):
        r = sampled_force_loop(fac * G_max, H, n_c=20, lag=0.05, n_s=200)
        res = run_realistic_loop(plant, SlidingPD(_gains_for(veh, g0, fac * G_max), wall), ref, Q0 + (0.0,) * 6,
                                 0.0, 0.9, H, n_c=20, allocator=alloc, sensors=sens(), decimation=20)
        env = _envelope(res["lambda"], 100)        # 100 ms windows (rows are 1 ms)
        measured = (env[-1] / env[3]) ** (1.0 / ((len(env) - 1 - 3) * 10))   # per 10 ms
        rates[fac] = (measured, r.rho)
        print(f"\n[bound] lag + F/T 100 Hz at {fac} G_max = {fac * G_max:.4g} 1/s: rho {r.rho:.4f} per 10 ms "
              f"predicted, {measured:.4f} measured; envelope {np.round(env, 1).tolist()}")
    (m_ok, p_ok), (m_bad, p_bad) = rates[0.6], rates[1.4]
    assert m_ok < 1.0 and math.log(m_ok) == pytest.approx(math.log(p_ok), rel=0.25)
    assert m_bad > 1.0 and p_bad > 1.0
