"""Closed loop reference -> controller -> plant with the fmpy master (subcontact.cosim.master) equals the
monolithic reference loop (subcontact.oracle.run_loop) built from the core objects, number for number."""

from __future__ import annotations

import numpy as np
import pytest
from conftest_fmu import (CONTROLLERS, H, Q, THETA0, U, V, core_law, loop_connections,  # noqa: F401
                          paper_core, rel_err)

T_END = 0.1
COMPARED = [f"q.{n}" for n in Q] + [f"v.{n}" for n in V] + ["lambda"] + [f"u.{n}" for n in U]


def _master_run(fmus, controller, algorithm):
    from subcontact.cosim.master import Connection, Instance, Master
    inst = [Instance("ref", fmus.path["ReferenceGenerator"]),
            Instance("ctrl", fmus.path[controller]),
            Instance("plant", fmus.path["SubmarinePlant"], {"q0.theta": THETA0})]
    # the loop u -> lambda -> u is torn where the default system tears it (systems/paper_loop.toml)
    con = [Connection(a, b, delayed=(a == "plant.lambda")) for a, b in loop_connections()]
    rec = ([(f"q.{n}", f"plant.q.{n}") for n in Q] + [(f"v.{n}", f"plant.v.{n}") for n in V]
           + [("lambda", "plant.lambda")] + [(f"u.{n}", f"ctrl.u.{n}") for n in U])
    warnings = []
    res = Master(inst, con, rec, algorithm=algorithm, warn=warnings.append).run(0.0, T_END, H)
    return res, warnings


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("controller", CONTROLLERS)
def test_master_equals_reference_loop(fmus, controller, algorithm):
    from subcontact.core.plant import Plant
    from subcontact.oracle import run_loop

    res, warnings = _master_run(fmus, controller, algorithm)
    assert warnings == [], warnings
    veh, wall, ref, x0 = paper_core()
    loop = run_loop(Plant(veh, wall), core_law(controller, veh, wall), ref, x0, 0.0, T_END, H,
                    algorithm=algorithm)
    n = int(round(T_END / H)) + 1
    assert res.data.shape[0] == n == loop.data.shape[0]
    assert np.array_equal(res["time"], loop["time"])
    errs = {c: rel_err(res[c], loop[c]) for c in COMPARED}
    bad = {c: e for c, e in errs.items() if not e <= 1e-9}
    assert not bad, bad
    # the loop really moved (not a trivially constant comparison)
    assert np.ptp(loop["lambda"]) > 10.0 and np.ptp(loop["q.theta"]) > 1e-3
    assert np.max(np.abs(res["q.x"] - 2.0)) < 1e-9     # on the wall throughout


def test_reference_step_on_the_master_grid(fmus):
    """A step at t0 = 0.07 s (1400 h) must appear at the same sample as in run_loop (t = t0 + k h)."""
    from subcontact.core.reference import Profile
    from subcontact.cosim.master import Instance, Master

    t_step, t_end = 0.07, 0.0702
    res = Master([Instance("ref", fmus.path["ReferenceGenerator"],
                           {"ref.x.kind": 1, "ref.x.t0": t_step, "ref.x.amplitude": 1.0})],
                 [], [("q_d.x", "ref.q_d.x")]).run(0.0, t_end, H)
    prof = Profile(kind="step", value=2.0, amplitude=1.0, t0=t_step)
    expected = np.array([prof.evaluate(0.0 + k * H)[0] for k in range(len(res["time"]))])
    assert np.array_equal(res["q_d.x"], expected), np.flatnonzero(res["q_d.x"] != expected)
