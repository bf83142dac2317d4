"""Sweep scaling and per-run overhead: ``python benchmarks/sweep_scaling.py [--short] [--no-dask]``.

1. 16 runs of 0.5 s (paper set-point, sliding PD, a grid over its force gain eta) with 1 and 2 local
   workers: parallel efficiency E2 = T1 / (2 T2), measured two ways: (a) the sweep itself
   (``run_sweep`` in this process: 1 worker runs here, 2 workers are forked; FMU loading in each worker,
   every row written) -- the target; (b) as a user times it, ``subcontact sweep --workers N`` in a fresh
   process each (adds the interpreter's start and imports, a fixed cost reported as ``T_start_s``).
   Target (a) >= 0.85.
   Timed: everything ``run_sweep`` does (resolving the points, unzipping the FMUs, forking the pool, the
   workers' warm-up, every run, every row and the table). Not timed: the interpreter's start and imports
   (subcontact, pandas, pyarrow, fmpy, tqdm; (b) shows them), and, for (2), Dask's (``import
   distributed``, ~0.2 s: ``import_distributed_s``, measured apart in a fresh process).
   (c) the same 16 points with runs of 2.5 s (``efficiency_local_2_long``, median of 3): 2.5 s at 4.9 us
   per step are the work of 0.5 s at 28.5 us per step (a slower loop), so that the sweep's fixed costs
   weigh as they do against such runs. No target; it separates the fixed costs from the scaling.
2. The same 16 runs on a Dask LocalCluster of 2 worker processes started beforehand and warmed by a
   small sweep (as a long-lived cluster is; its start ``dask_cluster_start_s`` is reported apart, not
   timed): E = T1 / (2 T_dask), the connection to the scheduler, the FMUs' check and every task's round
   trip timed. Target >= 0.8.
   Where the time goes: ``*_prepare_s`` (run_sweep before the first run is handed out) and
   ``*_beyond_busy_s`` (wall time minus half the rows' summed task time: warm-ups, the last run's
   imbalance, round trips, the parent's rows and table); ``worker_warm_up_*`` (a forked worker's
   one-off load and instantiation, before its first task) and ``worker_first_task_overhead_s``.
3. Per-run overhead of 1 s runs in one process, everything but the stepping loop: in the worker, load
   (the scenario's system, FMU check), reset (or instantiate) and initialise, metrics (row columns
   ``task_time_s`` - ``sim_time_s``); in the parent, resolving the point's scenario and its hash, and
   writing the row (journal line plus the table's checkpoints, amortised over a sweep of 16 rows: every
   5 s and at the end). As a fraction
   of the run's task time, with the worker's instance pool (reuse, the default) and without (fresh).
   Target <= 5 %. The first run in one process also loads and instantiates: ``first_run_extra_s`` (the
   unzipping is done before it).
4. What fmi2Reset saves: fresh FMU2Slave + fmi2Instantiate + init + free of the three FMUs against
   fmi2Reset + init of the same instances (fmpy directly).

Timings on a shared machine are meaningless: run it on a quiet one (it prints the load average);
``--overhead-only`` (parts 3, 4 and the workers' warm-up: CPU-bound, one process at a time) is usable
under ``nice`` on a shared one.
Writes benchmarks/sweep_scaling.json.
"""

from __future__ import annotations

import argparse
import json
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

ROOT = Path(__file__).resolve().parent.parent


def _sweep_file(d: Path, n: int, stop: float) -> Path:
    etas = ", ".join(repr(500.0 + 100.0 * i) for i in range(n))
    p = d / f"scaling_{n}_{stop}.toml"
    p.write_text(f'''[sweep]
name = "scaling"
scenario = "{(ROOT / "scenarios" / "paper_setpoint.toml").as_posix()}"
set = ["experiment.stop={stop}"]
runs = ["sliding_pd"]
[grid]
"runs.0.gains.eta" = [{etas}]
''')
    return p


def _time_sweep(path: Path, out: Path, fmu_dir: Path, **kw) -> tuple[float, dict]:
    from subcontact.sweep import load_sweep, run_sweep
    t = time.perf_counter()
    rep = run_sweep(load_sweep(path), out, fmu_dir=fmu_dir, progress=False, plots=False, **kw)
    return time.perf_counter() - t, rep


_CHILD = """
import json, sys, time
from pathlib import Path
a = json.loads(sys.argv[1])
from subcontact.sweep import load_sweep, run_sweep
import pandas, pyarrow.parquet, fmpy, tqdm            # imports are not the sweep's cost
if a.get("dask"):
    import distributed                                # nor is Dask's (~0.2 s): import_distributed_s, apart
t = time.perf_counter()
rep = run_sweep(load_sweep(a["sweep"]), Path(a["out"]), fmu_dir=Path(a["fmus"]), progress=False, plots=False,
                workers=a.get("workers"), dask=a.get("dask"))
wall = time.perf_counter() - t
tasks = pandas.read_parquet(Path(a["out"]) / "table.parquet")["task_time_s"]
print(json.dumps({"wall": wall, "prepare": rep["prepare_time_s"], "task_sum": float(tasks.sum())}))
"""


def _sweep_in_child(sweep: Path, out: Path, fmu_dir: Path, **kw) -> dict:
    """run_sweep in a fresh Python process (timed after its imports): its wall time ``wall``, the part
    before the first run is handed to the executor ``prepare`` (the points' resolution, the extraction,
    the pool's start), and the sum of the rows' task times ``task_sum`` (the workers' busy time)."""
    import subprocess
    arg = json.dumps({"sweep": str(sweep), "out": str(out), "fmus": str(fmu_dir), **kw})
    r = subprocess.run([sys.executable, "-c", _CHILD, arg], check=True, capture_output=True, text=True)
    return json.loads(r.stdout.strip().splitlines()[-1])


_IMPORT_DASK = """
import time
import subcontact.sweep, pandas, pyarrow.parquet, fmpy, tqdm
t = time.perf_counter()
import distributed
print(time.perf_counter() - t)
"""

_WARM = """
import json, os, sys, time
from pathlib import Path
a = json.loads(sys.argv[1])
from subcontact import sweep as sw
from subcontact.sweep import local as sw_local
from subcontact.scenario import load_scenario
import pandas, pyarrow.parquet, fmpy, tqdm
s = sw.load_sweep(a["sweep"])
pts = sw.expand(s)
fmu_dir = Path(a["fmus"])
scen = load_scenario(s.scenario, overrides=pts[1].overrides)
task = {"point": 1, "run": "sliding_pd", "hash": "x", "values": {}, "scenario": scen}
ext = sw_local.pre_extract([{"scenario": s.base, "run": "sliding_pd"}], fmu_dir)
out = []
for _ in range(a["repeats"]):      # each time a new forked worker, as the local pool's
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:
        sw_local.local_init(ext)
        t, c = time.perf_counter(), time.process_time()
        ok = sw.warm_up(s.base, "sliding_pd", fmu_dir)
        wall, cpu = time.perf_counter() - t, time.process_time() - c
        row = sw.run_task(task, fmu_dir)
        os.write(w, json.dumps([ok, wall, cpu, row["task_time_s"] - row["sim_time_s"]]).encode())
        os._exit(0)
    os.close(w)
    os.waitpid(pid, 0)
    out.append(json.loads(os.read(r, 10000)))
print(json.dumps(out))
"""


def worker_fixed_cost(sweep: Path, fmu_dir: Path, repeats: int) -> dict:
    """What a local worker does once before its first task (sweep.warm_up: load, instantiate and
    initialise the three FMUs, one step), in a freshly forked process, and the overhead of its first task
    afterwards (a reset, like every later one): medians over ``repeats`` workers."""
    import subprocess
    arg = json.dumps({"sweep": str(sweep), "fmus": str(fmu_dir), "repeats": repeats})
    r = subprocess.run([sys.executable, "-c", _WARM, arg], check=True, capture_output=True, text=True)
    rows = json.loads(r.stdout.strip().splitlines()[-1])
    return {"worker_warm_up_ok": all(x[0] for x in rows),
            "worker_warm_up_wall_s": statistics.median(x[1] for x in rows),
            "worker_warm_up_cpu_s": statistics.median(x[2] for x in rows),
            "worker_first_task_overhead_s": statistics.median(x[3] for x in rows)}


def reset_vs_instantiate(fmu_dir: Path, repeats: int) -> dict:
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    names = ("ReferenceGenerator", "SlidingPDController", "SubmarinePlant")
    info = {}
    for n in names:
        p = str(fmu_dir / f"{n}.fmu")
        info[n] = (read_model_description(p), extract(p))

    def init(s):
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()

    fresh, reset = [], []
    for _ in range(repeats):
        t = time.perf_counter()
        for n in names:
            md, ud = info[n]
            s = FMU2Slave(guid=md.guid, unzipDirectory=ud, modelIdentifier=md.coSimulation.modelIdentifier,
                          instanceName=n)
            s.instantiate()
            init(s)
            s.terminate()
            s.freeInstance()
        fresh.append(time.perf_counter() - t)
    slaves = []
    for n in names:
        md, ud = info[n]
        s = FMU2Slave(guid=md.guid, unzipDirectory=ud, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName=n)
        s.instantiate()
        init(s)
        slaves.append(s)
    ok = True
    for _ in range(repeats):
        t = time.perf_counter()
        for s in slaves:
            try:
                s.reset()
                init(s)
            except Exception:  # noqa: BLE001 - an FMU may refuse fmi2Reset
                ok = False
        reset.append(time.perf_counter() - t)
    for s in slaves:
        s.terminate()
        s.freeInstance()
    return {"fresh_instantiate_ms": 1e3 * statistics.median(fresh), "reset_ms": 1e3 * statistics.median(reset),
            "reset_supported": ok, "repeats": repeats}


def parent_costs(sweep_path: Path, out: Path, repeats: int) -> dict:
    """Per point in the parent: scenario resolution + hash; per row: the journal line, and one
    checkpoint of a table of that many rows (written every checkpoint_s, 5 s, so amortised)."""
    from subcontact import sweep as sw
    from subcontact.scenario import load_scenario
    from subcontact.sweep import table as sw_table
    s = sw.load_sweep(sweep_path)
    pts = sw.expand(s)
    t = time.perf_counter()
    for _ in range(repeats):
        for pt in pts:
            sw.scenario_hash(load_scenario(s.scenario, overrides=pt.overrides), "sliding_pd")
    resolve = (time.perf_counter() - t) / (repeats * len(pts))
    import pandas as pd
    rows = pd.read_parquet(out / "table.parquet").to_dict("records")
    out.mkdir(exist_ok=True)
    j = sw_table.Journal(out)
    t = time.perf_counter()
    for _ in range(repeats):
        for r in rows:
            j.add(r)
    journal = (time.perf_counter() - t) / (repeats * len(rows))
    j.close(remove=True)
    t = time.perf_counter()
    for _ in range(repeats):
        sw_table.write_table(out, rows, list(s.varied))
    table = (time.perf_counter() - t) / repeats
    return {"resolve_point_s": resolve, "journal_row_s": journal, "table_checkpoint_s": table}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--short", action="store_true", help="4 runs of 0.05 s: only proves the script works")
    ap.add_argument("--no-dask", action="store_true")
    ap.add_argument("--reps", type=int, default=5, help="timings of each sweep (median; default 5)")
    ap.add_argument("--overhead-only", action="store_true",
                    help="only the per-run overhead and fmi2Reset parts (one process: meaningful with nice on a "
                         "shared machine, unlike the scaling parts)")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "sweep_scaling.json"))
    a = ap.parse_args(argv)
    import os
    from subcontact.runner import ensure_fmus
    fmu_dir = ensure_fmus(None)
    n, stop, stop1 = (4, 0.05, 0.1) if a.short else (16, 0.5, 1.0)
    res = {"runs": n, "stop_s": stop, "load_average_at_start": os.getloadavg()[0],
           "compiled_loop": os.environ.get("SUBCONTACT_COMPILED_LOOP", "")}
    with tempfile.TemporaryDirectory() as td:
        td = Path(td)
        sf = _sweep_file(td, n, stop)
        # (a) the sweep itself, in a fresh process that has imported subcontact (not timed) and has loaded no
        # FMU, so its local pool forks, as `subcontact sweep` does; 1 and 2 workers interleaved (a drift of
        # the machine hits both), the median of --reps each (the whole sweep lasts ~1.6 s: single
        # timings scatter by +-20 % on this VM)
        reps = 1 if a.short else a.reps
        med = statistics.median
        res.update(worker_fixed_cost(sf, fmu_dir, 3 if a.short else 7))
        if not a.overhead_only:
            _sweep_in_child(sf, td / "warm", fmu_dir, workers=1)                       # page cache
            r1s, r2s = [], []
            for i in range(reps):
                r1s.append(_sweep_in_child(sf, td / f"a1_{i}", fmu_dir, workers=1))
                r2s.append(_sweep_in_child(sf, td / f"a2_{i}", fmu_dir, workers=2))
            t1s, t2s = [r["wall"] for r in r1s], [r["wall"] for r in r2s]
            t1, t2 = med(t1s), med(t2s)
            res.update({"T1_s": t1, "T2_s": t2, "efficiency_local_2": t1 / (2 * t2),
                        "T1_all_s": t1s, "T2_all_s": t2s,
                        # where T2 goes: before the first run is handed out (resolution, extraction, the
                        # pool's fork; the workers warm up meanwhile), and what is left beyond the workers'
                        # busy time: warm-ups, the last run's imbalance, the parent's rows and table
                        "T1_prepare_s": med(r["prepare"] for r in r1s), "T2_prepare_s": med(r["prepare"] for r in r2s),
                        "T2_beyond_busy_s": med(r["wall"] - r["task_sum"] / 2 for r in r2s)})
            # (b) as a user sees it: `subcontact sweep FILE --workers N` in a fresh process each
            import subprocess

            def cli(workers, out):
                cmd = [sys.executable, "-m", "subcontact", "sweep", str(sf), "--workers", str(workers), "--quiet",
                       "--no-plots", "--fmus", str(fmu_dir), "--out", str(out)]
                t = time.perf_counter()
                subprocess.run(cmd, check=True, capture_output=True)
                return time.perf_counter() - t
            c1, c2 = cli(1, td / "w1"), cli(2, td / "w2")
            c0 = cli(2, td / "w2")                                # resume with nothing to run: the fixed start cost
            res.update({"T1_cli_s": c1, "T2_cli_s": c2, "efficiency_local_2_cli": c1 / (2 * c2), "T_start_s": c0})
            # (c) the same 16 points with 5x longer runs: the work 16 runs of 0.5 s were when the issue was
            # written (28.5 us per step then, 4.9 now), so that the fixed costs weigh as they did then
            long_stop = 0.25 if a.short else 2.5
            sfl = _sweep_file(td, n, long_stop)
            l1s, l2s = [], []
            for i in range(1 if a.short else 3):
                l1s.append(_sweep_in_child(sfl, td / f"l1_{i}", fmu_dir, workers=1)["wall"])
                l2s.append(_sweep_in_child(sfl, td / f"l2_{i}", fmu_dir, workers=2)["wall"])
            res.update({"long_stop_s": long_stop, "T1_long_s": med(l1s), "T2_long_s": med(l2s),
                        "efficiency_local_2_long": med(l1s) / (2 * med(l2s))})
            if not a.no_dask:
                try:
                    from distributed import LocalCluster
                except ImportError:
                    res["dask"] = "not installed"
                else:
                    import subprocess
                    res["import_distributed_s"] = med(
                        float(subprocess.run([sys.executable, "-c", _IMPORT_DASK], check=True, capture_output=True,
                                             text=True).stdout.split()[-1]) for _ in range(3))
                    t = time.perf_counter()
                    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
                    res["dask_cluster_start_s"] = time.perf_counter() - t
                    try:   # an existing cluster: its workers have imported subcontact and loaded the FMUs
                        _sweep_in_child(_sweep_file(td, 4, stop / 5), td / "dask_warm", fmu_dir,
                                        dask=cluster.scheduler_address)
                        rds = [_sweep_in_child(sf, td / f"dask_{i}", fmu_dir, dask=cluster.scheduler_address)
                               for i in range(reps)]
                        tds = [r["wall"] for r in rds]
                        td_ = med(tds)
                        res.update({"T_dask_all_s": tds, "T_dask_prepare_s": med(r["prepare"] for r in rds),
                                    "T_dask_beyond_busy_s": med(r["wall"] - r["task_sum"] / 2 for r in rds)})
                    finally:
                        cluster.close()
                    res.update({"T_dask_s": td_, "efficiency_dask_2": t1 / (2 * td_)})
        # (3) per-run overhead of 1 s runs, in this process
        import pandas as pd
        sf1 = _sweep_file(td, 6 if not a.short else 2, stop1)
        for reuse in (True, False):
            tag = "reuse" if reuse else "fresh"
            t = time.perf_counter()
            _time_sweep(sf1, td / f"ovh_{tag}", fmu_dir, workers=1, reuse=reuse)
            wall = time.perf_counter() - t
            df = pd.read_parquet(td / f"ovh_{tag}" / "table.parquet")
            first = df.iloc[0]
            df = df.iloc[1:] if len(df) > 1 else df          # the first run of a pool extracts and instantiates
            worker = float((df["task_time_s"] - df["sim_time_s"]).median())
            res.update({f"run_1s_task_time_s_{tag}": float(df["task_time_s"].median()),
                        f"run_1s_stepping_s_{tag}": float(df["sim_time_s"].median()),
                        f"worker_overhead_per_run_s_{tag}": worker,
                        f"first_run_extra_s_{tag}": float(first["task_time_s"] - df["task_time_s"].median()),
                        f"sweep_wall_per_run_s_{tag}": wall / (len(df) + 1)})
        pc = parent_costs(sf1, td / "ovh_reuse", 3 if a.short else 20)
        res.update(pc)
        rows = 16          # the table's checkpoints amortised over a sweep of the size
        for tag in ("reuse", "fresh"):
            task = res[f"run_1s_task_time_s_{tag}"]
            # checkpoints: every 5 s and at the end
            n_ckpt = 1 + rows * task / 5.0
            parent = pc["resolve_point_s"] + pc["journal_row_s"] + n_ckpt * pc["table_checkpoint_s"] / rows
            res[f"overhead_per_run_s_{tag}"] = res[f"worker_overhead_per_run_s_{tag}"] + parent
            res[f"overhead_fraction_{tag}"] = res[f"overhead_per_run_s_{tag}"] / task
        res["reset_vs_instantiate"] = reset_vs_instantiate(fmu_dir, 3 if a.short else 20)
    res["load_average_at_end"] = os.getloadavg()[0]
    for k, v in res.items():
        print(f"{k:40s} {v:.4g}" if isinstance(v, float) else f"{k:40s} {v}")
    targets = [("efficiency_local_2", ">=", 0.85), ("efficiency_dask_2", ">=", 0.8),
               ("overhead_fraction_reuse", "<=", 0.05)]
    print("targets" + (" -- --short: too small to mean anything" if a.short else "")
          + (f" -- load average {res['load_average_at_start']:.1f}: a shared machine, re-measure on a quiet one"
             if res["load_average_at_start"] > 1.0 else ""))
    verdict = {}
    for key, op, target in targets:
        if key not in res:
            print(f"  {key:34s} not measured")
            continue
        ok = res[key] >= target if op == ">=" else res[key] <= target
        verdict[key] = ok
        print(f"  {key:34s} {res[key]:.3f} {op} {target}: {'met' if ok else 'NOT met'}")
    res["targets_met"] = verdict
    Path(a.out).write_text(json.dumps(res, indent=2) + "\n")
    print(f"written: {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
