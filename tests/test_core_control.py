"""Controllers (issue item 9): sliding PD eqs. (20)-(35) recomputed independently; PD; gain validation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from subcontact.core.contact import J_varphi_normalized, Wall
from subcontact.core.control import (PD, ControllerState, GainError, Measurement, PDGains, SlidingPD,
                                     SlidingPDGains)

TILTED = dict(n=(1.0, 0.3, -0.2), d=1.5, r_c=(0.4, -0.2, 0.3))
TIMES = [0.0, 1e-3, 2.5e-3, 4e-3, 4.5e-3, 7e-3]      # non-uniform sampling on purpose


def _history(seed, n=len(TIMES)):
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        q = np.array([2.0, 0.0, 1.0, 0.0, math.radians(5), 0.0]) + rng.normal(scale=0.05, size=6)
        v = rng.normal(scale=0.1, size=6)
        lam = 170.0 + rng.normal(scale=30.0)
        out.append((q, v, lam))
    return out


def _reference(t):
    q_d = np.array([2.0, 0.0, 1.0 + 0.5 * math.sin(2 * math.pi * t / 5), 0.0, 0.0, 0.0])
    qd_d = np.array([0.0, 0.0, 0.5 * 2 * math.pi / 5 * math.cos(2 * math.pi * t / 5), 0.0, 0.0, 0.0])
    return q_d, qd_d, 170.0 + 10.0 * t


def _sgn(x):
    return np.sign(x)


def _paper_sliding_pd(gains, J_of_q, hist, indep):
    """Eqs. (24)-(35), discretised with right-rectangle integrals (zero at t0), written from the paper."""
    Kd = gains.k_d * np.asarray(gains.M_hat)
    S_F = I_F = 0.0
    I_p = np.zeros(6)
    S_p0 = None
    outs = []
    for k, (t, (q, v, lam)) in enumerate(zip(TIMES, hist)):
        q_d, qd_d, lam_d = _reference(t)
        Jv = indep.J_v(q)
        qdot = np.linalg.solve(Jv, v)
        S_p = (qdot - qd_d) + gains.sigma * (q - q_d)                              # (24)
        if k == 0:
            S_p0 = S_p.copy()
        S_dp = S_p0 * math.exp(-gains.alpha * (t - TIMES[0]))                      # (25)
        S_qp = S_p - S_dp                                                          # (26)
        dt = 0.0 if k == 0 else t - TIMES[k - 1]
        S_F += dt * (lam - lam_d)                                                  # (27)
        S_qF = S_F - 0.0 * math.exp(-gains.eta * (t - TIMES[0]))                  # (28)-(29), S_F(t0)=0
        I_p += dt * _sgn(S_qp)
        I_F += dt * _sgn(S_qF)
        S_vp = S_qp + gains.gamma1 * I_p                                           # (32)
        S_vF = S_qF + gains.gamma2 * I_F                                           # (33)
        J = np.asarray(J_of_q(q))
        Q = np.eye(6) - np.outer(J, J)                                             # (20)
        u_q = (-Kd * (Q @ S_vp - gains.beta * J * S_vF) + J * (-lam_d + S_F)
               + gains.gamma2 * J * (math.tanh(gains.mu * S_qF) + gains.eta * I_F))   # (34)
        u = np.linalg.solve(Jv.T, u_q)                                             # (35)
        outs.append(dict(u=u, u_q=u_q, S_qp=S_qp, S_qF=S_qF, S_vF=S_vF, J=J, Q=Q, S_vp=S_vp,
                         f=-lam_d + S_F + gains.gamma2 * (math.tanh(gains.mu * S_qF) + gains.eta * I_F)))
    return outs


def _run(ctrl, hist):
    state = ctrl.initial_state()
    outs = []
    for t, (q, v, lam) in zip(TIMES, hist):
        q_d, qd_d, lam_d = _reference(t)
        out, state = ctrl.output(state, t, Measurement(tuple(q), tuple(v), lam), tuple(q_d), tuple(qd_d), lam_d)
        outs.append(out)
    return outs, state


@pytest.mark.parametrize("wall_kind", ["paper", "tilted"])
def test_sliding_pd_matches_paper_equations(rexrov, indep, wall_kind):
    wall = Wall() if wall_kind == "paper" else Wall(**TILTED)
    gains = SlidingPDGains(M_hat=rexrov.M_hat())
    hist = _history(1)
    got, state = _run(SlidingPD(gains, wall), hist)
    exp = _paper_sliding_pd(gains, lambda q: J_varphi_normalized(wall, q), hist, indep)
    # paper: S_qp(t0) = 0 and S_qF(t0) = 0 at the first sample
    assert np.all(np.array(got[0].S_qp) == 0.0) and got[0].S_qF == 0.0
    for g, e in zip(got, exp):
        np.testing.assert_allclose(g.S_qp, e["S_qp"], rtol=1e-12, atol=1e-14)
        assert g.S_qF == pytest.approx(e["S_qF"], rel=1e-12, abs=1e-15)
        np.testing.assert_allclose(g.u_q, e["u_q"], rtol=1e-10, atol=1e-8)
        np.testing.assert_allclose(g.u, e["u"], rtol=1e-10, atol=1e-8)
    # later samples are non-trivial
    assert np.abs(got[-1].S_qp).max() > 1e-3 and abs(got[-1].S_qF) > 1e-3
    assert state.k == len(TIMES) and state.t0 == TIMES[0] and state.t_prev == TIMES[-1]
    # the force-subspace part of u_q: with s = Q S_vp - beta J^T S_vF,  J s = -beta S_vF  since J Q = 0
    Kd = np.asarray(gains.K_d)
    for g, e in zip(got, exp):
        J = e["J"]
        np.testing.assert_allclose(J @ e["Q"], 0.0, atol=1e-15)
        s = (J * e["f"] - np.asarray(g.u_q)) / Kd
        assert J @ s == pytest.approx(-gains.beta * e["S_vF"], rel=1e-9, abs=1e-12)


def test_orthogonal_split_paper_wall(rexrov):
    """Wall normal e_x: the normal component of u_q sees only the force loop, the tangential only posture."""
    wall = Wall()
    gains = SlidingPDGains(M_hat=rexrov.M_hat())
    ctrl = SlidingPD(gains, wall)
    h1, h2 = _history(1), _history(2)
    # same lambda history, different posture history
    mixed_pos = [(q2, v2, l1) for (q1, v1, l1), (q2, v2, l2) in zip(h1, h2)]
    # same posture history, different lambda history
    mixed_lam = [(q1, v1, l2) for (q1, v1, l1), (q2, v2, l2) in zip(h1, h2)]
    a, _ = _run(ctrl, h1)
    b, _ = _run(ctrl, mixed_pos)
    c, _ = _run(ctrl, mixed_lam)
    for oa, ob, oc in zip(a, b, c):
        assert oa.u_q[0] == ob.u_q[0]                          # (K_d Q S_vp)_x = K_dx (Q S_vp)_x = 0
        assert oa.u_q[1:] == oc.u_q[1:]                        # J^T(...) has no tangential component
    assert any(oa.u_q[0] != oc.u_q[0] for oa, oc in zip(a, c))
    assert any(oa.u_q[1:] != ob.u_q[1:] for oa, ob in zip(a, b))


def test_projector_tilted_wall(indep):
    wall = Wall(**TILTED)
    rng = np.random.default_rng(9)
    for _ in range(20):
        q = np.concatenate([rng.uniform(-2, 2, 3), rng.uniform(-1, 1, 3)])
        J = np.asarray(J_varphi_normalized(wall, q))
        Q = np.eye(6) - np.outer(J, J)
        S = rng.normal(size=6)
        assert J @ (Q @ S) == pytest.approx(0.0, abs=1e-14)
        np.testing.assert_allclose(Q @ Q, Q, atol=1e-14)
        assert np.linalg.matrix_rank(Q) == 5                    # rank n - r (Sec. 3.1)


def test_pd_hand_computed(rexrov, indep):
    gains = PDGains(M_hat=rexrov.M_hat())
    pd = PD(gains)
    q = np.array([2.0, 0.1, 1.2, 0.05, 0.1, -0.2])
    v = np.array([0.01, -0.02, 0.3, 0.02, -0.05, 0.01])
    q_d = np.array([2.0, 0.0, 1.5, 0.0, 0.0, 0.0])
    qd_d = np.array([0.0, 0.0, 0.1, 0.0, 0.0, 0.0])
    out, st = pd.output(pd.initial_state(), 0.0, Measurement(tuple(q), tuple(v), 12.0),
                        tuple(q_d), tuple(qd_d), 170.0)
    Mh = np.asarray(rexrov.M_hat())
    qdot = np.linalg.solve(indep.J_v(q), v)
    u_q = -100.0 * Mh * (q - q_d) - 20.0 * Mh * (qdot - qd_d)
    u = np.linalg.solve(indep.J_v(q).T, u_q)
    np.testing.assert_allclose(out.u_q, u_q, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(out.u, u, rtol=1e-12, atol=1e-9)
    assert np.all(np.array(out.S_qp) == 0.0) and out.S_qF == 0.0
    # second sample: PD reports S_F = int lambda~ as its S_qF diagnostic
    out2, _ = pd.output(st, 0.01, Measurement(tuple(q), tuple(v), 12.0), tuple(q_d), tuple(qd_d), 170.0)
    assert out2.S_qF == pytest.approx(0.01 * (12.0 - 170.0), rel=1e-14)


def test_controller_state_roundtrip():
    s = ControllerState(k=3, t0=0.1, t_prev=0.4, S_p0=(1, 2, 3, 4, 5, 6), S_F=0.5, I_p=(0.1,) * 6, I_F=-0.2)
    assert ControllerState.from_dict(s.to_dict()) == s


@pytest.mark.parametrize(
    "cls, kwargs, name",
    [
        (SlidingPDGains, dict(beta=-0.1), "'beta'"),
        (SlidingPDGains, dict(gamma1=-1.0), "'gamma1'"),
        (SlidingPDGains, dict(gamma2=-1.0), "'gamma2'"),
        (SlidingPDGains, dict(k_d=-200.0), "'k_d'"),
        (SlidingPDGains, dict(alpha=0.0), "'alpha'"),
        (SlidingPDGains, dict(sigma=-5.0), "'sigma'"),
        (SlidingPDGains, dict(eta=float("nan")), "'eta'"),
        (SlidingPDGains, dict(mu=0.0), "'mu'"),
        (PDGains, dict(k_p=-100.0), "'k_p'"),
        (PDGains, dict(k_d=-1.0), "'k_d'"),
    ],
)
def test_gain_validation(rexrov, cls, kwargs, name):
    with pytest.raises(GainError) as exc:
        cls(M_hat=rexrov.M_hat(), **kwargs)
    assert name in str(exc.value)


def test_gain_validation_M_hat(rexrov):
    Mh = list(rexrov.M_hat())
    Mh[1] = -1.0
    with pytest.raises(GainError, match=r"M_hat\[2\]"):
        SlidingPDGains(M_hat=tuple(Mh))
    with pytest.raises(GainError, match="M_hat"):
        PDGains(M_hat=(1.0,) * 5)
