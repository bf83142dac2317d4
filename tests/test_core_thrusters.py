"""Thrusters: configuration matrix against uuv_simulator's TAM.yaml, allocation with
limits against independent solutions (numpy pinv, scipy lsq_linear and linprog), the first-order lag."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import linprog, lsq_linear

from subcontact.core.thrusters import (Allocator, ThrusterError, ThrusterSet, lag_factor, lag_step,
                                       load_thrusters, saturation_capability, thrusters_from_flat,
                                       thrusters_from_mapping)

#: uuv_simulator uuv_control/uuv_thruster_manager/config/rexrov/TAM.yaml (commit bfb40cb1), ROS base_link
#: (z up), rows X Y Z K M N: the published file's numbers, copied as test data
TAM_YAML = np.array([
    [0.15974268848446743, 0.15974268848446743, -0.1597424266785477, -0.1597424266785477,
     0.7071068613706476, 0.7071068613706476, -0.7071065406341925, -0.7071065406341925],
    [-0.2136101154609486, 0.2136101154609486, -0.21360976537047976, 0.21360976537047976,
     0.7071067010024383, -0.7071067010024383, 0.7071070217388206, -0.7071070217388206],
    [0.9637701967007046, 0.9637701967007046, 0.9637703176884092, 0.9637703176884092,
     0.0, 0.0, 0.0, 0.0],
    [0.4352320257020549, -0.4352320257020549, 0.43523188102298654, -0.43523188102298654,
     -0.09121676442931455, 0.09121676442931455, -0.09121680580430785, 0.09121680580430785],
    [0.9430934973994073, 0.9430934973994073, -0.9430934667380183, -0.9430934667380183,
     0.09121678511681354, 0.09121678511681354, -0.09121674374181084, -0.09121674374181084],
    [0.13688862492470316, -0.13688862492470316, -0.1368884005748274, 0.1368884005748274,
     -0.6487987634902757, 0.6487987634902757, 0.6487987335687417, -0.6487987335687417]])
ROS_TO_SNAME = np.diag([1.0, -1.0, -1.0, 1.0, -1.0, -1.0])
PRESETS = ("rexrov", "bluerov2_heavy")


@pytest.fixture(scope="module")
def rex():
    return load_thrusters("rexrov")


def test_rexrov_matrix_reproduces_TAM_yaml(rex):
    B = rex.matrix()
    assert np.abs(ROS_TO_SNAME @ B - TAM_YAML).max() < 1e-12
    assert np.linalg.matrix_rank(B) == 6
    assert np.linalg.cond(B) == pytest.approx(2.7, abs=0.01)         # the reference file's "about 2.7"
    # SNAME: the four vertical thrusters push up (Z < 0), 90 - 74.53 = 15.47 deg off vertical
    for i in range(4):
        assert B[2, i] < 0.0
        assert math.degrees(math.acos(-B[2, i])) == pytest.approx(15.47, abs=1e-3)
    # built with exact pi/180 instead of the xacro's truncated d2r, the matrix differs by ~2.4e-7
    data = {"source_frame": "ros_flu", "f_max": 2000.0, "f_min": -2000.0, "time_constant": 0.05,
            "thruster": [{"position": list(p), "rpy_deg": r} for p, r in zip(
                (np.diag([1, -1, -1]) @ np.array(rex.positions).T).T.tolist(),
                ([0, -74.53, -53.21], [0, -74.53, 53.21], [0, -105.47, 53.21], [0, -105.47, -53.21],
                 [0, 0, 45], [0, 0, -45], [0, 0, 135], [0, 0, -135]))]}
    exact = thrusters_from_mapping(data).matrix()
    assert 1e-7 < np.abs(ROS_TO_SNAME @ exact - TAM_YAML).max() < 3e-7


def test_bluerov2_matrix_is_the_published_one():
    t = load_thrusters("bluerov2_heavy")
    B = ROS_TO_SNAME @ t.matrix()     # back to the file's frame
    assert B[0].tolist() == [-0.707, -0.707, 0.707, 0.707, 0, 0, 0, 0]
    assert B[3, 4:].tolist() == [-0.21805, 0.21805, -0.21805, 0.21805]
    assert B[5, :4].tolist() == [0.1888, -0.1888, -0.1888, 0.1888]
    assert t.f_max == (51.5,) * 8 and t.f_min == (-40.2,) * 8


def _capacity(t, u_dir):
    """A command along u_dir at 0.9 x the largest that pinv delivers (an independent computation)."""
    f = np.linalg.pinv(t.matrix()) @ u_dir
    s = min((hi / x if x > 0 else lo / x) for x, lo, hi in zip(f, t.f_min, t.f_max) if x != 0.0)
    return 0.9 * s * np.asarray(u_dir)


@pytest.mark.parametrize("preset", PRESETS)
@pytest.mark.parametrize("method", ("pinv-clip", "pinv-scale", "lsq"))
def test_unsaturated_steady_state_tau_equals_u(preset, method):
    t = load_thrusters(preset)
    alloc = Allocator(t, method)
    rng = np.random.default_rng(3)
    factors = [lag_factor(1e-3, T) for T in t.time_constant]
    for _ in range(20):
        u = _capacity(t, rng.normal(size=6))
        a = alloc.allocate(u)
        assert np.abs(np.array(a.tau) - u).max() < 1e-9 * max(1.0, np.abs(u).max())
        assert a.saturated_fraction == 0.0
        # through the lag: after 60 time constants the delivered wrench is u
        f = (0.0,) * t.n
        for _ in range(int(60 * max(t.time_constant) / 1e-3)):
            f = lag_step(f, a.f, factors)
        assert np.abs(t.matrix() @ np.array(f) - u).max() < 1e-9 * max(1.0, np.abs(u).max())


def _saturating_commands(t, n, rng):
    big = np.abs(np.array(t.f_max)).max()
    return [rng.normal(size=6) * big * rng.uniform(1.0, 8.0) for _ in range(n)]


@pytest.mark.parametrize("preset", PRESETS)
@pytest.mark.parametrize("dof_weights", (None, (10.0, 1.0, 3.0, 1.0, 1.0, 0.5)))
def test_saturated_lsq_matches_scipy(preset, dof_weights):
    t = load_thrusters(preset)
    alloc = Allocator(t, "lsq", dof_weights=dof_weights)
    q = np.ones(6) if dof_weights is None else np.array(dof_weights)
    lo, hi, B = np.array(t.f_min), np.array(t.f_max), t.matrix()
    rng = np.random.default_rng(4)
    worst = 0.0
    n_sat = 0
    for u in _saturating_commands(t, 60, rng):
        a = alloc.allocate(u)
        f = np.array(a.f)
        assert np.all(f <= hi + 1e-9) and np.all(f >= lo - 1e-9)
        ref = lsq_linear(np.sqrt(q)[:, None] * B, np.sqrt(q) * u, bounds=(lo, hi), method="bvls", tol=1e-15)
        worst = max(worst, np.abs(np.array(a.residual) - (u - B @ ref.x)).max())
        n_sat += a.saturated_fraction > 0.0
    assert n_sat >= 50
    assert worst < 1e-6
    print(f"\n[thrusters] {preset} lsq (Q = {dof_weights}): max |residual - scipy's| = {worst:.3g} N (N m)")


@pytest.mark.parametrize("preset", PRESETS)
def test_saturated_pinv_methods(preset):
    t = load_thrusters(preset)
    lo, hi, B = np.array(t.f_min), np.array(t.f_max), t.matrix()
    P = np.linalg.pinv(B)
    clip, scale = Allocator(t, "pinv-clip"), Allocator(t, "pinv-scale")
    rng = np.random.default_rng(5)
    for u in _saturating_commands(t, 30, rng):
        fc = np.array(clip.allocate(u).f)
        assert np.abs(fc - np.clip(P @ u, lo, hi)).max() < 1e-9 * np.abs(hi).max()
        a = scale.allocate(u)
        fs = np.array(a.f)
        assert np.all(fs <= hi * (1 + 1e-12)) and np.all(fs >= lo * (1 + 1e-12))
        # direction kept: tau = s u with 0 < s <= 1, and one thruster exactly at its limit
        s = float(np.dot(a.tau, u) / np.dot(u, u))
        assert 0.0 < s <= 1.0 + 1e-12      # (s = 1 to rounding when u is within capability)
        assert np.abs(np.array(a.tau) - s * u).max() < 1e-9 * np.abs(u).max()
        if a.saturated_fraction > 0.0:
            assert s < 1.0
            assert np.min(np.minimum(np.abs(fs - hi), np.abs(fs - lo))) < 1e-9 * np.abs(hi).max()


def test_pinv_clip_leaks_pitch_on_rexrov(rex):
    """uuv_simulator's clipping: 1.5 x the surge limit gives X = 5471 N and an unwanted M = 365 N m."""
    x_lim = saturation_capability(rex, 0, "pinv-scale")
    assert x_lim == pytest.approx(5533.2, abs=0.1)
    a = Allocator(rex, "pinv-clip").allocate((1.5 * x_lim, 0, 0, 0, 0, 0))
    X, Y, Z, K, M, N = a.tau
    print(f"\n[thrusters] rexrov pinv-clip at 1.5 x surge limit: X = {X:.1f} N, M = {M:.1f} N m")
    assert X == pytest.approx(5471, abs=1)
    assert abs(M) == pytest.approx(365, abs=1)
    assert M > 0.0          # SNAME: nose down (ROS: -365)
    assert max(abs(Y), abs(Z), abs(K), abs(N)) < 1e-9
    # pinv-scale keeps the direction (pure surge at the limit); lsq gives the smallest residual, which
    # here trades more surge for more pitch (it is the best wrench in the least-squares sense, not pure)
    u = np.array((1.5 * x_lim, 0, 0, 0, 0, 0))
    tau_s = Allocator(rex, "pinv-scale").allocate(u).tau
    assert abs(tau_s[4]) < 1e-9 and tau_s[0] == pytest.approx(x_lim, rel=1e-9)
    res = {m: np.linalg.norm(Allocator(rex, m).allocate(u).residual) for m in ("pinv-clip", "pinv-scale", "lsq")}
    tau_l = Allocator(rex, "lsq").allocate(u).tau
    print(f"[thrusters] residual norms {res}; lsq X = {tau_l[0]:.1f} N, M = {tau_l[4]:.1f} N m")
    assert res["lsq"] < min(res["pinv-clip"], res["pinv-scale"])


def test_rexrov_single_axis_capabilities(rex):
    """pinv-scale: X 5533 Y 5299 Z 7710 K 3261 M 7380 N 5421; lsq the same except N 6286 (reference
    file), and lsq's capability is the linear programme's optimum (scipy linprog, independent)."""
    pinv = [saturation_capability(rex, j, "pinv-scale") for j in range(6)]
    lsq = [saturation_capability(rex, j, "lsq") for j in range(6)]
    print(f"\n[thrusters] rexrov capability pinv-scale {np.round(pinv, 1).tolist()}, lsq {np.round(lsq, 1).tolist()}")
    assert np.allclose(pinv, [5533, 5299, 7710, 3261, 7380, 5421], atol=1.0)
    assert np.allclose(lsq, [5533, 5299, 7710, 3261, 7380, 6286], atol=1.0)
    B = rex.matrix()
    for j in range(6):
        res = linprog(-B[j], A_eq=np.delete(B, j, 0), b_eq=np.zeros(5), bounds=list(zip(rex.f_min, rex.f_max)))
        assert lsq[j] == pytest.approx(-res.fun, rel=1e-6)


def test_asymmetric_limits_bluerov2():
    t = load_thrusters("bluerov2_heavy")
    up = saturation_capability(t, 2, "lsq", sign=-1.0)   # SNAME -Z: up
    down = saturation_capability(t, 2, "lsq", sign=+1.0)
    # four vertical thrusters (|column| 1 in Z): one direction 4 x 51.5 N, the other 4 x 40.2 N
    assert sorted([up, down]) == pytest.approx([4 * 40.2, 4 * 51.5], rel=1e-6)
    a = Allocator(t, "lsq").allocate((0, 0, 1e4, 0, 0, 0))
    assert all(-40.2 - 1e-9 <= f <= 51.5 + 1e-9 for f in a.f)
    assert a.saturated_fraction == pytest.approx(0.5)


def test_weighted_pseudo_inverse(rex):
    """B_W^+ = W^-1 B^T (B W^-1 B^T)^-1 (Fossen 2021 eq. (11.43)) for full-rank B."""
    w = np.array([1.0, 2.0, 3.0, 4.0, 1.0, 1.0, 5.0, 0.5])
    alloc = Allocator(rex, "pinv-clip", thruster_weights=w)
    B = rex.matrix()
    Wi = np.diag(1.0 / w)
    ref = Wi @ B.T @ np.linalg.inv(B @ Wi @ B.T)
    assert np.abs(alloc.B_pinv - ref).max() < 1e-12
    u = (300.0, -200.0, 500.0, 50.0, -80.0, 120.0)
    a = alloc.allocate(u)
    assert np.abs(np.array(a.tau) - u).max() < 1e-9
    # a higher weight makes that thruster work less than the unweighted solution does
    f_unw = np.linalg.pinv(B) @ u
    assert abs(a.f[6]) < abs(f_unw[6])


@pytest.mark.parametrize("T", (0.05, 0.1, 0.0))
def test_lag_step_response_is_exact(T):
    """From 0 with a unit command: f(t_k) = 1 - exp(-t_k/T), whatever the steps (exact discretisation)."""
    rng = np.random.default_rng(6)
    hs = rng.uniform(1e-4, 5e-3, 300)
    f, t = (0.0,), 0.0
    worst = 0.0
    for h in hs:
        f = lag_step(f, (1.0,), (lag_factor(h, T),))
        t += h     # test-side time (the core keeps no clock)
        expected = 1.0 - math.exp(-t / T) if T > 0 else 1.0
        worst = max(worst, abs(f[0] - expected))
    assert worst < 1e-13


def test_flat_roundtrip_and_padding(rex):
    flat = rex.to_flat(n_slots=10)
    assert flat["thruster9.f_max"] == 0.0 and flat["thruster9.X"] == 0.0
    t = thrusters_from_flat(flat, 10)
    a10 = Allocator(t, "lsq").allocate((9000.0, 0, 3000.0, 0, 0, 4000.0))
    a8 = Allocator(rex, "lsq").allocate((9000.0, 0, 3000.0, 0, 0, 4000.0))
    assert np.abs(np.array(a10.tau) - a8.tau).max() < 1e-6
    assert a10.f[8:] == (0.0, 0.0)
    assert a10.saturated_fraction == a8.saturated_fraction


def test_bad_input_messages(tmp_path):
    with pytest.raises(ThrusterError, match="allocation method must be one of pinv-clip, pinv-scale, lsq"):
        Allocator(load_thrusters("rexrov"), "qp")
    with pytest.raises(ThrusterError, match="'thruster1.f_max' must be a finite number >= 0 N, got -1"):
        ThrusterSet(name="x", B=((1.0, 0.0),) + ((0.0, 1.0),) * 5, f_max=(1.0, -1.0), f_min=(-1.0, -2.0),
                    time_constant=(0.0, 0.0))
    with pytest.raises(ThrusterError, match=r"'thruster7\.weight' must be a finite number > 0, got 0"):
        Allocator(load_thrusters("rexrov"), "lsq", thruster_weights=[1.0] * 7 + [0.0])
    p = tmp_path / "t.toml"
    p.write_text('f_max = 1.0\nf_min = -1.0\ntime_constant = 0.1\n[[thruster]]\nposition = [0, 0, 0]\n'
                 'axis = [1, 0, 0]\nmass = 3\n')
    with pytest.raises(ThrusterError, match=r"t.toml: unknown key\(s\) thruster\[0\].mass"):
        load_thrusters(p)
    with pytest.raises(ThrusterError, match="unknown thruster preset 'vortex'; available: bluerov2_heavy, rexrov"):
        load_thrusters("vortex")
    with pytest.raises(ThrusterError, match="'u' must be 6 finite numbers"):
        Allocator(load_thrusters("rexrov")).allocate([1.0, 2.0, float("nan"), 0, 0, 0])


def _least_norm_reference(B, u, lo, hi, w, eps=1e-9):
    """Independent tie-break: scipy's lsq_linear on min ||B f - u||^2 + eps s^2 ||W^1/2 f||^2 (s = ||B||_2), a
    regularisation large enough for its tolerance to resolve, whose solution tends to the least-norm optimal
    thrusts as eps -> 0 (error O(eps |f|))."""
    sq = np.sqrt(eps) * np.linalg.norm(B, 2)
    A = np.vstack([B, np.diag(sq * np.sqrt(w))])
    return lsq_linear(A, np.concatenate([u, np.zeros(len(w))]), bounds=(lo, hi), method="bvls", tol=1e-15).x


def test_lsq_issue_case_is_the_least_norm_whatever_the_history(rex):
    """1.2 x the heave capability: fresh, the four horizontal thrusters at 0 N; after another command they were
    at -2000 N each (a null-space pair cancelling, |f| 5657 N, 75 % saturated) although the wrench is the same."""
    cap = saturation_capability(rex, 2, "lsq")
    u = np.array([0.0, 0.0, 1.2 * cap, 0.0, 0.0, 0.0])
    fresh = Allocator(rex, "lsq").allocate(u)
    after = Allocator(rex, "lsq")
    after.allocate([3000.0, -1000.0, 2000.0, 500.0, -800.0, 1200.0])
    again = after.allocate(u)
    ref = _least_norm_reference(rex.matrix(), u, np.array(rex.f_min), np.array(rex.f_max), np.ones(8))
    for a in (fresh, again):
        f = np.array(a.f)
        assert np.linalg.norm(f) == pytest.approx(4000.0, abs=1e-3)      # 4 vertical thrusters at 2000 N
        assert np.abs(f[4:]).max() < 1e-3           # the horizontal ones only trim the matrix's rounding
        assert np.abs(f - ref).max() < 1e-4
        assert a.saturated_fraction == 0.5
    assert np.abs(np.array(fresh.f) - np.array(again.f)).max() < 1e-9


@pytest.mark.parametrize("preset", PRESETS)
@pytest.mark.parametrize("weights", (None, (1.0, 2.0, 0.5, 1.0, 3.0, 1.0, 1.0, 0.25)))
def test_lsq_tie_break_is_history_independent(preset, weights):
    """The same demand gives the same thrusts whatever came before (fresh, or after varied commands), and they
    are the least weighted norm among the optimal ones (scipy lsq_linear + SLSQP, independent)."""
    t = load_thrusters(preset)
    lo, hi, B = np.array(t.f_min), np.array(t.f_max), t.matrix()
    w = np.ones(t.n) if weights is None else np.array(weights)
    rng = np.random.default_rng(7)
    big = np.abs(hi).max()
    cap_z = saturation_capability(t, 2, "lsq")
    demands = [np.array([0.0, 0.0, 1.2 * cap_z, 0.0, 0.0, 0.0])] + _saturating_commands(t, 15, rng)
    histories = [[], [rng.normal(size=6) * big * 3.0], [rng.normal(size=6) * big * 6.0 for _ in range(3)],
                 [np.zeros(6), -demands[0]]]
    worst_hist = worst_ref = 0.0
    for u in demands:
        got = []
        for hist in histories:
            alloc = Allocator(t, "lsq", thruster_weights=weights)
            for v in hist:
                alloc.allocate(v)
            got.append(np.array(alloc.allocate(u).f))
        ref = _least_norm_reference(B, u, lo, hi, w)
        tau = B @ lsq_linear(B, u, bounds=(lo, hi), method="bvls", tol=1e-15).x
        worst_hist = max(worst_hist, max(np.abs(g - got[0]).max() for g in got))
        worst_ref = max(worst_ref, np.abs(got[0] - ref).max())
        assert np.abs(B @ got[0] - tau).max() < 1e-6                # the optimal wrench
    print(f"\n[thrusters] {preset} W = {weights}: max |f - f(fresh)| over histories {worst_hist:.3g} N, "
          f"max |f - scipy's regularised| {worst_ref:.3g} N")
    assert worst_hist < 1e-6
    assert worst_ref < 1e-3
