"""Benchmarks (partial suite of issue 6): microseconds per communication step, median and spread.

Measured here: (b) the paper set-point co-simulation through the fmpy master (reference + sliding PD +
plant FMUs), (c) the plant stepper alone and the sliding-PD law alone (core, no FMI), (e) the
monolithic reference loop. Not yet: (a) the no-work FMU floor, (a0) two trivial FMUs, (d) libcosim.
Writes benchmarks/results.json. ``--short`` runs tiny sizes (CI proves it works; no timing is asserted).
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import tempfile
import time
from pathlib import Path

from subcontact.core.contact import Wall
from subcontact.core.control import Measurement, SlidingPD, SlidingPDGains
from subcontact.core.plant import Plant
from subcontact.core.reference import Profile, Reference
from subcontact.core.vehicle import load_vehicle
from subcontact.cosim.master import Master
from subcontact.loop import run_loop
from subcontact.runner import closed_loop, ensure_fmus
from subcontact.scenario import load_scenario

H = 5e-5
ROOT = Path(__file__).resolve().parent.parent


def _median(fn, n_steps, repeats):
    vals = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        vals.append((time.perf_counter() - t) / n_steps * 1e6)
    return {"median_us": statistics.median(vals), "min_us": min(vals), "max_us": max(vals), "repeats": repeats,
            "steps": n_steps}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--short", action="store_true", help="tiny sizes, only to prove the benchmark runs")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results.json"))
    a = ap.parse_args(argv)
    n = 200 if a.short else 20000
    rep = 2 if a.short else 5
    veh = load_vehicle("rexrov")
    wall = Wall()
    plant = Plant(veh, wall)
    law = SlidingPD(SlidingPDGains(M_hat=veh.M_hat()), wall)
    x0 = (2.0, 0.0, 1.0, 0.0, math.radians(5.0), 0.0) + (0.0,) * 6
    ref = Reference(q=(Profile(value=2.0), Profile(), Profile(value=1.5), Profile(), Profile(), Profile()),
                    lam=Profile(value=170.0))
    u = (-170.0, 0.0, 500.0, 0.0, -50.0, 0.0)
    res = {}

    def plant_only():
        x = x0
        for _ in range(n):
            x = plant.step(x, u, H)
    res["c_plant_step"] = _median(plant_only, n, rep)

    def law_only():
        st = law.initial_state()
        m = Measurement(x0[:6], x0[6:], 100.0)
        for k in range(n):
            _, st = law.output(st, k * H, m, (2.0, 0.0, 1.5, 0.0, 0.0, 0.0), (0.0,) * 6, 170.0)
    res["c_sliding_pd_law"] = _median(law_only, n, rep)
    res["e_reference_loop"] = _median(lambda: run_loop(plant, law, ref, x0, 0.0, n * H, H), n, rep)
    scen = load_scenario(ROOT / "scenarios" / "paper_setpoint.toml")
    fmu_dir = ensure_fmus()
    inst, con, rec = closed_loop(scen, scen.runs[0], fmu_dir)

    def cosim():
        Master(inst, con, rec).run(0.0, n * H, H, decimation=20)
    res["b_cosim_master"] = _median(cosim, n, rep)
    res["real_time_factor_b"] = H * 1e6 / res["b_cosim_master"]["median_us"]
    Path(a.out).write_text(json.dumps(res, indent=2) + "\n")
    print(f"{'measurement':<22} {'median us/step':>15} {'min':>9} {'max':>9}")
    for k, v in res.items():
        if isinstance(v, dict):
            print(f"{k:<22} {v['median_us']:>15.1f} {v['min_us']:>9.1f} {v['max_us']:>9.1f}")
    print(f"real-time factor of (b) at h = {H} s: {res['real_time_factor_b']:.2f}")
    print(f"ratio (b)/(e): {res['b_cosim_master']['median_us'] / res['e_reference_loop']['median_us']:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
