"""Benchmark suite: microseconds per communication step, median and spread, one run, one machine.

Measurements (benchmarks/README.md explains each one):

  a0  two trivial FMUs (one input, one output each, wired both ways), our master: the scale of one FMU
  a   the floor: the paper loop's three-FMU topology with the same variables and connections, built with
      pythonfmu on the same shared glue, whose steps do no work, our master
  a_lists  the floor again, stepped by a plain fmpy loop with list-building getReal/setReal calls
      (what our master's preallocated ctypes arrays buy)
  b   the paper set-point co-simulation (reference + sliding PD + plant FMUs), our master with its default
      step loop (the compiled one: cosim/_executor.py); b_cosim_compiled / b_cosim_python force each loop
  b_realistic  scenarios/realistic_setpoint.toml, each run (five FMUs: reference and controller at 1 kHz,
      thrusters and plant at the 50 us base step, sensors at 1 ms), our master: us per base step, and its
      real-time factor; ``--only b_realistic`` runs this entry alone
  c   the plant stepper alone and the sliding-PD law alone (core, no FMI)
  d   the FMUs and step of (b) in libcosim (libcosimpy); d_floor: the floor FMUs of (a) in libcosim
  e   the monolithic reference loop (core, no FMI)
  d_ecos  the FMUs and step of (b) in ecos (ecospy, from the scenario's SSP)
  native  ns per fmi2GetReal / fmi2SetReal / fmi2DoStep call of each FMU in a native C host
      (tests/native/host.c; this thread's CPU time, median of 5), beside a call of a no-op C function
  ctypes  us per call (this thread's CPU time) from Python through ctypes as our master calls (fmi2GetReal of 1 value,
      fmi2SetReal of 1 value, the ReferenceGenerator's fmi2DoStep) beside fmi2GetReal with nvr = 0,
      which returns before any Python runs: ctypes' own cost for the same call

Per-step costs of the masters are the stepping loop only (the master's wall_time; libcosim: the timed
``step(n)`` after initialization), not instantiation. Prints a table with ratios and writes
benchmarks/results.json. ``--short`` runs tiny sizes (CI proves it works; nothing is asserted on timing).
``--only KEY[,KEY]`` runs a selection; ``--repeat N`` runs it N times and reports medians of the run medians.
"""

from __future__ import annotations

import argparse
import atexit
import json
import math
import os
import platform
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

try:
    import subcontact  # noqa: F401
except ModuleNotFoundError:  # a Python without the package: the venv is not active
    sys.exit(f"{Path(__file__).name}: subcontact is not installed for {sys.executable}; from the checkout run "
             f".venv/bin/python benchmarks/{Path(__file__).name} (or: make venv first)")
from subcontact.build import FmuDef, build_fmu, private_package_name, source_digest
from subcontact.core.control import Measurement, SlidingPD
from subcontact.core.plant import Plant
from subcontact.cosim.master import Connection, Instance, Master
from subcontact.oracle import run_loop
from subcontact.runner import closed_loop, ensure_fmus
from subcontact.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent
SCENARIO = ROOT / "scenarios" / "paper_setpoint.toml"
REALISTIC = ROOT / "scenarios" / "realistic_setpoint.toml"

#: floor FMUs of (a) and (a0): model identifier -> shell (relative to the repository root)
FLOOR_FMUS = {
    "FloorReference": "benchmarks/floor_fmus/floor_reference.py",
    "FloorController": "benchmarks/floor_fmus/floor_controller.py",
    "FloorPlant": "benchmarks/floor_fmus/floor_plant.py",
    "Trivial": "benchmarks/floor_fmus/trivial.py",
}
#: the real FMU of each instance of the paper loop -> its floor twin
FLOOR_OF = {"ReferenceGenerator": "FloorReference", "SlidingPDController": "FloorController",
            "PDController": "FloorController", "SubmarinePlant": "FloorPlant"}


def _stats(vals, n_steps):
    return {"median_us": statistics.median(vals), "min_us": min(vals), "max_us": max(vals),
            "spread_us": max(vals) - min(vals), "repeats": len(vals), "steps": n_steps}


def timed(fn, n_steps, repeats):
    """fn() runs n_steps steps; returns stats of the wall time per step (us)."""
    vals = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        vals.append((time.perf_counter() - t) / n_steps * 1e6)
    return _stats(vals, n_steps)


def self_timed(fn, n_steps, repeats):
    """fn() runs n_steps steps and returns the seconds its stepping loop took."""
    return _stats([fn() / n_steps * 1e6 for _ in range(repeats)], n_steps)


def core_objects(scen, run, pkg):
    """(Plant, SlidingPD, Measurement) of the scenario, from the pure package (pkg None) or a compiled one."""
    if pkg is None:
        return Plant(scen.vehicle, scen.wall), SlidingPD(run.gains, scen.wall), Measurement
    import importlib
    c = {m: importlib.import_module(f"{pkg.__name__}.core.{m}") for m in ("contact", "control", "plant", "vehicle")}
    w = scen.wall
    wall = c["contact"].Wall(n=w.n, d=w.d, r_c=w.r_c, P=w.P, D=w.D, mode=w.mode)
    veh = c["vehicle"].vehicle_from_flat(scen.vehicle.to_flat(), name=scen.vehicle.name)
    g = run.gains
    gains = c["control"].SlidingPDGains(**{f: getattr(g, f) for f in g.__dataclass_fields__})
    return c["plant"].Plant(veh, wall), c["control"].SlidingPD(gains, wall), c["control"].Measurement


def realistic_entries(fmu_dir: Path, n: int, repeats: int) -> tuple[dict, dict]:
    """(b_realistic): per run of the realistic scenario, the stepping loop's us per base step over n base
    steps (rounded up to a whole number of the slowest component's steps), and the real-time factor."""
    from subcontact.runner import run_system
    scen = load_scenario(REALISTIC)
    h = scen.step
    res, rtf = {}, {}
    for run in scen.runs:
        rs = run_system(scen, run, fmu_dir)
        period = math.lcm(*(i.step_multiple for i in rs.instances))
        n_run = -(-n // period) * period

        def once(rs=rs, n_run=n_run):
            m = Master(rs.instances, rs.connections, rs.record, algorithm=scen.algorithm, warn=lambda _msg: None,
                       allow_unconnected=rs.allow_unconnected)
            return m.run(scen.start, scen.start + n_run * h, h, decimation=scen.decimation).wall_time

        key = f"b_realistic.{run.name}"
        res[key] = self_timed(once, n_run, repeats)
        rtf[key] = h * 1e6 / res[key]["median_us"]
    return res, rtf


def build_floor_fmus(out_dir: Path) -> dict[str, Path]:
    """Build the floor FMUs with pythonfmu (same builder and bundled glue as the real FMUs)."""
    digest = source_digest()
    return {m: build_fmu(FmuDef(m, s), out_dir, digest) for m, s in FLOOR_FMUS.items()}


def floor_loop(instances, floor_paths):
    """The paper loop's instances with every FMU replaced by its no-work twin (same start values)."""
    return [Instance(i.name, floor_paths[FLOOR_OF[Path(i.fmu).stem]], dict(i.start_values)) for i in instances]


def trivial_pair(floor_paths):
    inst = [Instance("a", floor_paths["Trivial"]), Instance("b", floor_paths["Trivial"])]
    con = [Connection("a.y", "b.u"), Connection("b.y", "a.u")]
    rec = [("a.y", "a.y"), ("b.y", "b.y")]
    return inst, con, rec


def master_seconds(inst, con, rec, n, h, decimation):
    return Master(inst, con, rec).run(0.0, n * h, h, decimation=decimation).wall_time


def fmpy_list_loop_seconds(inst, con, n, h):
    """Gauss-Seidel like our master, but with fmpy's list API: one getReal(list) per instance for its
    connected outputs, one setReal(list) for its inputs, doStep; lists built on every call."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    slaves, vrs, dirs = {}, {}, []
    try:
        for i in inst:
            md = read_model_description(str(i.fmu))
            ud = extract(str(i.fmu))
            dirs.append(ud)
            s = FMU2Slave(guid=md.guid, unzipDirectory=ud, modelIdentifier=md.coSimulation.modelIdentifier,
                          instanceName=i.name)
            s.instantiate(loggingOn=False)
            s.setupExperiment(startTime=0.0)
            s.enterInitializationMode()
            s.exitInitializationMode()
            slaves[i.name] = s
            vrs[i.name] = {v.name: v.valueReference for v in md.modelVariables}
        outs = {i.name: [] for i in inst}
        ins = {i.name: ([], []) for i in inst}        # (src (instance, index in its outputs), dst vr)
        for c in con:
            si, sv = c.split("src")
            di, dv = c.split("dst")
            if sv not in outs[si]:
                outs[si].append(sv)
            ins[di][0].append((si, outs[si].index(sv)))
            ins[di][1].append(vrs[di][dv])
        out_vrs = {k: [vrs[k][v] for v in names] for k, names in outs.items()}
        order = [i.name for i in inst]
        t0 = time.perf_counter()
        for k in range(n):
            t = k * h
            got = {}
            for name in order:
                srcs, dst_vrs = ins[name]
                for si, _ in srcs:
                    if si not in got:
                        got[si] = slaves[si].getReal(out_vrs[si])
                if dst_vrs:
                    slaves[name].setReal(dst_vrs, [got[si][j] for si, j in srcs])
                if name not in got and out_vrs[name]:
                    got[name] = slaves[name].getReal(out_vrs[name])
            for name in order:
                slaves[name].doStep(t, h)
        return time.perf_counter() - t0
    finally:
        import shutil
        for s in slaves.values():
            s.terminate()
            s.freeInstance()
        for d in dirs:
            shutil.rmtree(d, ignore_errors=True)


def libcosim_seconds(inst, con, n, h):
    """The same instances, connections and start values in libcosim (fixed-step, Jacobi); times step(n)
    after a first step that runs the initialization."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.WARNING)
    step_ns = int(round(h * 1e9))
    ex = CosimExecution.from_step_size(step_size=step_ns)
    idx, var = {}, {}
    for i in inst:
        idx[i.name] = ex.add_local_slave(CosimLocalSlave(fmu_path=str(i.fmu), instance_name=i.name))
        if idx[i.name] < 0:
            raise RuntimeError(f"libcosim could not load {i.fmu}")
        var[i.name] = {v.name.decode(): v for v in ex.slave_variables(idx[i.name])}
    for c in con:
        si, sv = c.split("src")
        di, dv = c.split("dst")
        if ex.connect_real_variables(idx[si], var[si][sv].reference, idx[di], var[di][dv].reference) != 0:
            raise RuntimeError(f"libcosim: cannot connect {c.src} -> {c.dst}")
    from fmpy import read_model_description
    for i in inst:
        types = {v.name: v.type for v in read_model_description(str(i.fmu)).modelVariables}
        for name, val in i.start_values.items():
            v = var[i.name][name]
            if types[name] == "Integer":
                ok = ex.integer_initial_value(idx[i.name], v.reference, int(val))
            else:
                ok = ex.real_initial_value(idx[i.name], v.reference, float(val))
            if not ok:
                raise RuntimeError(f"libcosim: cannot set {i.name}.{name} = {val!r}")
    if not ex.step(1):
        raise RuntimeError("libcosim: initialization failed")
    t0 = time.perf_counter()
    if not ex.step(n):
        raise RuntimeError("libcosim: step failed")
    return time.perf_counter() - t0


def libcosim_in_subprocess(inst, con, n, h, repeats):
    """libcosim_seconds per repeat, each in a fresh process: libcosim and fmpy loading the same pythonfmu
    FMUs in one process can corrupt the heap at interpreter exit (seen once here), and a fresh process
    also keeps each measurement independent of the others."""
    import subprocess
    job = json.dumps({"inst": [[i.name, str(i.fmu), i.start_values] for i in inst],
                      "con": [[c.src, c.dst] for c in con], "n": n, "h": h})
    out = []
    for _ in range(repeats):
        r = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--libcosim-worker"], input=job,
                           capture_output=True, text=True, timeout=600)
        lines = [ln for ln in r.stdout.splitlines() if ln.startswith("SECONDS ")]
        if not lines:
            raise RuntimeError(f"libcosim worker failed (exit {r.returncode}): {r.stderr.strip()[-2000:]}")
        out.append(float(lines[-1].split()[1]))
    return out


def _libcosim_worker():
    job = json.loads(sys.stdin.read())
    inst = [Instance(name, Path(fmu), sv) for name, fmu, sv in job["inst"]]
    con = [Connection(a, b) for a, b in job["con"]]
    print(f"SECONDS {libcosim_seconds(inst, con, job['n'], job['h']):.9f}", flush=True)
    return 0


def ecos_seconds(scen, run_name: str, fmu_dir: Path, n: int, tmp: Path) -> float:
    """The paper loop in ecos from the scenario's SSP (Jacobi): times step(n) after init and one step."""
    from subcontact.crosscheck import _preload_tbb
    from subcontact.ssp import export_ssp
    ssp = export_ssp(scen, tmp / f"{scen.name}.ssp", run=run_name, fmu_dir=fmu_dir)
    _preload_tbb()
    from ecospy import EcosSimulation
    from ecospy.lib import EcosLib
    EcosLib.set_log_level("warn")
    sim = EcosSimulation(ssp_path=str(ssp), step_size=scen.step)
    try:
        if not sim.init(parameter_set=scen.name):
            raise RuntimeError("ecos: init failed")
        sim.step(1)
        t0 = time.perf_counter()
        sim.step(n)
        return time.perf_counter() - t0
    finally:
        sim.terminate()


def ecos_in_subprocess(n, repeats):
    import subprocess
    out = []
    for _ in range(repeats):
        r = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--ecos-worker", str(n)],
                           capture_output=True, text=True, timeout=600)
        lines = [ln for ln in r.stdout.splitlines() if ln.startswith("SECONDS ")]
        if not lines:
            raise RuntimeError(f"ecos worker failed (exit {r.returncode}): {r.stderr.strip()[-2000:]}")
        out.append(float(lines[-1].split()[1]))
    return out


def _ecos_worker(n: int):
    scen = load_scenario(SCENARIO)
    with tempfile.TemporaryDirectory(prefix="subcontact-bench-ecos-") as tmp:
        print(f"SECONDS {ecos_seconds(scen, scen.runs[0].name, ensure_fmus(), n, Path(tmp)):.9f}", flush=True)
    return 0


def native_calls(fmu_dir: Path, n: int, env_extra=None) -> dict:
    """ns per FMI call of each FMU of the paper loop in the native C host (tests/native/host.c)."""
    import subprocess
    sys.path.insert(0, str(ROOT / "tests" / "native"))
    from plan import compile_host, paper_plan
    with tempfile.TemporaryDirectory(prefix="subcontact-bench-host-") as tmp:
        host = compile_host(Path(tmp))
        paper_plan(SCENARIO, None, fmu_dir, Path(tmp) / "plan.txt", 0.001, Path(tmp) / "unzipped")
        env = {k: v for k, v in os.environ.items() if k not in ("LD_PRELOAD", "PYTHONPATH", "PYTHONHOME")}
        env.update(env_extra or {})
        r = subprocess.run([str(host), "bench", str(Path(tmp) / "plan.txt"), str(n)], capture_output=True,
                           text=True, timeout=900, env=env)
        if r.returncode != 0:
            raise RuntimeError(f"native host bench failed (exit {r.returncode}): {r.stderr.strip()[-2000:]}")
    out = {}
    for line in r.stdout.splitlines():
        name, call, ns = line.split("\t")
        out[f"{name} {call}" if call != "-" else name] = float(ns)
    return out


def ctypes_calls(fmu_dir: Path, n: int, repeats: int) -> dict:
    """us per call through ctypes (our master's raw calls): getReal(1), setReal(1), doStep, and
    fmi2GetReal with nvr = 0 (the same ctypes call, returning before any Python: ctypes' own cost)."""
    from ctypes import c_double, c_uint
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    res = {}
    for model, var in (("SubmarinePlant", "u.X"), ("ReferenceGenerator", None)):
        fmu = str(fmu_dir / f"{model}.fmu")
        md = read_model_description(fmu)
        ud = extract(fmu)
        try:
            s = FMU2Slave(guid=md.guid, unzipDirectory=ud, modelIdentifier=model, instanceName=f"ctypes_{model}")
            s.instantiate(loggingOn=False)
            s.setupExperiment(startTime=0.0)
            s.enterInitializationMode()
            s.exitInitializationMode()
            f, comp = s._functions, s.component
            out_vr = next(v.valueReference for v in md.modelVariables if v.causality == "output")
            vr, buf = (c_uint * 1)(out_vr), (c_double * 1)()
            get, setr, step = f["fmi2GetReal"], f["fmi2SetReal"], f["fmi2DoStep"]
            get(comp, vr, 1, buf)

            def per_call(fn, *args):
                ts = []
                for _ in range(repeats):
                    t0 = time.thread_time()        # this thread's CPU time: robust on a shared machine
                    for _ in range(n):
                        fn(*args)
                    ts.append((time.thread_time() - t0) / n * 1e6)
                return statistics.median(ts)

            res[f"{model} getReal(nvr=0), no Python"] = per_call(get, comp, vr, 0, buf)
            res[f"{model} getReal(1)"] = per_call(get, comp, vr, 1, buf)
            if var is not None:
                in_vr = (c_uint * 1)(next(v.valueReference for v in md.modelVariables if v.name == var))
                val = (c_double * 1)(0.0)
                res[f"{model} setReal(1)"] = per_call(setr, comp, in_vr, 1, val)
            else:
                k = [0]
                h = 5e-5

                def one_step():
                    step(comp, k[0] * h, h, 1)
                    k[0] += 1
                res[f"{model} doStep (Python loop included)"] = per_call(one_step)
                res["Python loop + no-op ctypes call (same closure)"] = per_call(
                    lambda: (get(comp, vr, 0, buf), k.__setitem__(0, k[0] + 1)))
            s.terminate()
            s.freeInstance()
        finally:
            shutil.rmtree(ud, ignore_errors=True)
    return res


def _ratio(res, a, b):
    return res[a]["median_us"] / res[b]["median_us"]


#: every measurement key, in the order of the table (``--only`` takes these; ``native_ns``/``ctypes_us`` are
#: the per-call groups)
ALL_KEYS = ("a0_trivial_pair", "a_floor", "a_floor_fmpy_lists", "b_cosim", "b_cosim_compiled", "b_cosim_python",
            "c_plant_step", "c_sliding_pd_law",
            "d_libcosim", "d_floor_libcosim", "e_reference_loop", "d_ecos",
            "b_realistic", "native_ns", "ctypes_us")


class _Loop:
    """Run the master with one step loop (SUBCONTACT_COMPILED_LOOP), restoring the environment after."""

    def __init__(self, which: str | None):
        self.which = which

    def __enter__(self):
        self.old = os.environ.get("SUBCONTACT_COMPILED_LOOP")
        if self.which is not None:
            os.environ["SUBCONTACT_COMPILED_LOOP"] = "1" if self.which == "compiled" else "0"
        return self

    def __exit__(self, *exc):
        if self.old is None:
            os.environ.pop("SUBCONTACT_COMPILED_LOOP", None)
        else:
            os.environ["SUBCONTACT_COMPILED_LOOP"] = self.old
        return False


def loop_used(inst, con, rec, h, which: str | None = None) -> str:
    """Which step loop the master runs for this system ("compiled" or "python"; its reason if python)."""
    with _Loop(which):
        m = Master(inst, con, rec)
        m.run(0.0, 2 * h, h)
    return m.executor if m.executor_reason is None else f"{m.executor} ({m.executor_reason})"


def measure(a, want) -> tuple[dict, dict, dict]:
    """One run of the selected measurements: (measurements, per-call groups, notes)."""
    n, rep = (200, 2) if a.short else (20000, 5)
    n_lc, rep_lc = (50, 2) if a.short else (10000, 3)
    scen = load_scenario(SCENARIO)
    h = scen.step
    decimation = scen.decimation
    run = scen.runs[0]
    assert run.controller == "sliding_pd", run.controller

    # (c), (e): the core objects of the same scenario, as pure Python (the subcontact package) and as
    # the FMUs run them (their private package, compiled with Cython, imported from the built FMU)
    fmu_dir = ensure_fmus()
    x0 = tuple(scen.q0) + tuple(scen.v0)
    ref = scen.reference
    u = (-170.0, 0.0, 500.0, 0.0, -50.0, 0.0)
    res: dict = {}
    notes: dict = {}
    # the core is the C kernels in Python and in the FMUs alike (core/c/): one variant
    cores = {"": core_objects(scen, run, None)}

    def plant_only(plant):
        x = x0
        for _ in range(n):
            x = plant.step(x, u, h)

    def law_only(law, measurement):
        st = law.initial_state()
        m = measurement(x0[:6], x0[6:], 100.0)
        for k in range(n):
            _, st = law.output(st, k * h, m, (2.0, 0.0, 1.5, 0.0, 0.0, 0.0), (0.0,) * 6, 170.0)

    inst, con, rec = closed_loop(scen, run, fmu_dir)
    if any(want(k) for k in ("a0_trivial_pair", "a_floor", "a_floor_fmpy_lists", "d_floor_libcosim")):
        with tempfile.TemporaryDirectory(prefix="subcontact-bench-fmus-") as tmp:
            floor = build_floor_fmus(Path(tmp))
            t_inst, t_con, t_rec = trivial_pair(floor)
            f_inst = floor_loop(inst, floor)
            if want("a0_trivial_pair"):
                res["a0_trivial_pair"] = self_timed(lambda: master_seconds(t_inst, t_con, t_rec, n, h, decimation),
                                                    n, rep)
            if want("a_floor"):
                res["a_floor"] = self_timed(lambda: master_seconds(f_inst, con, rec, n, h, decimation), n, rep)
            if want("a_floor_fmpy_lists"):
                res["a_floor_fmpy_lists"] = self_timed(lambda: fmpy_list_loop_seconds(f_inst, con, n, h), n, rep)
            if want("d_floor_libcosim") and not a.no_libcosim:
                res["d_floor_libcosim"] = _stats(
                    [s / n_lc * 1e6 for s in libcosim_in_subprocess(f_inst, con, n_lc, h, rep_lc)], n_lc)
    # (b): the default step loop (the compiled one unless SUBCONTACT_COMPILED_LOOP=0 or no C compiler), and
    # each loop forced
    for key, which in (("b_cosim", None), ("b_cosim_compiled", "compiled"), ("b_cosim_python", "python")):
        if want(key):
            notes[f"{key}_loop"] = loop_used(inst, con, rec, h, which)
            with _Loop(which):
                res[key] = self_timed(lambda: master_seconds(inst, con, rec, n, h, decimation), n, rep)
    for tag, (plant, law, measurement) in cores.items():
        if want("c_plant_step" + tag):
            res["c_plant_step" + tag] = timed(lambda: plant_only(plant), n, rep)
        if want("c_sliding_pd_law" + tag):
            res["c_sliding_pd_law" + tag] = timed(lambda: law_only(law, measurement), n, rep)
    if want("d_libcosim") and not a.no_libcosim:
        res["d_libcosim"] = _stats([s / n_lc * 1e6 for s in libcosim_in_subprocess(inst, con, n_lc, h, rep_lc)],
                                   n_lc)
    for tag, (plant, law, _) in cores.items():
        if want("e_reference_loop" + tag):
            res["e_reference_loop" + tag] = timed(lambda: run_loop(plant, law, ref, x0, 0.0, n * h, h), n, rep)
    if want("d_ecos") and not a.no_ecos:
        res["d_ecos"] = _stats([s / n_lc * 1e6 for s in ecos_in_subprocess(n_lc, rep_lc)], n_lc)
    if want("b_realistic"):
        real, _ = realistic_entries(fmu_dir, n, rep)
        res.update(real)
    n_calls = 2000 if a.short else 100000
    calls = {}
    if want("native_ns"):
        calls["native_ns"] = native_calls(fmu_dir, n_calls)
    if want("ctypes_us"):
        calls["ctypes_us"] = ctypes_calls(fmu_dir, n_calls // 5, rep)
    if a.stock:
        from subcontact.build import build_all
        from subcontact.fmi2c import build_libpython
        import sysconfig
        with tempfile.TemporaryDirectory(prefix="subcontact-bench-stock-") as tmp:
            build_all(Path(tmp), export="pythonfmu")
            calls["native_ns_pythonfmu_binary"] = native_calls(
                Path(tmp), n_calls, {"LD_PRELOAD": build_libpython(),
                                     "PYTHONPATH": sysconfig.get_paths()["purelib"]})
    return res, calls, notes


def _combine(runs: list[dict]) -> dict:
    """Several runs' stats of one key: the median of the runs' medians, min and max over all, each run's
    median (``run_medians_us``)."""
    meds = [r["median_us"] for r in runs]
    out = dict(runs[0])
    out.update(median_us=statistics.median(meds), min_us=min(r["min_us"] for r in runs),
               max_us=max(r["max_us"] for r in runs), spread_us=max(r["max_us"] for r in runs)
               - min(r["min_us"] for r in runs), runs=len(runs), run_medians_us=meds)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--short", action="store_true", help="tiny sizes, only to prove the benchmark runs")
    ap.add_argument("--out", default=None, help="results file (default benchmarks/results.json, with --only "
                                                 "benchmarks/results_only.json)")
    ap.add_argument("--no-libcosim", action="store_true", help="skip (d)")
    ap.add_argument("--no-ecos", action="store_true", help="skip d_ecos")
    ap.add_argument("--stock", action="store_true",
                    help="also time the native-host calls with pythonfmu 0.7.0's binary (LD_PRELOAD)")
    ap.add_argument("--only", metavar="KEY[,KEY]", action="append", default=None,
                    help=f"run only these measurements (repeatable, or comma-separated; of: {', '.join(ALL_KEYS)}); "
                         f"writes benchmarks/results_only.json unless --out is given")
    ap.add_argument("--repeat", metavar="N", type=int, default=1,
                    help="run the selection N times and report the median of the N runs' medians (e.g. 5)")
    if argv and argv[0] == "--":      # `subcontact bench -- --short` passes the separator on
        argv = argv[1:]
    a = ap.parse_args(argv)
    only = None
    if a.only is not None:
        only = [k.strip() for item in a.only for k in item.split(",") if k.strip()]
        bad = [k for k in only if k not in ALL_KEYS]
        if bad or not only:
            ap.error(f"--only: unknown measurement {', '.join(bad) or '(none given)'}; "
                     f"choose from {', '.join(ALL_KEYS)}")
    if a.repeat < 1:
        ap.error(f"--repeat must be >= 1, got {a.repeat}")
    if a.out is None:
        a.out = str(ROOT / "benchmarks" / ("results_only.json" if only else "results.json"))

    def want(key):
        return only is None or key in only

    per_run = [measure(a, want) for _ in range(a.repeat)]
    res = {k: _combine([r[0][k] for r in per_run]) if a.repeat > 1 else per_run[0][0][k] for k in per_run[0][0]}
    calls = {g: {k: statistics.median(r[1][g][k] for r in per_run) for k in per_run[0][1][g]}
             for g in per_run[0][1]}
    notes = per_run[0][2]
    h = load_scenario(SCENARIO).step

    def ratio(name, x, y):
        if x in res and y in res:
            ratios[name] = _ratio(res, x, y)

    ratios: dict = {}
    ratio("b/a", "b_cosim", "a_floor")
    ratio("a/a0", "a_floor", "a0_trivial_pair")
    ratio("a_fmpy_lists/a", "a_floor_fmpy_lists", "a_floor")
    ratio("b/e", "b_cosim", "e_reference_loop")
    ratio("b_python/b_compiled", "b_cosim_python", "b_cosim_compiled")
    ratio("d_ecos/b", "d_ecos", "b_cosim")
    ratio("d/b", "d_libcosim", "b_cosim")
    ratio("d_floor/a", "d_floor_libcosim", "a_floor")
    targets = {}
    if "b/a" in ratios:
        targets["b/a <= 3"] = ratios["b/a"] <= 3.0
    if "d/b" in ratios:
        targets["d/b >= 5"] = ratios["d/b"] >= 5.0
    rtf = h * 1e6 / res["b_cosim"]["median_us"] if "b_cosim" in res else None
    if rtf is not None:
        targets["real-time factor of (b) >= 1"] = rtf >= 1.0
        targets["(b) <= 12 us per step"] = res["b_cosim"]["median_us"] <= 12.0
        targets["real-time factor of (b) >= 4"] = rtf >= 4.0
        targets["(b) <= 6 us per step, compiled loop"] = res["b_cosim"]["median_us"] <= 6.0
        targets["real-time factor of (b) >= 8"] = rtf >= 8.0
    if "native_ns" in calls:
        layer = [v for k, v in calls["native_ns"].items() if k.endswith(("getReal(1)", "setReal(1)"))]
        targets["native getReal(1)/setReal(1) <= 500 ns"] = bool(layer) and max(layer) <= 500.0
    if "ctypes_us" in calls:
        ct = calls["ctypes_us"]
        targets["ctypes getReal(1) within 0.3 us of the no-op call"] = (
            ct["SubmarinePlant getReal(1)"] - ct["SubmarinePlant getReal(nvr=0), no Python"] <= 0.3)
    h_real = load_scenario(REALISTIC).step
    real_rtf = {k: h_real * 1e6 / v["median_us"] for k, v in res.items() if k.startswith("b_realistic.")}
    for k, v in real_rtf.items():
        targets[f"real-time factor of {k} >= 1"] = v >= 1.0
    load = os.getloadavg() if hasattr(os, "getloadavg") else None
    out = {"measurements": res, "calls": calls, "ratios": ratios, "real_time_factor_b": rtf,
           "real_time_factor_b_realistic": real_rtf, "real_time_factor": real_rtf, "step_s": h,
           "step_loops": {k[:-5]: v for k, v in notes.items() if k.endswith("_loop")},
           "targets_met": targets, "short": a.short, "only": only, "repeat": a.repeat,
           "load_average_at_end": load,
           "machine": {"python": platform.python_version(), "platform": platform.platform(),
                       "cpus": os.cpu_count()}}
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(out, indent=2) + "\n")

    print(f"{'measurement':<34} {'median us/step':>15} {'min':>9} {'max':>9} {'steps':>7} {'reps':>5}")
    for k, v in res.items():
        loop = notes.get(f"{k}_loop")
        print(f"{k:<34} {v['median_us']:>15.1f} {v['min_us']:>9.1f} {v['max_us']:>9.1f} {v['steps']:>7d}"
              f" {v['repeats']:>5d}" + (f"   [{loop} step loop]" if loop else ""))
    for group, vals in calls.items():
        for k, v in vals.items():
            print(f"{group:<10} {k:<55} {v:>10.3f}")
    for k, v in ratios.items():
        print(f"ratio {k:<30} {v:>8.2f}")
    if rtf is not None:
        print(f"real-time factor of (b) at h = {h:g} s: {rtf:.2f}")
    for k, v in real_rtf.items():
        print(f"real-time factor of {k}: {v:.2f}")
    for k, ok in targets.items():
        print(f"target {k}: {'met' if ok else 'NOT met'}")
    if a.repeat > 1:
        print(f"(medians of {a.repeat} runs of the selection)")
    if load is not None:
        print(f"load average at the end: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    if a.short:
        print("(short mode: sizes too small for meaningful numbers)")
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    if sys.argv[1:] == ["--libcosim-worker"]:
        sys.exit(_libcosim_worker())
    if sys.argv[1:2] == ["--ecos-worker"]:
        sys.exit(_ecos_worker(int(sys.argv[2])))
    sys.exit(main())
