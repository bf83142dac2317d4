"""Sweep scaling and per-run overhead (issue 15): ``python benchmarks/sweep_scaling.py [--short]``.

1. 16 runs of 0.5 s (paper set-point, sliding PD, a grid over its force gain eta) with 1 and 2 local
   workers: parallel efficiency E2 = T1 / (2 T2), end to end (`subcontact sweep --workers N` in a fresh
   process: start, FMU loading in each worker, the table). Target >= 0.85.
2. The same 16 runs on a Dask LocalCluster of 2 worker processes started beforehand (as an existing
   cluster): E = T1 / (2 T_dask); the cluster's start time is reported apart. Target >= 0.8.
3. Per-run overhead of a 1 s run in one process: (task time - stepping time) / task time, where the
   task is load, instantiate or reset, initialise, step, metrics (the row's columns ``task_time_s``
   and ``sim_time_s``), with the worker's instance pool (reuse, the default) and without (fresh);
   writing the table is timed apart. Target <= 5 %.
4. What fmi2Reset would save: fresh FMU2Slave + fmi2Instantiate + init + free of the three FMUs against
   fmi2Reset + init of the same instances (fmpy directly).

Timings on a shared machine are meaningless: run it on a quiet one. Writes benchmarks/sweep_scaling.json.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--short", action="store_true", help="4 runs of 0.05 s: only proves the script works")
    ap.add_argument("--no-dask", action="store_true")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "sweep_scaling.json"))
    a = ap.parse_args(argv)
    from subcontact.runner import ensure_fmus
    fmu_dir = ensure_fmus(None)
    n, stop, stop1 = (4, 0.05, 0.1) if a.short else (16, 0.5, 1.0)
    res = {"runs": n, "stop_s": stop}
    with tempfile.TemporaryDirectory() as td:
        td = Path(td)
        sf = _sweep_file(td, n, stop)
        # as a user sees it: `subcontact sweep FILE --workers N` in a fresh process each (1 worker runs in
        # that process; 2 workers are forked from it and each loads the FMUs once)
        import subprocess

        def cli(workers, out):
            cmd = [sys.executable, "-m", "subcontact", "sweep", str(sf), "--workers", str(workers), "--quiet",
                   "--no-plots", "--fmus", str(fmu_dir), "--out", str(out)]
            t = time.perf_counter()
            subprocess.run(cmd, check=True, capture_output=True)
            return time.perf_counter() - t
        cli(1, td / "warm")                                   # page cache, compiled modules
        t1, t2 = cli(1, td / "w1"), cli(2, td / "w2")
        t0 = cli(2, td / "w2")                                # resume with nothing to run: the fixed start cost
        res.update({"T1_s": t1, "T2_s": t2, "efficiency_local_2": t1 / (2 * t2), "T_start_s": t0,
                    "efficiency_local_2_without_start": (t1 - t0) / (2 * (t2 - t0))})
        _time_sweep(_sweep_file(td, 1, stop), td / "warm2", fmu_dir, workers=1)   # this process: warm
        if not a.no_dask:
            try:
                from distributed import LocalCluster
            except ImportError:
                res["dask"] = "not installed"
            else:
                t = time.perf_counter()
                cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
                res["dask_cluster_start_s"] = time.perf_counter() - t
                try:
                    td_, _ = _time_sweep(sf, td / "dask", fmu_dir, dask=cluster.scheduler_address)
                finally:
                    cluster.close()
                res.update({"T_dask_s": td_, "efficiency_dask_2": t1 / (2 * td_)})
        # per-run overhead of 1 s runs, in this process
        import pandas as pd
        sf1 = _sweep_file(td, 6 if not a.short else 2, stop1)
        from subcontact.sweep import _write_table
        for reuse in (True, False):
            tag = "reuse" if reuse else "fresh"
            t = time.perf_counter()
            _time_sweep(sf1, td / f"ovh_{tag}", fmu_dir, workers=1, reuse=reuse)
            wall = time.perf_counter() - t
            df = pd.read_parquet(td / f"ovh_{tag}" / "table.parquet")
            df = df.iloc[1:] if reuse and len(df) > 1 else df     # the first run of a pool instantiates
            over = (df["task_time_s"] - df["sim_time_s"]) / df["task_time_s"]
            t = time.perf_counter()
            _write_table(td / f"ovh_{tag}", df.to_dict("records"), ["runs.0.gains.eta"])
            res.update({f"run_1s_task_time_s_{tag}": float(df["task_time_s"].median()),
                        f"run_1s_stepping_s_{tag}": float(df["sim_time_s"].median()),
                        f"overhead_fraction_{tag}": float(over.median()),
                        f"overhead_per_run_s_{tag}": float((df["task_time_s"] - df["sim_time_s"]).median()),
                        f"table_write_s_{tag}": time.perf_counter() - t,
                        f"sweep_wall_per_run_s_{tag}": wall / (len(df) + (1 if reuse else 0))})
        res["reset_vs_instantiate"] = reset_vs_instantiate(fmu_dir, 3 if a.short else 20)
    for k, v in res.items():
        print(f"{k:36s} {v:.4g}" if isinstance(v, float) else f"{k:36s} {v}")
    Path(a.out).write_text(json.dumps(res, indent=2) + "\n")
    print(f"written: {a.out}  (timings on a loaded machine mean nothing; re-measure on a quiet one)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
