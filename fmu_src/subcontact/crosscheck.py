"""Cross-tool validation: the same closed loop in our fmpy master (Jacobi), libcosim and ecos.

``subcontact crosscheck SCENARIO [--tools fmpy,libcosim,ecos]`` runs one run of the scenario in each tool
with identical FMUs and step, aligns the time labels and each tool's convention for when a connected
value is observed, and compares q, v, lambda and u sample by sample (docs/crosscheck.md):

* fmpy (our master, ``algorithm="jacobi"``): row k holds the outputs read at t_k = t0 + k h, before
  the inputs are set (lambda is the plant's output produced with the input held over the last step).
* libcosim (libcosimpy, from the exported SSP; parameters from its .ssv files): per step it transfers
  the connections, steps, then observes; the time-series sample of step k is at t_k = k h (integer ns)
  and holds exactly what our row k holds.
* ecos (ecospy, from the same SSP; parameter sets applied by name): per step it steps, then transfers,
  then calls the listener. Its time is a float sum of steps, so samples are labelled by step index.
  q, v and u observed at step k equal our row k; but lambda is observed after the new input arrived,
  i.e. lambda(x_k, u_k-held-next) instead of lambda(x_k, u_held-last), and a sampled controller's u is
  read after its new inputs arrived, i.e. it already shows the next sample's output. So for ecos our
  reference is put on ecos's convention (:func:`align_ecos`): lambda re-evaluated with the core plant model
  from our own recorded q, v and u, lambda(x_k, u read at t_k); u taken from our row k + 1.
"""

from __future__ import annotations

import ctypes
import math
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np

from .assembly import assemble
from .core.plant import Plant
from .cosim.outcome import Status
from .fmu_glue.specs import Q_NAMES, U_NAMES, V_NAMES
from .fmustore import ensure_fmus
from .pipeline import simulate_run
from .results import write_json_atomic
from .scenario import Scenario
from .ssp import export_ssp
from .timegrid import whole_steps

__all__ = ["SIGNALS", "compare", "crosscheck", "format_table", "run_isolated", "TOOLS"]

TOOLS = ("fmpy", "libcosim", "ecos")
SIGNALS = ([("plant", f"q.{n}") for n in Q_NAMES] + [("plant", f"v.{n}") for n in V_NAMES]
           + [("plant", "lambda")] + [("controller", f"u.{n}") for n in U_NAMES])


def _columns():
    return [f"{i}.{v}" for i, v in SIGNALS]


def run_fmpy(scen: Scenario, run, fmu_dir: Path, n_steps: int) -> np.ndarray:
    """Our master's run of ``run`` over ``n_steps`` in the tools' Jacobi scheme, every communication
    point recorded (the one run path, :func:`subcontact.pipeline.simulate_run`): rows k = 0..n of time
    and the SIGNALS. A run that does not complete raises its MasterError."""
    system = assemble(scen, run, fmu_dir, algorithm="jacobi")
    out = simulate_run(scen, run, fmu_dir, stop=scen.start + n_steps * scen.step, system=system, decimation=1,
                       keep_diverged=False)
    if out.status is Status.FAILED:
        assert out.error is not None        # a failed run keeps its MasterError
        raise out.error
    by_ref = {ref: col for col, ref in system.record}
    cols = ["time"] + [by_ref[f"{i}.{v}"] for i, v in SIGNALS]
    return np.column_stack([out.result[c] for c in cols])


class _Timing:
    """The few scenario facts a tool run needs (so that a worker process need not re-read the scenario)."""

    def __init__(self, name: str, start: float, step: float):
        self.name, self.start, self.step = name, start, step


def run_isolated(tool: str, scen, ssp: Path, n_steps: int, tmp: Path, signals=None) -> np.ndarray:
    """Run one external tool in its own process: libcosim and ecos each work alone, but loading both
    into one process with these FMUs corrupts the heap at exit (glibc abort). ``signals``: the
    (instance, variable) pairs to record (default SIGNALS, from step 1), or with them the initial
    sample too (rows 0..n: subcontact score's recording)."""
    import json
    import subprocess
    out = tmp / f"{tool}.npy"
    cmd = [sys.executable, "-m", "subcontact.crosscheck", tool, str(ssp), str(n_steps), repr(scen.start),
           repr(scen.step), scen.name, str(out)]
    if signals is not None:
        sig = tmp / f"{tool}-signals.json"
        sig.write_text(json.dumps([list(x) for x in signals]))
        cmd.append(str(sig))
    import signal

    from . import procs
    parent = os.getpid()
    stop = {signal.SIGINT, signal.SIGTERM}

    def child():                   # in the tool's process, before exec: signals back on, die with us
        signal.pthread_sigmask(signal.SIG_UNBLOCK, stop)
        procs.die_with_parent(parent)

    proc = None
    try:
        # no interrupt between the fork and ``proc``: a tool started but not known would go on writing into
        # the directory being removed (it is delivered when the mask is restored, with ``proc`` set)
        old = signal.pthread_sigmask(signal.SIG_BLOCK, stop)
        try:
            proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                    env=_worker_env(tmp, tool), preexec_fn=child)
            procs.add_child(proc.pid)
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)
        stdout, stderr = proc.communicate()
    finally:
        # interrupted (Ctrl-C, SIGTERM): the tool has ended before its directory is removed
        if proc is not None:
            if proc.poll() is None:
                proc.kill()
            proc.wait()
            procs.discard_child(proc.pid)
    if proc.returncode != 0 or not out.is_file():
        tail = (stderr or stdout).strip().splitlines()[-3:]
        raise RuntimeError(f"{tool} run failed (exit {proc.returncode}): {' | '.join(tail)}")
    return np.load(out)


def _worker_env(tmp: Path, tool: str) -> dict:
    """The environment of a worker process: its TMPDIR inside our temporary directory, so that what it
    extracts (FMUs unzipped by fmpy, libcosim and ecos) is removed with that directory: a worker leaves
    with os._exit (no exit handlers run), and SIGINT/SIGTERM end it as well."""
    import os
    d = Path(tmp) / f"tmp-{tool}"
    d.mkdir(exist_ok=True)
    return {**os.environ, "TMPDIR": str(d), "TEMP": str(d), "TMP": str(d)}


def run_libcosim(scen, ssp: Path, n_steps: int, signals=None) -> np.ndarray:
    """libcosim's samples of ``signals`` (default SIGNALS) at steps 1..n; with ``signals`` given, also the
    initial sample (step 0) as the first row."""
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.WARNING)
    step_ns = int(round(scen.step * 1e9))
    if abs(step_ns * 1e-9 - scen.step) > 1e-15:
        raise ValueError(f"step {scen.step} s is not a whole number of nanoseconds (libcosim's time unit)")
    ex = CosimExecution.from_ssp_file(ssp_path=str(ssp), step_size=step_ns)
    ts = CosimObserver.create_time_series(buffer_size=n_steps + 16)
    ex.add_observer(ts)
    keys = []
    first = signals is not None
    signals = SIGNALS if signals is None else signals
    for inst, var in signals:
        idx = ex.slave_index_from_instance_name(inst)
        vr = {v.name.decode(): v.reference for v in ex.slave_variables(idx)}[var]
        ts.start_time_series(idx, vr, CosimVariableType.REAL)
        keys.append((idx, vr))
    if not ex.step(n_steps):
        raise RuntimeError("libcosim: step failed")
    if first:
        return _libcosim_grid(ts, keys, signals, scen, n_steps)
    out = np.empty((n_steps, 1 + len(signals)))
    for j, (idx, vr) in enumerate(keys):
        # from_step=1: libcosimpy 0.0.6 drops the last sample when asked from step 0
        t_ns, steps, vals = ts.time_series_real_samples(idx, vr, from_step=1, sample_count=n_steps)
        if len(vals) != n_steps or list(steps) != list(range(1, n_steps + 1)):
            raise RuntimeError(f"libcosim returned {len(vals)} samples (steps {steps[:3]}...) for {signals[j]}")
        out[:, 1 + j] = vals
        out[:, 0] = scen.start + np.array(t_ns, dtype=np.int64) * 1e-9
    return out


def _libcosim_grid(ts, keys, signals, scen, n_steps: int) -> np.ndarray:
    """Rows 0..n on the base grid t_k = t0 + k h: the initial sample, then every step's; a component that
    runs at its own step (a multiple of the base step) is sampled at its own steps only, and its value is
    held in between, as our master holds a slower component's outputs (docs/multirate.md)."""
    out = np.empty((n_steps + 1, 1 + len(signals)))
    out[:, 0] = scen.start + scen.step * np.arange(n_steps + 1)
    for j, (idx, vr) in enumerate(keys):
        # the initial sample: libcosimpy 0.0.6 asked from step 0 returns the samples of steps 0 .. count - 2
        # (none for a slower component asked for fewer than its step), so ask for the whole run
        _, s0, v0 = ts.time_series_real_samples(idx, vr, from_step=0, sample_count=n_steps + 1)
        _, steps, vals = ts.time_series_real_samples(idx, vr, from_step=1, sample_count=n_steps)
        if not len(s0) or s0[0] != 0:
            raise RuntimeError(f"libcosim has no initial sample of {signals[j]}")
        at = np.concatenate([[0], np.asarray(steps, dtype=np.int64)])
        if len(at) < 2 or at[-1] != n_steps or np.any(np.diff(at) <= 0):
            raise RuntimeError(f"libcosim returned {len(vals)} samples (steps {list(steps[:3])}...) for {signals[j]}")
        v = np.concatenate([[v0[0]], np.asarray(vals, dtype=float)])
        out[:, 1 + j] = v[np.searchsorted(at, np.arange(n_steps + 1), side="right") - 1]
    return out


def _preload_tbb():
    lib = Path(sys.prefix) / "lib" / "libtbb.so.12"
    if lib.is_file():
        ctypes.CDLL(str(lib), mode=ctypes.RTLD_GLOBAL)


def run_ecos(scen, ssp: Path, n_steps: int, signals=None) -> np.ndarray:
    """ecos's samples of ``signals`` (default SIGNALS) after steps 1..n (its listener's); with ``signals``
    given, also the values after its initialisation as the first row."""
    _preload_tbb()
    from ecospy import EcosSimulation, SimulationListener
    from ecospy.lib import EcosLib

    EcosLib.set_log_level("warn")
    sim = EcosSimulation(ssp_path=str(ssp), step_size=scen.step)
    first = signals is not None
    names = [f"{i}::{v}" for i, v in (SIGNALS if signals is None else signals)]
    rows = []

    class _Rec(SimulationListener):
        def post(self, info):
            rows.append([sim.get_real(n) for n in names])

    sim.add_listener("subcontact-crosscheck", _Rec())
    try:
        if not sim.init(parameter_set=scen.name):
            raise RuntimeError("ecos: init failed")
        if first:
            rows.append([sim.get_real(n) for n in names])
        sim.step(n_steps)
    finally:
        sim.terminate()
    if len(rows) != n_steps + first:
        raise RuntimeError(f"ecos: {len(rows) - first} samples for {n_steps} steps")
    out = np.empty((n_steps + first, 1 + len(names)))
    out[:, 0] = scen.start + scen.step * np.arange(1 - first, n_steps + 1)   # by step index, not ecos's float sum
    out[:, 1:] = np.array(rows)
    return out


def ecos_convention_lambda(scen: Scenario, ref: np.ndarray) -> np.ndarray:
    """lambda(x_k, u observed at t_k) from our own recorded q, v, u: ecos's observation convention.
    With the scenario's constant current (a Gauss-Markov variation is held per step inside the plant FMU and
    cannot be re-evaluated here: crosscheck refuses it)."""
    plant = Plant(scen.vehicle, scen.wall, current=scen.current)
    cols = _columns()
    iq = [1 + cols.index(f"plant.q.{n}") for n in Q_NAMES]
    iv = [1 + cols.index(f"plant.v.{n}") for n in V_NAMES]
    iu = [1 + cols.index(f"controller.u.{n}") for n in U_NAMES]
    return np.array([plant.contact_force(tuple(r[iq]) + tuple(r[iv]), tuple(r[iu])) for r in ref])


def align_ecos(scen: Scenario, ref: np.ndarray, data: np.ndarray):
    """Put our reference on ecos's observation convention (after the step's transfer).

    * lambda: re-evaluated at (x_k, input after the transfer) with the core plant model;
    * controller u: ecos reads it after its inputs were updated, so a sampled controller already shows
      the next sample's output: ecos's step k is our row k + 1 (the last ecos sample is dropped).
    """
    cols = _columns()
    aligned = ref.copy()
    aligned[:, 1 + cols.index("plant.lambda")] = ecos_convention_lambda(scen, ref)
    iu = [1 + cols.index(f"controller.u.{n}") for n in U_NAMES]
    aligned = aligned[:-1]
    aligned[:, iu] = ref[1:, iu]
    return aligned, data[:-1]


def band_outliers(t, y, t_ref, y_ref) -> int:
    """Number of samples outside fmpy's cross-check band (``fmpy.util.validate_signal``) around the
    reference. The band is built at the signals' own resolution: fmpy's default 1000-point resampling of
    the reference cannot follow lambda's sample-to-sample transient and flags identical signals."""
    from fmpy.util import validate_signal
    _, _, _, outliers = validate_signal(t=np.asarray(t), y=np.asarray(y), t_ref=np.array(t_ref, dtype=float),
                                        y_ref=np.asarray(y_ref), num=max(1000, len(y_ref)))
    return int(np.sum(outliers))


def compare(ref: np.ndarray, other: np.ndarray) -> dict:
    """Per signal: max absolute error, max relative error (to the signal's max |value|), band verdict."""
    cols = _columns()
    out = {}
    for j, c in enumerate(cols):
        y_ref, y = ref[:, 1 + j], other[:, 1 + j]
        err = np.abs(y - y_ref)
        scale = float(np.max(np.abs(y_ref)))
        n_out = band_outliers(other[:, 0], y, ref[:, 0], y_ref)
        out[c] = {"max_abs_error": float(err.max()), "max_rel_error": float(err.max() / scale) if scale > 0 else 0.0,
                  "band_outliers": n_out, "band_pass": n_out == 0}
    return out


def crosscheck(scen: Scenario, tools=TOOLS, run: str | None = None, stop: float | None = None,
               fmu_dir: Path | None = None, out_json: Path | None = None, kind: str = "standalone") -> dict:
    """Run the tools, align, compare each against our Jacobi run. Returns the report dict. ``kind``: our FMUs
    of the default directory, "standalone" (default) or "python" (fmustore.ensure_fmus)."""
    bad = [t for t in tools if t not in TOOLS]
    if bad:
        raise ValueError(f"unknown tool(s) {', '.join(bad)}; known: {', '.join(TOOLS)}")
    runs = {r.name: r for r in scen.runs}
    if run is not None and run not in runs:
        raise ValueError(f"scenario {scen.name} has no run '{run}'; runs: {', '.join(runs)}")
    spec = runs[run] if run else scen.runs[0]
    if "ecos" in tools and scen.current.sigma > 0.0:
        raise ValueError("ecos: the cross-check re-evaluates lambda from the recorded states, which needs a "
                         "constant current; set current.sigma = 0 or leave ecos out (--tools libcosim)")
    t_stop = scen.stop if stop is None else stop
    n = whole_steps(scen.start, t_stop, scen.step)
    if n is None:
        raise ValueError(f"stop {t_stop} s: (stop - start) is not a whole number of steps of {scen.step} s")
    fmu_dir = ensure_fmus(fmu_dir, kind=kind)
    _refuse_fmi3(scen, spec, fmu_dir)
    report: dict[str, Any] = {"scenario": scen.name, "run": spec.name, "step": scen.step, "steps": n,
              "reference": "fmpy (subcontact master, Jacobi)", "tools": {}}
    from . import procs
    procs.remove_stale()
    tmp = procs.temp_dir("crosscheck")
    try:
        ref = run_fmpy(scen, spec, fmu_dir, n)[1:]   # rows k = 1..n, as the tools
        ssp = export_ssp(scen, Path(tmp) / f"{scen.name}.ssp", run=spec.name, fmu_dir=fmu_dir)
        for tool in tools:
            if tool == "fmpy":
                continue
            data = run_isolated(tool, scen, ssp, n, Path(tmp))
            # a tolerance scaled by the step (as timegrid's), not by |stop|
            if np.max(np.abs(data[:, 0] - ref[:, 0])) > max(1e-6 * scen.step, 4 * math.ulp(abs(t_stop))):
                raise RuntimeError(f"{tool}: time labels do not match t_k = t0 + k h")
            aligned = ref
            if tool == "ecos":
                aligned, data = align_ecos(scen, ref, data)
            report["tools"][tool] = compare(aligned, data)
    finally:
        procs.remove_tree(tmp)            # a second Ctrl-C does not cut it short
    if out_json is not None:
        from .results import make_results_dir
        make_results_dir(Path(out_json).parent)
        write_json_atomic(Path(out_json), report)
    return report


def _refuse_fmi3(scen: Scenario, spec, fmu_dir: Path) -> None:
    """The cross-check runs the SSP 1.0 export in libcosim and ecos, which have no FMI 3.0 arrays
    (docs/crosscheck.md, "FMI 3.0: fmusim and ecos"): a system with an FMI 3.0 component is refused by name."""
    from .assembly import run_system
    from .cosim.system import InvalidSystem, model_info
    from .scenario import ScenarioError
    fmi3 = []
    for inst in run_system(scen, spec, fmu_dir).instances:
        try:
            if model_info(inst.fmu).fmi == 3:
                fmi3.append(f"'{inst.name}' ({Path(inst.fmu).name})")
        except InvalidSystem:
            continue                        # the run reports a missing or broken FMU with its reason
    if fmi3:
        raise ScenarioError(f"{scen.path}: run '{spec.name}': component{'s' if len(fmi3) > 1 else ''} "
                            f"{', '.join(fmi3)} {'are' if len(fmi3) > 1 else 'is an'} FMI 3.0 FMU"
                            f"{'s' if len(fmi3) > 1 else ''}: the cross-check runs libcosim and ecos on the SSP "
                            f"1.0 export, and neither runs FMI 3.0 arrays (docs/crosscheck.md); use the FMI 2.0 "
                            f"builds (no fmi = 3) or docs/fmusim_report.py for the FMI 3.0 FMUs alone")


def format_table(report: dict) -> str:
    lines = []
    for tool, sigs in report["tools"].items():
        lines.append(f"{tool} vs {report['reference']} ({report['steps']} steps of {report['step']} s):")
        lines.append(f"  {'signal':<22} {'max abs error':>14} {'max rel error':>14} {'band test':>10}")
        for name, r in sigs.items():
            lines.append(f"  {name:<22} {r['max_abs_error']:>14.3e} {r['max_rel_error']:>14.3e} "
                         f"{'pass' if r['band_pass'] else 'FAIL':>10}")
    return "\n".join(lines)


def _worker(argv):
    import json
    tool, ssp, n, start, step, name, out = argv[:7]
    signals = [tuple(x) for x in json.loads(Path(argv[7]).read_text())] if len(argv) > 7 else None
    timing = _Timing(name, float(start), float(step))
    data = (run_libcosim if tool == "libcosim" else run_ecos)(timing, Path(ssp), int(n), signals)
    np.save(out, data)
    sys.stdout.flush()
    # leave without running the native libraries' exit handlers (the result is on disk already)
    import os
    os._exit(0)


if __name__ == "__main__":
    _worker(sys.argv[1:])
