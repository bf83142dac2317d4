"""Plant.step alone (the in-process core: the C kernel through its Cython binding), the paper's plant
(scenarios/paper_setpoint.toml: RexROV on the wall, bilateral, h = 5e-5 s), the benchmark's input
(benchmarks/run.py, c_plant_step), and the C kernel's own cost (sc_plant_step on the same state, called in a
loop from C through PlantModel.do_step's path minus Python: not separable here, so the Python-call overhead is
measured instead with a no-work call of the binding).

    .venv/bin/python benchmarks/plant_step.py [--old-core DIR] [-n N] [--repeat R]

--old-core DIR: also time a previous core: DIR holds a package ``oldsc`` with that core's kinematics,
dynamics, contact, plant, vehicle, current, errors, textfile modules (e.g. compiled with Cython as the FMUs
did), for the before/after figures of docs/architecture.md. Prints microseconds per step (median, min of
the repeats)."""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _time(fn, n, rep):
    out = []
    for _ in range(rep):
        t0 = time.perf_counter()
        fn(n)
        out.append((time.perf_counter() - t0) / n * 1e6)
    return statistics.median(out), min(out)


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--old-core")
    ap.add_argument("-n", type=int, default=20000)
    ap.add_argument("--repeat", type=int, default=7)
    a = ap.parse_args(argv)
    from subcontact.scenario import load_scenario
    from subcontact.core.plant import Plant
    scen = load_scenario(ROOT / "scenarios" / "paper_setpoint.toml")
    h = scen.step
    x0 = tuple(scen.q0) + tuple(scen.v0)
    u = (-170.0, 0.0, 500.0, 0.0, -50.0, 0.0)
    plants = {"c_kernel": Plant(scen.vehicle, scen.wall)}
    if a.old_core:
        sys.path.insert(0, a.old_core)
        import oldsc.contact as oc
        import oldsc.plant as op
        import oldsc.vehicle as ov
        w = scen.wall
        plants["old_core"] = op.Plant(ov.load_vehicle(scen.vehicle.name) if scen.vehicle.name in ov.preset_names()
                                      else scen.vehicle,
                                      oc.Wall(n=w.n, d=w.d, r_c=w.r_c, P=w.P, D=w.D, mode=w.mode))
        print("old core compiled:", op.__file__.endswith(".so"))

    rows = {}
    for name, plant in plants.items():
        def run(n, plant=plant):
            x = x0
            for _ in range(n):
                x = plant.step(x, u, h)
        rows[name + " Plant.step"] = _time(run, a.n, a.repeat)
        if hasattr(plant, "kernel"):
            k, E = plant.kernel, plant.default_env

            def raw(n):
                x = x0
                for _ in range(n):
                    x = k.step(E, x, u, h)
            rows[name + " kernel.step (no Python wrapper)"] = _time(raw, a.n, a.repeat)

            def overhead(n):
                for _ in range(n):
                    k.constraint_error(x0)
            rows[name + " binding call, no stepping (constraint_error)"] = _time(overhead, a.n, a.repeat)
    for k, (med, mn) in rows.items():
        print(f"{k:55s} {med:7.3f} us  (min {mn:.3f})")
    if "old_core Plant.step" in rows:
        print(f"ratio c_kernel / old_core Plant.step: {rows['c_kernel Plant.step'][0] / rows['old_core Plant.step'][0]:.3f}")


if __name__ == "__main__":
    main()
