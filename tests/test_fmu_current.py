"""The plant FMU's Gauss-Markov current: the knot interpolation of core/current.py at absolute time. A state
taken between two knots and restored (get/set and serialized, into another instance) continues as the
uninterrupted run, which is the core's plant fed the same current; the co-simulation equals the monolithic
loop (subcontact.oracle.run_loop) with the varying current."""

from __future__ import annotations

import numpy as np
from conftest_fmu import H, Q, THETA0, U, V, Slave, core_law, loop_connections, paper_core, rel_err  # noqa: F401

#: a free vehicle in a Gauss-Markov current with knots every 13 ms (the run crosses several)
CURRENT = {"current.n": 0.2, "current.e": -0.1, "current.d": 0.0, "current.tau": 0.5, "current.sigma": 0.3,
           "current.seed": 7, "current.interval": 0.013}
START = {"wall.mode": 2, "q0.z": 5.0} | CURRENT
STEP = 1e-3
OUT = [f"q.{n}" for n in Q] + [f"v.{n}" for n in V]


def _run(slave, k0, n):
    rows = []
    for k in range(k0, k0 + n):
        slave.fmu.doStep(currentCommunicationPoint=k * STEP, communicationStepSize=STEP)
        rows.append(slave.get(OUT))
    return rows


def _core(n):
    """The core plant stepped as the FMU steps it: the current linear over each step, from V(t) to V(t + h)."""
    from subcontact.core.contact import Wall
    from subcontact.core.current import Current, GaussMarkovCurrent
    from subcontact.core.plant import Plant
    from subcontact.core.vehicle import load_vehicle
    cur = Current(velocity=(0.2, -0.1, 0.0), tau=0.5, sigma=0.3, seed=7, interval=0.013)
    plant = Plant(load_vehicle("rexrov"), Wall(mode="none"), current=cur)
    gm = GaussMarkovCurrent(cur)
    x = (2.0, 0.0, 5.0) + (0.0,) * 9
    rows = []
    for k in range(n):
        V0, V1 = gm.value_at(k * STEP), gm.value_at(k * STEP + STEP)
        env = plant.environment(None, V0, accel=[(b - a) / STEP for a, b in zip(V0, V1)])
        x = plant.step(x, (0.0,) * 6, STEP, env)
        rows.append(x)
    return np.array(rows)


def test_a_state_between_knots_continues_as_the_uninterrupted_run(fmus):
    s = Slave(fmus, "SubmarinePlant", name="gm_state").instantiate().setup(START)
    other = Slave(fmus, "SubmarinePlant", name="gm_state2").instantiate().setup()
    try:
        before = _run(s, 0, 20)                          # t = 20 ms: between the knots at 13 and 26 ms
        state = s.fmu.getFMUstate()
        blob = bytes(s.fmu.serializeFMUstate(state))
        first = _run(s, 20, 40)                          # crosses the knots at 26, 39, 52 ms
        s.fmu.setFMUstate(state)
        s.fmu.freeFMUstate(state)
        assert _run(s, 20, 40) == first
        st = other.fmu.deSerializeFMUstate(blob)
        other.fmu.setFMUstate(st)
        other.fmu.freeFMUstate(st)
        assert _run(other, 20, 40) == first
    finally:
        s.free()
        other.free()
    core = _core(60)
    fmu = np.array(before + first)
    assert rel_err(fmu[:, 6:9], core[:, 6:9]) <= 1e-12
    assert rel_err(fmu, core[:, :12]) <= 1e-12
    assert np.ptp(fmu[:, 6]) > 1e-3                      # the varying current moved the vehicle


def test_a_gauss_markov_current_in_cosimulation_equals_the_core_loop(fmus):
    """The paper set-point co-simulation in a varying current (knots every 10 ms) equals run_loop (before:
    run_loop held the current's mean, and the plant FMU drew one sample per communication step)."""
    from subcontact.core.current import Current
    from subcontact.core.plant import Plant
    from subcontact.cosim.master import Connection, Instance, Master
    from subcontact.oracle import run_loop

    t_end = 0.1
    cur = Current(velocity=(0.1, 0.0, 0.0), tau=2.0, sigma=0.1, seed=3, interval=0.01)
    start = {"q0.theta": THETA0, "current.n": 0.1, "current.tau": 2.0, "current.sigma": 0.1, "current.seed": 3,
             "current.interval": 0.01}
    inst = [Instance("ref", fmus.path["ReferenceGenerator"]), Instance("ctrl", fmus.path["SlidingPDController"]),
            Instance("plant", fmus.path["SubmarinePlant"], start)]
    con = [Connection(a, b, delayed=(a == "plant.lambda")) for a, b in loop_connections()]
    rec = ([(f"q.{n}", f"plant.q.{n}") for n in Q] + [(f"v.{n}", f"plant.v.{n}") for n in V]
           + [("lambda", "plant.lambda")] + [(f"u.{n}", f"ctrl.u.{n}") for n in U])
    res = Master(inst, con, rec).run(0.0, t_end, H)
    veh, wall, ref, x0 = paper_core()
    loop = run_loop(Plant(veh, wall, current=cur), core_law("SlidingPDController", veh, wall), ref, x0, 0.0,
                    t_end, H)
    for c in [f"q.{n}" for n in Q] + [f"v.{n}" for n in V] + ["lambda"] + [f"u.{n}" for n in U]:
        assert rel_err(res[c], loop[c]) <= 1e-9, c
    mean = run_loop(Plant(veh, wall, current=Current(velocity=(0.1, 0.0, 0.0))),
                    core_law("SlidingPDController", veh, wall), ref, x0, 0.0, t_end, H)
    assert rel_err(loop["lambda"], mean["lambda"]) > 1e-6       # the variation acts
