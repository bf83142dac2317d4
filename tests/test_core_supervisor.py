"""The approach-and-push supervisor (core/supervisor.py; docs/contact.md).

Independent expectations: the state machine's transitions counted sample by sample on synthetic
measurements (contact after exactly n_on samples above lam_on, none after n_on - 1; loss of contact after
exactly n_off samples below lam_off; the back-off ends at the standoff); the approach law's push against a
hand computation (u_X = -k_d_app M_hat_x v_cmd on a level vehicle at rest); the bumpless transfer: at the
switch the output equals that of a supervisor that never switches (the approach law alone), and after it
the difference to a fresh sliding PD fed the blended references (B1) is exp(-(t - t_s)/tau) times the
difference at the switch (B2); on the plant (unilateral wall, friction), a loss of the force signal makes
the vehicle back off to the standoff and approach again.
"""

import math

import numpy as np
import pytest

from subcontact.core.contact import Wall
from subcontact.core.control import GainError, Measurement, SlidingPD, SlidingPDGains
from subcontact.core.plant import Plant
from subcontact.core.reference import Profile, Reference
from subcontact.core.supervisor import APPROACH, BACK_OFF, PUSH, ApproachPush, ApproachPushGains, blend
from subcontact.oracle import run_loop

H = 5e-5
WALL = Wall(n=(1.0, 0.0, 0.0), d=2.0)
Q_WALL = (2.0, 0.0, 1.0, 0.0, math.radians(5.0), 0.0)    # on the wall
ZERO = (0.0,) * 6
Q_D = (2.0, 0.0, 1.5, 0.0, 0.0, 0.0)


def law(rexrov, **kw):
    return ApproachPush(ApproachPushGains(M_hat=rexrov.M_hat(), **kw), WALL)


def feed(sup, lams, q=Q_WALL, v=ZERO, state=None, t0=0.0):
    """Run the supervisor over the force samples ``lams`` (pose fixed); returns (modes, outputs, state)."""
    st = sup.initial_state() if state is None else state
    modes, outs = [], []
    k0 = st.k
    for i, lam in enumerate(lams):
        out, st = sup.output(st, t0 + (k0 + i) * H, Measurement(q, v, lam), Q_D, ZERO, 170.0)
        modes.append(st.mode)
        outs.append(out)
    return modes, outs, st


def test_contact_detected_after_exactly_n_on_samples(rexrov):
    sup = law(rexrov, lam_on=20.0, n_on=7)
    modes, _, _ = feed(sup, [25.0] * 6 + [10.0] + [25.0] * 6)
    assert all(m == APPROACH for m in modes)                 # twice 6 samples above: the count restarts
    modes, _, st = feed(sup, [0.0] * 3 + [25.0] * 7 + [25.0] * 3)
    assert modes[:9] == [APPROACH] * 9
    assert modes[9] == PUSH                                   # the 7th consecutive sample above lam_on
    assert all(m == PUSH for m in modes[9:])
    assert st.switches == 1
    assert st.t_s == pytest.approx(9 * H, abs=1e-15)
    assert st.lam_s == 25.0
    # equal to the threshold is not above it
    modes, _, _ = feed(sup, [20.0] * 30)
    assert all(m == APPROACH for m in modes)


def test_loss_of_contact_after_exactly_n_off_samples_then_back_off_to_standoff(rexrov):
    sup = law(rexrov, n_on=3, lam_off=5.0, n_off=10, standoff=0.1, settle_tol=0.01)
    modes, _, st = feed(sup, [100.0] * 3)
    assert modes[-1] == PUSH
    modes, _, st = feed(sup, [1.0] * 9 + [100.0] + [1.0] * 9, state=st)
    assert all(m == PUSH for m in modes)                      # 9 below, one above, 9 below: still in contact
    modes, outs, st = feed(sup, [1.0], state=st)
    assert modes == [BACK_OFF]
    q_back = tuple(st.q_hold)
    assert q_back == Q_WALL
    # backing off on the wall (varphi = 0): the normal command pulls away from it, -K_p (0 - 0.1) along +x:
    # u_X = k_p_app M_hat_x * standoff on a pitched vehicle's body x (J_v^-T maps q-space to body)
    assert outs[0].u[0] > 0.0
    # at the standoff, at rest: back to approach, holding the pose it is in
    q_off = (2.1,) + Q_WALL[1:]
    modes, _, st = feed(sup, [0.0], q=q_off, state=st)
    assert modes == [APPROACH]
    assert st.q_hold == q_off
    # still moving away at 2 cm/s: not settled
    sup2 = law(rexrov, n_on=3, lam_off=5.0, n_off=1, standoff=0.1, settle_tol=0.01)
    _, _, st2 = feed(sup2, [100.0] * 3 + [0.0])
    assert st2.mode == BACK_OFF
    modes, _, _ = feed(sup2, [0.0], q=(2.1, 0.0, 1.0, 0.0, 0.0, 0.0), v=(0.02, 0, 0, 0, 0, 0), state=st2)
    assert modes == [BACK_OFF]


def test_approach_pushes_towards_the_wall_at_the_commanded_speed(rexrov):
    g = ApproachPushGains(M_hat=rexrov.M_hat())
    sup = ApproachPush(g, WALL)
    level = (2.5, 0.0, 1.0, 0.0, 0.0, 0.0)
    _, outs, _ = feed(sup, [0.0], q=level)
    # at rest 0.5 m off: u_q,x = -k_d_app M_hat_x (0 - (-v_far)); the posture terms are zero (q = q_hold)
    assert outs[0].u[0] == pytest.approx(-g.k_d_app * rexrov.M_hat()[0] * g.v_far, rel=1e-12)
    assert all(abs(c) < 1e-9 for c in outs[0].u[1:])
    # the speed profile: v_far beyond d_slow, v_contact at the wall, linear in between
    assert g.approach_speed(0.5) == g.v_far
    assert g.approach_speed(0.0) == g.v_contact
    assert g.approach_speed(-1e-3) == g.v_contact
    assert g.approach_speed(0.5 * g.d_slow) == pytest.approx(0.5 * (g.v_far + g.v_contact), rel=1e-12)


def test_bumpless_transfer(rexrov):
    tau = 0.2
    sup = law(rexrov, n_on=5, tau_bumpless=tau, t_blend=2.0, t_force=0.25)
    never = law(rexrov, n_on=5, lam_on=100.0, tau_bumpless=tau)  # the approach law alone (lambda = 50 N)
    # a vehicle on the wall, moving slightly (the approach law's output is not trivial)
    v = (0.0, 0.001, -0.002, 0.0, 0.003, 0.0)
    lams = [50.0] * 40
    _, outs, st = feed(sup, lams, v=v)
    _, ref_outs, _ = feed(never, lams, v=v)
    k_s = 4                                                     # the 5th sample switches
    assert st.t_s == pytest.approx(k_s * H, abs=1e-15)
    for a, b in zip(outs[k_s].u, ref_outs[k_s].u):             # at t_s: the approach law's output exactly
        assert a == pytest.approx(b, rel=1e-12, abs=1e-9)
    # after t_s: the sliding PD of the blended references plus the decaying offset
    spd = SlidingPD(SlidingPDGains(M_hat=rexrov.M_hat()), WALL)
    sst = spd.initial_state()
    t_s = k_s * H
    off = None
    for k in range(k_s, len(lams)):
        t = k * H
        s = (t - t_s) / 2.0
        b = 10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5
        db = 30 * s ** 2 * (1 - s) ** 2 / 2.0
        q_ref = tuple(a + b * (c - a) for a, c in zip(Q_WALL, Q_D))
        qd_ref = tuple(db * (c - a) for a, c in zip(Q_WALL, Q_D))
        sF = (t - t_s) / 0.25
        bF = 10 * sF ** 3 - 15 * sF ** 4 + 6 * sF ** 5
        o, sst = spd.output(sst, t, Measurement(Q_WALL, v, lams[k]), q_ref, qd_ref, 50.0 + bF * (170.0 - 50.0))
        diff = np.array(outs[k].u) - np.array(o.u)
        if off is None:
            off = diff
            assert np.max(np.abs(off)) > 1.0                    # there is an offset to hide
        np.testing.assert_allclose(diff, off * math.exp(-(t - t_s) / tau), rtol=1e-9, atol=1e-9)
    # continuity to a stated tolerance: no sample-to-sample step beyond 1 N / 1 N m over the switch
    U = np.array([o.u for o in outs])
    assert np.max(np.abs(np.diff(U, axis=0))) < 1.0


def test_blend_is_a_quintic_smooth_step():
    for s in (0.0, 0.1, 0.5, 0.9, 1.0):
        b, db = blend(s)
        assert b == pytest.approx(10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5, abs=1e-14)
        assert db == pytest.approx(30 * s ** 2 * (1 - s) ** 2, abs=1e-14)
    assert blend(-1.0) == (0.0, 0.0) and blend(2.0) == (1.0, 0.0)


@pytest.mark.parametrize("kw, word", [({"n_on": 0}, "n_on"), ({"n_off": 2.5}, "n_off"),
                                      ({"lam_off": 30.0}, "lam_off"), ({"v_far": 0.01}, "v_far"),
                                      ({"t_blend": 0.0}, "t_blend"), ({"beta": -1.0}, "beta")])
def test_invalid_gains_are_named(rexrov, kw, word):
    with pytest.raises(GainError, match=word):
        ApproachPushGains(M_hat=rexrov.M_hat(), **kw)


def test_state_round_trips_through_json(rexrov):
    import json
    sup = law(rexrov, n_on=3)
    _, _, st = feed(sup, [100.0] * 10)
    again = type(st).from_dict(json.loads(json.dumps(st.to_dict())))
    assert again == st


class ForceDropout:
    """The supervisor with its force signal read as 0 from t_drop (a failed or lost contact)."""

    def __init__(self, inner, t_drop):
        self.inner, self.t_drop, self.modes = inner, t_drop, []

    def initial_state(self):
        return self.inner.initial_state()

    def output(self, state, t, meas, q_d, qd_d, lam_d):
        if t >= self.t_drop:
            meas = Measurement(meas.q, meas.v, 0.0)
        out, st = self.inner.output(state, t, meas, q_d, qd_d, lam_d)
        self.modes.append(st.mode)
        return out, st


def test_back_off_on_the_plant_goes_to_the_standoff_and_approaches_again(rexrov):
    """Unilateral rigid wall with friction; the vehicle starts 5 mm off it moving towards it at 2 cm/s,
    touches, pushes; from 0.5 s its force signal reads 0: it backs off to 3 cm and approaches again
    (k_p_app raised to make it quick)."""
    h = 1e-4
    plant = Plant(rexrov, Wall(n=(1.0, 0.0, 0.0), d=2.0, mode="unilateral", mu_s=0.3, mu_d=0.3))
    sup = ForceDropout(law(rexrov, n_on=10, n_off=20, standoff=0.03, k_p_app=25.0, k_d_app=10.0,
                           settle_tol=0.01), t_drop=0.5)
    ref = Reference(q=tuple(Profile(value=c) for c in Q_D), lam=Profile(value=170.0))
    x0 = (2.005, 0.0, 1.0, 0.0, 0.0, 0.0, -0.02) + (0.0,) * 5
    res = run_loop(plant, sup, ref, x0, 0.0, 1.6, h)
    modes = np.array(sup.modes)
    t = res["time"]
    changes = [(round(float(t[i + 1]), 4), int(modes[i + 1])) for i in np.flatnonzero(np.diff(modes))]
    kinds = [m for _, m in changes]
    assert kinds[:3] == [PUSH, BACK_OFF, APPROACH], changes
    t_back = changes[1][0]
    assert t_back == pytest.approx(0.5 + 19 * h, abs=0.5 * h)   # the n_off-th sample after the dropout
    i_app = int(np.flatnonzero(modes == APPROACH)[-1]) if kinds[2] == APPROACH else None
    i2 = int(np.searchsorted(t, changes[2][0]))
    phi = res["varphi"]
    assert phi[i2] == pytest.approx(0.03, abs=0.0101)          # it turned back at the standoff
    assert np.all(res["lambda"] >= 0.0)
    assert i_app is not None


def test_contact_threshold_must_be_below_the_approach_push(bluerov):
    """At the wall the approach law pushes with k_d_app M_hat_x v_contact (RexROV 211 N; BlueROV2 Heavy 1.6 N):
    the default lam_on = 20 N would never see BlueROV2's contact, and is refused with the number; a scenario
    names the key."""
    push = 4.0 * bluerov.M_hat()[0] * 0.02
    with pytest.raises(GainError, match=rf"lam_on' = 20 N would never detect the contact.*{push:.4g} N"):
        ApproachPush(ApproachPushGains(M_hat=bluerov.M_hat()), WALL)
    ApproachPush(ApproachPushGains(M_hat=bluerov.M_hat(), lam_on=0.5, lam_off=0.2), WALL)
    from subcontact.scenario import ScenarioError, load_scenario, with_overrides
    from pathlib import Path
    scen = Path(__file__).resolve().parent.parent / "scenarios" / "approach_and_push.toml"
    with pytest.raises(ScenarioError, match=r"runs\[0\]\.gains: 'lam_on'"):
        with_overrides(load_scenario(scen), {"vehicle.preset": "bluerov2_heavy"})
