"""The sliding PD's force loop on a compliant wall (core/stability.compliant_force_loop; docs/contact.md).

Independent expectation: the 6-DOF plant (Hunt-Crossley wall, n = 1, started at rest pressed with 170 N)
under the sampled sliding PD at the paper's gains and step. The linearised one-degree-of-freedom cubic
predicts a stable loop for k = 1e7 N/m and an unstable one for k = 1e8 N/m, with the frequency and the
growth rate of its complex pair; the simulation shows both (frequency within 3 %, growth within 15 %).
"""

import math

import numpy as np
import pytest
from scipy.signal import find_peaks

from subcontact.core.contact import V0_MIN, Wall, restitution_alpha
from subcontact.core.control import SlidingPD, SlidingPDGains
from subcontact.core.plant import Plant
from subcontact.core.reference import Profile, Reference
from subcontact.core.stability import compliant_force_loop, force_loop_gain, hunt_crossley_linearised
from subcontact.core.vehicle import load_vehicle
from subcontact.oracle import run_loop

H = 5e-5
LAM = 170.0
E = 0.5


def predicted(veh, k):
    gains = SlidingPDGains(M_hat=veh.M_hat())
    q = (2.0, 0.0, 1.0, 0.0, 0.0, 0.0)
    G = force_loop_gain(gains, veh, Wall(), q)
    a = np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    m = 1.0 / (a @ np.linalg.solve(veh.M_v(), a))
    chi = restitution_alpha(E) / V0_MIN                 # the plant's damping of a contact that starts at rest
    k_lin, c = hunt_crossley_linearised(k, 1.0, chi, LAM)
    return compliant_force_loop(G, m, k_lin, c, d_h=abs(veh.damping_linear[0]))


def simulate(veh, k, t_end):
    wall = Wall(n=(1.0, 0.0, 0.0), d=2.0, mode="compliant", k=k, exponent=1.0, restitution=E)
    x0 = (2.0 - LAM / k, 0.0, 1.0, 0.0, 0.0, 0.0) + (0.0,) * 6
    ref = Reference(q=(Profile(value=2.0), Profile(), Profile(value=1.0), Profile(), Profile(), Profile()),
                    lam=Profile(value=LAM))
    return run_loop(Plant(veh, wall), SlidingPD(SlidingPDGains(M_hat=veh.M_hat()), Wall()), ref, x0, 0.0, t_end, H)


def test_hunt_crossley_linearisation():
    k_lin, c = hunt_crossley_linearised(2e6, 1.5, 50.0, 170.0)
    delta0 = (170.0 / 2e6) ** (1 / 1.5)
    # numerical derivative of k delta^n at delta0, and d lambda / d delta_dot = k delta0^n chi
    dd = 1e-6 * delta0
    assert k_lin == pytest.approx(2e6 * ((delta0 + dd) ** 1.5 - (delta0 - dd) ** 1.5) / (2 * dd), rel=1e-8)
    assert c == pytest.approx(2e6 * delta0 ** 1.5 * 50.0, rel=1e-12)


def test_stiff_compliant_wall_is_unstable_as_predicted():
    veh = load_vehicle("rexrov")
    L = predicted(veh, 1e8)
    assert not L.stable and L.margin < 0.5
    pair = max(L.roots, key=lambda r: r.real)
    res = simulate(veh, 1e8, 0.04)
    t, e = res["time"], res["lambda"] - LAM
    p, _ = find_peaks(np.abs(e))
    p = p[(t[p] > 0.004) & (np.abs(e[p]) < 100.0)]       # the linear regime, before the contact is lost
    period = 2.0 * float(np.mean(np.diff(t[p])))          # |e| peaks twice per period
    assert 2.0 * math.pi / period == pytest.approx(abs(pair.imag), rel=0.03)
    growth = float(np.polyfit(t[p], np.log(np.abs(e[p])), 1)[0])
    assert growth == pytest.approx(pair.real, rel=0.15)


def test_softer_compliant_wall_is_stable_as_predicted():
    veh = load_vehicle("rexrov")
    L = predicted(veh, 1e7)
    assert L.stable and L.margin > 2.0
    res = simulate(veh, 1e7, 0.3)
    t, e = res["time"], np.abs(res["lambda"] - LAM)
    assert np.all(res["lambda"] > 0.0)
    late, mid = e[t >= 0.2], e[(t >= 0.1) & (t < 0.2)]
    assert late.max() < 0.1 and late.max() < mid.max()


def _scenario(stiffness, controller="sliding_pd", allow=False, x0=2.0):
    from subcontact.api import scenario_from_dict
    d = {"scenario": {"name": "cl"}, "experiment": {"stop": 0.1, "step": 5e-5, "allow_unstable_step": allow},
         "wall": {"mode": "compliant", "stiffness": stiffness, "exponent": 1.0, "restitution": E},
         "initial": {"position": [x0, 0.0, 1.0]},
         "reference": {"lambda": {"kind": "constant", "value": LAM}},
         "runs": [{"controller": controller}]}
    return scenario_from_dict(d)


def test_scenario_refuses_a_compliant_wall_the_sliding_pd_cannot_push_on():
    """The load-time check uses the same linearisation as the tests above: k = 1e8 N/m is refused with the
    margin and the way out in the message, k = 1e7 N/m loads; allow_unstable_step lets one study it; the
    approach_push controller's contact speed (2 cm/s) makes the wall far less damped: 1e7 is refused for it."""
    from subcontact.scenario import ScenarioError
    with pytest.raises(ScenarioError, match=r"wall.stiffness: run 'sliding_pd'.*compliant wall is unstable.*margin 0\.2"):
        _scenario(1e8)
    assert _scenario(1e7).wall.k == 1e7
    assert _scenario(1e8, allow=True).allow_unstable_step
    with pytest.raises(ScenarioError, match=r"approach_push.*unilateral"):
        _scenario(1e7, controller="approach_push", x0=2.5)
    assert _scenario(1e4, controller="approach_push", x0=2.5).runs[0].controller == "approach_push"
