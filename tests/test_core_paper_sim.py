"""Paper Sec. 4 simulations on RexROV with the monolithic loop (issue item 11).

Set-up (Sec. 4): wall varphi = x - 2 (n = e_x, d = 2, eq. (48)), P = 9e6, D = 36e3, q0 = (2, 0, 1, 0, 5 deg, 0)
on the wall with no force, v0 = 0, lambda_d = 170 N. Gains: the paper's table (SlidingPDGains defaults),
PD K_p = 100 M_hat, K_d = 20 M_hat (PDGains defaults). h = 50 us is inside the sampled force-loop bound
(checked in test_core_stability.py).

Claims checked (Sec. 4.1, 4.2):
* sliding PD: "force set-point control is achieved very fast indeed" and simultaneous posture convergence;
  tracking case: the contact force keeps the set-point shape while depth tracks the sinusoid;
* PD: "no force is induced with the PD scheme" (set point); "it does not track any force reference" (tracking),
  yet it regulates/tracks the posture.
The 1 % force band (1.7 N) is the accuracy the paper's Fig. 3/8 show; posture bounds are stated below.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from subcontact.core.contact import Wall
from subcontact.core.control import PD, PDGains, SlidingPD, SlidingPDGains
from subcontact.core.plant import Plant
from subcontact.core.reference import Profile, Reference
from subcontact.core.stability import force_loop_bound
from subcontact.oracle import run_loop

H = 50e-6
LAM_D = 170.0
BAND = 0.01 * LAM_D                     # 1.7 N
Q0 = (2.0, 0.0, 1.0, 0.0, math.radians(5.0), 0.0)
X0 = Q0 + (0.0,) * 6


def _reference(z_profile):
    return Reference(q=(Profile(value=2.0), Profile(), z_profile, Profile(), Profile(), Profile()),
                     lam=Profile(value=LAM_D))


SET_POINT = _reference(Profile(value=1.5))
TRACKING = _reference(Profile(kind="sinusoid", value=1.0, amplitude=0.5, period=5.0))


def _controller(kind, veh, wall):
    if kind == "sliding_pd":
        return SlidingPD(SlidingPDGains(M_hat=veh.M_hat()), wall)
    return PD(PDGains(M_hat=veh.M_hat()), wall)


def _run(veh, kind, ref, t_stop):
    wall = Wall()
    assert H < force_loop_bound(SlidingPDGains(M_hat=veh.M_hat()), veh, wall, Q0).h_max
    return run_loop(Plant(veh, wall), _controller(kind, veh, wall), ref, X0, 0.0, t_stop, H)


@pytest.fixture(scope="module")
def sp_sliding(rexrov):
    return _run(rexrov, "sliding_pd", SET_POINT, 2.0)


@pytest.fixture(scope="module")
def sp_pd(rexrov):
    return _run(rexrov, "pd", SET_POINT, 2.0)


@pytest.fixture(scope="module")
def tr_sliding(rexrov):
    return _run(rexrov, "sliding_pd", TRACKING, 2.5)


@pytest.fixture(scope="module")
def tr_pd(rexrov):
    return _run(rexrov, "pd", TRACKING, 2.5)


def settling_time(t, err, band):
    """First time after which |err| < band holds for the rest of the record (inf if never)."""
    outside = np.nonzero(~(np.abs(err) < band))[0]
    if len(outside) == 0:
        return t[0]
    if outside[-1] == len(t) - 1:
        return math.inf
    return t[outside[-1] + 1]


# ---------------------------------------------------------------------------------------------
# Sec. 4.1 set-point
# ---------------------------------------------------------------------------------------------

def test_initial_manifolds_zero(sp_sliding):
    """S_qp(t0) = 0 and S_qF(t0) = 0 (below (32) and eq. (33)) in the closed loop."""
    assert np.all(sp_sliding.block("S_qp")[0] == 0.0) and sp_sliding["S_qF"][0] == 0.0
    assert np.abs(sp_sliding.block("S_qp")[1:]).max() > 0.0


def test_set_point_sliding_pd(sp_sliding):
    r = sp_sliding
    t, lam, z, th = r["time"], r["lambda"], r["q.z"], r["q.theta"]
    ts = settling_time(t, lam - LAM_D, BAND)
    tz = settling_time(t, z - 1.5, 5e-3)
    i2 = -1
    print(f"\n[4.1 sliding PD] lambda settles into 170 +- 1.7 N at t = {ts * 1e3:.2f} ms; "
          f"z within 5 mm at {tz:.3f} s; at 2 s: z = {z[i2]:.6f} m (err {abs(z[i2] - 1.5) * 1e3:.3f} mm), "
          f"theta = {math.degrees(th[i2]):.5f} deg, lambda = {lam[i2]:.4f} N, "
          f"max |varphi| = {np.abs(r['varphi']).max():.2e} m, "
          f"S_qF(2 s) = {r['S_qF'][i2]:.2e} (peak {np.abs(r['S_qF']).max():.3f})")
    assert ts < 0.5                                   # "force set-point control is achieved very fast"
    assert abs(z[i2] - 1.5) < 5e-3                    # depth change 1 m -> 1.5 m done by 2 s
    assert abs(math.degrees(th[i2])) < 0.05           # pitch 5 deg -> 0 done by 2 s
    assert np.abs(r["varphi"]).max() < 1e-9           # stays on the wall
    # S_qF converges to zero after its transient (Fig. 5)
    assert abs(r["S_qF"][i2]) < 0.05 * np.abs(r["S_qF"]).max()
    # the other posture coordinates stay regulated
    for c in ("q.y", "q.phi", "q.psi"):
        assert np.abs(r[c]).max() < 1e-3, c


def test_set_point_pd(sp_pd):
    r = sp_pd
    t, lam, z = r["time"], r["lambda"], r["q.z"]
    late = t >= 1.5
    print(f"\n[4.1 PD] max |lambda| for t >= 1.5 s = {np.abs(lam[late]).max():.4f} N; "
          f"z(2 s) = {z[-1]:.6f} m (err {abs(z[-1] - 1.5) * 1e3:.3f} mm), "
          f"theta(2 s) = {math.degrees(r['q.theta'][-1]):.5f} deg")
    assert np.abs(lam[late]).max() < BAND             # "no force is induced with the PD scheme"
    assert abs(z[-1] - 1.5) < 5e-3                    # while it regulates the depth
    assert abs(math.degrees(r["q.theta"][-1])) < 0.05


# ---------------------------------------------------------------------------------------------
# Sec. 4.2 tracking
# ---------------------------------------------------------------------------------------------

def test_tracking_sliding_pd(tr_sliding):
    r = tr_sliding
    t, lam, z, zd = r["time"], r["lambda"], r["q.z"], r["q_d.z"]
    np.testing.assert_allclose(zd, 1.0 + 0.5 * np.sin(2 * np.pi * t / 5.0), rtol=0, atol=1e-14)
    after_transient = t > 0.5
    after1 = t >= 1.0
    lam_err = np.abs(lam[after_transient] - LAM_D).max()
    z_err = np.abs(z[after1] - zd[after1]).max()
    ts = settling_time(t, lam - LAM_D, BAND)
    print(f"\n[4.2 sliding PD] lambda settles at {ts * 1e3:.2f} ms; max |lambda-170| for t > 0.5 s = "
          f"{lam_err:.4f} N; max |z - z_d| for t >= 1 s = {z_err * 1e3:.3f} mm")
    assert lam_err < BAND                            # force held at 170 N (1 %) while the depth moves
    assert z_err < 0.05                              # depth tracks the 1 m peak-to-peak sinusoid
    assert np.ptp(z[after1]) > 0.3                   # ... which really moves (z_d rises 1.29 -> 1.5 -> 1.45)
    assert abs(math.degrees(r["q.theta"][-1])) < 0.5


def test_tracking_pd(tr_pd):
    r = tr_pd
    t, lam, z, zd = r["time"], r["lambda"], r["q.z"], r["q_d.z"]
    after1 = t >= 1.0
    z_err = np.abs(z[after1] - zd[after1]).max()
    lam_dev = np.abs(lam[after1] - LAM_D).min()
    print(f"\n[4.2 PD] max |z - z_d| for t >= 1 s = {z_err * 1e3:.3f} mm; "
          f"min |lambda-170| for t >= 1 s = {lam_dev:.2f} N (max |lambda| = {np.abs(lam[after1]).max():.2f} N)")
    assert z_err < 0.05                              # PD follows the depth ...
    assert lam_dev > 100.0                           # ... but does not track any force reference
