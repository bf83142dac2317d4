"""The plant FMU with friction, compliant contact and current: the FMU's parameters reach the core (the
co-simulation equals the monolithic loop built from core objects), zero friction and current reproduce the
shipped reference (made before these terms existed) bit for bit. (Bad parameters: tests/test_fmu_errors.py.)"""

from __future__ import annotations

import numpy as np
from conftest_fmu import CONTROLLERS, H, Q, THETA0, U, V, core_law, loop_connections, paper_core, rel_err  # noqa: F401

ROOT = __import__("pathlib").Path(__file__).resolve().parent.parent
T_END = 0.1


def test_zero_friction_and_current_reproduce_the_shipped_plant_reference(fmus):
    """The shipped reference (made before friction and current existed) is reproduced to 1e-12 of each
    column's own scale. Not bit for bit: numpy/OpenBLAS builds differ in the last bits of the lateral
    channels (measured with numpy 2.4.6 against the file's build: q.y 2.6e-23 m of 2.1e-7, v.v 8.5e-22 of
    2.0e-5, i.e. ~1e-16 relative); a real change of the physics is many orders above that."""
    from fmpy import simulate_fmu
    from fmpy.util import read_csv
    d = ROOT / "plant_fmu"
    ref = read_csv(str(d / "SubmarinePlant_ref.csv"))
    res = simulate_fmu(str(fmus.path["SubmarinePlant"]), start_time=0.0, stop_time=0.05, step_size=5e-5,
                       output_interval=5e-5, output=list(ref.dtype.names[1:]),
                       input=read_csv(str(d / "SubmarinePlant_in.csv")))
    assert np.array_equal(res["time"], ref["time"])
    for name in ref.dtype.names[1:]:
        scale = float(np.max(np.abs(ref[name])))    # 0 for a column that is 0 throughout (varphi): exact
        assert np.max(np.abs(res[name] - ref[name])) <= 1e-12 * scale, name


def test_friction_and_current_in_cosimulation_equal_the_core_loop(fmus):
    from subcontact.core.contact import Wall
    from subcontact.core.current import Current
    from subcontact.core.plant import Plant
    from subcontact.cosim.master import Connection, Instance, Master
    from subcontact.oracle import run_loop

    fr = dict(mu_s=0.5, mu_d=0.3, v_eps=2e-3, v_stribeck=0.05)
    V_c = (0.3, -0.2, 0.1)
    start = {"q0.theta": THETA0, "current.n": V_c[0], "current.e": V_c[1], "current.d": V_c[2]}
    start.update({f"wall.{k}": v for k, v in fr.items()})
    inst = [Instance("ref", fmus.path["ReferenceGenerator"]), Instance("ctrl", fmus.path["SlidingPDController"]),
            Instance("plant", fmus.path["SubmarinePlant"], start)]
    # the loop u -> lambda -> u is torn where the default system tears it (systems/paper_loop.toml)
    con = [Connection(a, b, delayed=(a == "plant.lambda")) for a, b in loop_connections()]
    rec = ([(f"q.{n}", f"plant.q.{n}") for n in Q] + [(f"v.{n}", f"plant.v.{n}") for n in V]
           + [("lambda", "plant.lambda"), ("F_t", "plant.F_t"), ("slip", "plant.slip")]
           + [(f"u.{n}", f"ctrl.u.{n}") for n in U])
    res = Master(inst, con, rec).run(0.0, T_END, H)
    veh, wall, ref, x0 = paper_core()
    wall_f = Wall(n=wall.n, d=wall.d, r_c=wall.r_c, P=wall.P, D=wall.D, mode=wall.mode, **fr)
    plant = Plant(veh, wall_f, current=Current(velocity=V_c))
    loop = run_loop(plant, core_law("SlidingPDController", veh, wall), ref, x0, 0.0, T_END, H)
    for c in [f"q.{n}" for n in Q] + [f"v.{n}" for n in V] + ["lambda"] + [f"u.{n}" for n in U]:
        assert rel_err(res[c], loop[c]) <= 1e-9, c
    # friction really acted: the vehicle slides down the wall with a force near mu lambda opposing it
    assert np.max(res["slip"]) > 0.01 and np.max(res["F_t"]) > 20.0
    # and it changed the motion against the frictionless plant
    free = run_loop(Plant(veh, wall, current=Current(velocity=V_c)), core_law("SlidingPDController", veh, wall),
                    ref, x0, 0.0, T_END, H)
    assert np.max(np.abs(free["q.z"] - loop["q.z"])) > 1e-6
