"""The cost of a communication step of a Python FMU through our FMI 3.0 layer (subcontact.python_fmi3) against
the same slave through our FMI 2.0 layer, in one run on one machine.

    .venv/bin/python benchmarks/python_fmi3.py [--n N] [--repeat R] [--host [--callgrind]]

Builds the Python FMUs of the plant and the sliding-PD controller twice (`build --python`, `build --python
--fmi 3`) into a temporary directory and calls each FMU's C functions through ctypes (fmpy's bindings, the
same ctypes cost for both versions), us per step, median of R runs of N steps:

* ``plant``: set u (6 values), doStep (h = 50 us), get q (6 values): fmi2SetReal / fmi2DoStep / fmi2GetReal
  against fmi3SetFloat64 / fmi3DoStep / fmi3GetFloat64 on the arrays u[6], q[6];
* ``controller``: the sliding PD sampled at every step: FMI 2.0 set the 20 inputs, get u, doStep; FMI 3.0 its
  clock's activation (fmi3EnterEventMode, fmi3SetClock, set the inputs q, v, lambda, q_d, q_dot_d, lambda_d,
  fmi3UpdateDiscreteStates, get u, fmi3EnterStepMode) and fmi3DoStep.

* ``native_loop_<python|standalone>_fmi<2|3>`` (``--host``): the paper loop (reference, sliding PD, plant;
  scenarios/paper_setpoint.toml) in the C hosts of the tests (tests/native/host.c for FMI 2.0, host3.c for FMI
  3.0 with the controller on its clock at every step; no Python in the host: our layer starts it), of the Python
  FMUs and, as the hosts' own baseline, of the standalone ones, us per communication step of the whole loop:
  (wall time of a 4200-step run - that of a 200-step run) / 4000, median of R; with ``--callgrind`` also the
  instructions per step the same way (valgrind's callgrind: independent of the load).

Prints one JSON object. Nothing is asserted; figures vary with the machine's load: compare ratios of one run.
"""

from __future__ import annotations

import argparse
import ctypes
import json
import statistics
import tempfile
import time
from pathlib import Path

H = 5e-5
PLANT_U = (-300.0, 0.0, 500.0, 0.0, -50.0, 0.0)


def _builds(out: Path) -> dict:
    from subcontact.build import FMUS, build_fmu, source_digest
    from subcontact.python_fmi3 import build_python3
    digest = source_digest()
    got = {}
    for d in FMUS:
        if d.model in ("SubmarinePlant", "SlidingPDController"):
            got[(d.model, 2)] = build_fmu(d, out / "fmi2", digest)
            got[(d.model, 3)] = build_python3(d, out / "fmi3", digest)
    return got


def _slave(path: Path, fmi: int, tmp: Path, clocked: bool = False):
    from fmpy import extract, read_model_description
    md = read_model_description(str(path))
    unzip = extract(str(path), unzipdir=str(tmp / f"{path.stem}{fmi}"))
    if fmi == 2:
        from fmpy.fmi2 import FMU2Slave
        s = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName=path.stem)
        s.instantiate()
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
    else:
        from fmpy.fmi3 import FMU3Slave
        s = FMU3Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName=path.stem)
        s.instantiate(eventModeUsed=clocked)
        s.enterInitializationMode(startTime=0.0)
        s.exitInitializationMode()       # a clocked FMU is then in event mode: the first activation is at t0
    return s, {v.name: v.valueReference for v in md.modelVariables}


def _plant(s, vr, fmi: int, n: int) -> float:
    d6 = ctypes.c_double * 6
    u, q = d6(*PLANT_U), d6()
    if fmi == 2:
        vu = (ctypes.c_uint * 6)(*[vr[f"u.{c}"] for c in "XYZKMN"])
        vq = (ctypes.c_uint * 6)(*[vr[f"q.{c}"] for c in ("x", "y", "z", "phi", "theta", "psi")])
        set_, step, get = s.fmi2SetReal, s.fmi2DoStep, s.fmi2GetReal
        t0 = time.perf_counter()
        for k in range(n):
            set_(s.component, vu, 6, u)
            step(s.component, k * H, H, 1)
            get(s.component, vq, 6, q)
        return (time.perf_counter() - t0) / n * 1e6
    vu, vq = (ctypes.c_uint * 1)(vr["u"]), (ctypes.c_uint * 1)(vr["q"])
    set_, step, get = s.fmi3SetFloat64, s.fmi3DoStep, s.fmi3GetFloat64
    b, tl = ctypes.c_bool(), ctypes.c_double()
    rb, rt = ctypes.byref(b), ctypes.byref(tl)
    t0 = time.perf_counter()
    for k in range(n):
        set_(s.component, vu, 1, u, 6)
        step(s.component, k * H, H, True, rb, rb, rb, rt)
        get(s.component, vq, 1, q, 6)
    return (time.perf_counter() - t0) / n * 1e6


_CTRL_IN = ("q", "v", "lambda", "q_d", "q_dot_d", "lambda_d")


def _controller(s, vr, fmi: int, n: int) -> float:
    from subcontact.fmu_glue.specs import Q_NAMES, V_NAMES
    vals = [2.0, 0.0, 1.0, 0.0, 0.0, 0.0] + [0.0] * 6 + [10.0] + [2.0, 0.0, 1.5, 0.0, 0.0, 0.0] + [0.0] * 6 + [170.0]
    inp = (ctypes.c_double * 26)(*vals)
    out = (ctypes.c_double * 6)()
    if fmi == 2:
        names = ([f"q.{c}" for c in Q_NAMES] + [f"v.{c}" for c in V_NAMES] + ["lambda"] + [f"q_d.{c}" for c in Q_NAMES]
                 + [f"q_dot_d.{c}" for c in Q_NAMES] + ["lambda_d"])
        vi = (ctypes.c_uint * 26)(*[vr[x] for x in names])
        vu = (ctypes.c_uint * 6)(*[vr[f"u.{c}"] for c in "XYZKMN"])
        set_, step, get = s.fmi2SetReal, s.fmi2DoStep, s.fmi2GetReal
        t0 = time.perf_counter()
        for k in range(n):
            set_(s.component, vi, 26, inp)
            get(s.component, vu, 6, out)
            step(s.component, k * H, H, 1)
        return (time.perf_counter() - t0) / n * 1e6
    vi = (ctypes.c_uint * 6)(*[vr[x] for x in _CTRL_IN])
    vu = (ctypes.c_uint * 1)(vr["u"])
    clock = (ctypes.c_uint * 1)(vr["sample"])
    on = (ctypes.c_bool * 1)(True)
    b, tl = ctypes.c_bool(), ctypes.c_double()
    rb, rt = ctypes.byref(b), ctypes.byref(tl)
    c = s.component
    t0 = time.perf_counter()
    for k in range(n):
        if k:
            s.fmi3EnterEventMode(c)
        s.fmi3SetClock(c, clock, 1, on)
        s.fmi3SetFloat64(c, vi, 6, inp, 26)
        s.fmi3UpdateDiscreteStates(c, rb, rb, rb, rb, rb, rt)
        s.fmi3GetFloat64(c, vu, 1, out, 6)
        s.fmi3EnterStepMode(c)
        s.fmi3DoStep(c, k * H, H, True, rb, rb, rb, rt)
    return (time.perf_counter() - t0) / n * 1e6


def _host_cost(host: Path, plan: Path, t: Path, repeat: int, callgrind: bool) -> tuple:
    """(median wall time s, instructions or None) of one host run of a plan."""
    import os
    import subprocess
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON") and k != "LD_PRELOAD"}
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        r = subprocess.run([str(host), "run", str(plan), str(t / "out.csv")], capture_output=True, text=True, env=env,
                           timeout=600)
        times.append(time.perf_counter() - t0)
        if r.returncode != 0:
            raise RuntimeError(r.stderr[-1000:])
    ir = None
    if callgrind:
        cg = t / f"{plan.stem}.callgrind"
        subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={cg}", str(host), "run", str(plan),
                        str(t / "out.csv")], capture_output=True, text=True, env=env, timeout=3600, check=True)
        ir = int(next(ln for ln in cg.read_text().splitlines() if ln.startswith("summary:")).split()[1])
    return statistics.median(times), ir


def _native_loop(t: Path, repeat: int, callgrind: bool) -> dict:
    import sys
    from dataclasses import replace
    root = Path(__file__).resolve().parent.parent
    sys.path[:0] = [str(root / "tests"), str(root / "tests" / "native")]
    from fmi3_builds import build_fmi2_standalone, build_fmi3, compile_host3, write_plan3
    from plan import compile_host, write_plan

    from subcontact.build import FMUS, build_fmu, source_digest
    from subcontact.python_fmi3 import build_python3
    from subcontact.runner import closed_loop
    from subcontact.scenario import load_scenario
    digest = source_digest()
    models = ("SubmarinePlant", "SlidingPDController", "ReferenceGenerator")
    for d in FMUS:
        if d.model in models:
            build_fmu(d, t / "python2", digest)
            build_python3(d, t / "python3", digest)
    build_fmi2_standalone(t / "standalone2", models)
    build_fmi3(t / "standalone3", models)
    scen = load_scenario(root / "scenarios" / "paper_setpoint.toml")
    run = next(r for r in scen.runs if r.name == "sliding_pd")
    hosts = {2: compile_host(t), 3: compile_host3(t)}
    out = {}
    for kind in ("python", "standalone"):
        inst2, con, record = closed_loop(scen, run, t / f"{kind}2")
        inst3 = [replace(i, fmu=t / f"{kind}3" / Path(i.fmu).name, start_values=dict(i.start_values)) for i in inst2]
        for fmi in (2, 3):
            cost = {}
            for n in (200, 4200):
                plan = t / f"plan_{kind}{fmi}_{n}.txt"
                if fmi == 2:
                    write_plan(plan, inst2, con, record, scen.start, scen.step, n, t / plan.stem, scen.algorithm)
                else:
                    write_plan3(plan, inst3, con, record, scen.start, scen.step, n, t / plan.stem)
                cost[n] = _host_cost(hosts[fmi], plan, t, repeat, callgrind)
            key = f"native_loop_{kind}_fmi{fmi}"
            out[key] = round((cost[4200][0] - cost[200][0]) / 4000 * 1e6, 3)
            if callgrind:
                out[key + "_instructions"] = round((cost[4200][1] - cost[200][1]) / 4000)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=20000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--host", action="store_true", help="also the paper loop in the native C hosts")
    ap.add_argument("--callgrind", action="store_true", help="with --host: also instructions per step (valgrind)")
    a = ap.parse_args()
    res = {"n": a.n, "repeat": a.repeat, "unit": "us per step (median)"}
    with tempfile.TemporaryDirectory(prefix="bench-python-fmi3-") as tmp:
        t = Path(tmp)
        fmus = _builds(t)
        for key, model, fn in (("plant", "SubmarinePlant", _plant), ("controller", "SlidingPDController", _controller)):
            for fmi in (2, 3):
                times = []
                for r in range(a.repeat):
                    s, vr = _slave(fmus[(model, fmi)], fmi, t / f"r{r}", clocked=fmi == 3 and key == "controller")
                    times.append(fn(s, vr, fmi, a.n))
                    s.terminate()
                    s.freeInstance()
                res[f"{key}_fmi{fmi}"] = round(statistics.median(times), 3)
            res[f"{key}_ratio_fmi3_over_fmi2"] = round(res[f"{key}_fmi3"] / res[f"{key}_fmi2"], 3)
        if a.host:
            res.update(_native_loop(t, a.repeat, a.callgrind))
    print(json.dumps(res))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
