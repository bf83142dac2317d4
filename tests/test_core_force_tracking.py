"""Time-varying contact-force tracking, claimed in the paper's abstract but never shown there:
lambda_d = 170 + 50 sin(2 pi t / 1 s) N while the depth moves (a faster version of scenarios/force_tracking.toml)."""

import math

import numpy as np
import pytest

from subcontact.core.contact import Wall
from subcontact.core.control import PD, PDGains, SlidingPD, SlidingPDGains
from subcontact.core.plant import Plant
from subcontact.core.reference import Profile, Reference
from subcontact.core.vehicle import load_vehicle
from subcontact.oracle import run_loop

H = 5e-5


@pytest.fixture(scope="module")
def runs():
    veh = load_vehicle("rexrov")
    wall = Wall()
    ref = Reference(q=(Profile(value=2.0), Profile(),
                       Profile(kind="smooth_step", value=1.0, amplitude=0.5, t0=0.2, duration=1.0),
                       Profile(), Profile(), Profile()),
                    lam=Profile(kind="sinusoid", value=170.0, amplitude=50.0, period=1.0))
    x0 = (2.0, 0.0, 1.0, 0.0, 0.0, 0.0) + (0.0,) * 6
    out = {}
    for name, law in (("sliding_pd", SlidingPD(SlidingPDGains(M_hat=veh.M_hat()), wall)),
                      ("pd", PD(PDGains(M_hat=veh.M_hat()), wall))):
        out[name] = run_loop(Plant(veh, wall), law, ref, x0, 0.0, 1.5, H)
    return out


def test_sliding_pd_tracks_a_time_varying_force(runs):
    r = runs["sliding_pd"]
    t, lam, lam_d = r["time"], r["lambda"], r["lambda_d"]
    m = t > 0.3
    err = np.abs(lam - lam_d)[m]
    print(f"sliding PD: max |lambda - lambda_d| after 0.3 s = {err.max():.4f} N "
          f"(lambda_d spans {lam_d[m].min():.1f} to {lam_d[m].max():.1f} N)")
    assert np.ptp(lam_d[m]) > 95.0                 # the reference really varies over the window
    assert err.max() < 0.01 * 50.0                 # within 1 % of the amplitude
    # and the posture follows meanwhile (depth smooth step 1 -> 1.5 m)
    assert abs(r["q.z"][-1] - 1.5) < 0.01


def test_pd_does_not_track_the_force(runs):
    r = runs["pd"]
    m = r["time"] > 0.3
    rms = float(np.sqrt(np.mean((r["lambda"] - r["lambda_d"])[m] ** 2)))
    print(f"PD: RMS force error after 0.3 s = {rms:.1f} N")
    assert rms > 100.0           # the PD has no force loop: lambda stays near 0, far from 120-220 N
