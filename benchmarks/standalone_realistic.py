"""The five-FMU realistic loop (scenarios/realistic_setpoint.toml: reference and controller at 1 kHz, thrusters
and plant at 50 us, sensors with seeded noise; Gauss-Seidel) with standalone FMUs (C, no Python) against
today's Python FMUs, in one run on one machine: ratios beside the absolute figures.

    .venv/bin/python benchmarks/standalone_realistic.py [--python-fmus DIR] [--standalone-fmus DIR]
                                                        [--steps N] [--repeat R] [--run NAME]

* ``master``: our master (fmpy, the compiled step loop), us per base step: wall time of the stepping loop (the
  master's wall_time) and this process's CPU time of the run, median of R runs of N base steps;
* ``native host``: tests/native/host.c ``run`` of the same loop (no Python in the host; Python FMUs start
  their own interpreter), CPU time of the process per base step, a 0-step run's (loading, instantiating)
  taken off, three recorded columns; median of R;
* ``real-time factor`` of each (50 us of simulated time per base step).

Writes benchmarks/standalone_realistic.json (git-ignored) and prints a table with the load average before and
after. The issue's target: the realistic loop <= 0.35x of today's per base step.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests" / "native"))
SCENARIO = ROOT / "scenarios" / "realistic_setpoint.toml"
MODELS = ("SubmarinePlant", "SlidingPDController", "PDController", "ReferenceGenerator", "Thrusters", "Sensors")


def build(kind: str, out: Path) -> Path:
    from subcontact.build import build_all, host_platform
    build_all(out, models=list(MODELS), kind=kind, platforms=[host_platform()] if kind == "standalone" else None)
    return out


def _system(fmu_dir: Path, run_name: str):
    from subcontact.cosim.master import Master
    from subcontact.runner import closed_loop
    from subcontact.scenario import load_scenario
    scen = load_scenario(SCENARIO)
    run = next(r for r in scen.runs if r.name == run_name)
    inst, con, rec = closed_loop(scen, run, fmu_dir)
    order = Master(inst, con, rec, algorithm=scen.algorithm).check()
    return scen, sorted(inst, key=lambda i: order.index(i.name)), con, rec


def master_us_per_step(fmu_dir: Path, run_name: str, n: int, repeat: int) -> tuple[list[float], list[float]]:
    """(wall, CPU) us per base step of our master's stepping loop, R runs each."""
    from subcontact.cosim.master import Master
    scen, inst, con, rec = _system(fmu_dir, run_name)
    wall, cpu = [], []
    for _ in range(repeat):
        c0 = time.process_time()
        res = Master(inst, con, rec, algorithm=scen.algorithm).run(0.0, n * scen.step, scen.step,
                                                                   decimation=scen.decimation)
        cpu.append((time.process_time() - c0) / n * 1e6)    # (instantiation included: a few ms)
        wall.append(res.wall_time / n * 1e6)
    return wall, cpu


def _child_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def host_us_per_step(host: Path, fmu_dir: Path, run_name: str, n: int, repeat: int, tmp: Path) -> list[float]:
    """CPU us per base step of the native host (user + system time of the process), the cost of a run of 0 steps
    (loading, instantiation, initialization) taken off; three recorded columns (q.x, lambda, u.X), so that the
    figure is the loop's, not the CSV's formatting."""
    from plan import write_plan
    scen, inst, con, rec = _system(fmu_dir, run_name)
    rec = [r for r in rec if r[0] in ("q.x", "lambda", "u.X")]
    plans = {}
    for steps in (0, n):
        plans[steps] = tmp / f"plan_{fmu_dir.name}_{steps}.txt"
        write_plan(plans[steps], inst, con, rec, scen.start, scen.step, steps, tmp / f"unzipped_{fmu_dir.name}",
                   scen.algorithm)

    def cpu_of(plan: Path) -> float:
        c0 = _child_cpu()
        r = subprocess.run([str(host), "run", str(plan), str(tmp / "out.csv")], capture_output=True, text=True)
        if r.returncode != 0:
            raise SystemExit(f"native host failed on {fmu_dir}: {r.stderr[-2000:]}")
        return _child_cpu() - c0
    return [(cpu_of(plans[n]) - cpu_of(plans[0])) / n * 1e6 for _ in range(repeat)]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--python-fmus", type=Path, help="directory of Python FMUs (default: built here)")
    ap.add_argument("--standalone-fmus", type=Path, help="directory of standalone FMUs (default: built here)")
    ap.add_argument("--steps", type=int, default=20000, help="base steps of 50 us per run (default 20000: 1 s)")
    ap.add_argument("--repeat", type=int, default=3, help="runs of each (default 3)")
    ap.add_argument("--run", default="sliding_pd_retuned", help="the scenario's run (default sliding_pd_retuned)")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "standalone_realistic.json")
    a = ap.parse_args(argv)
    if a.steps % 20:
        ap.error("--steps must be a multiple of 20 (the 1 ms components' step)")
    from plan import compile_host
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="subcontact-bench-realistic-") as tmp_s:
        tmp = Path(tmp_s)
        host = compile_host(tmp)
        dirs = {"python": a.python_fmus or build("python", tmp / "python"),
                "standalone": a.standalone_fmus or build("standalone", tmp / "standalone")}
        res: dict = {"steps": a.steps, "repeat": a.repeat, "run": a.run}
        for kind, d in dirs.items():
            wall, cpu = master_us_per_step(d, a.run, a.steps, a.repeat)
            res[kind] = {"master_wall_us": wall, "master_cpu_us": cpu,
                         "host_cpu_us": host_us_per_step(host, d, a.run, a.steps, a.repeat, tmp)}
    py, sa = res["python"], res["standalone"]
    h_us = 50.0
    rows = []
    for key, what in (("master_wall_us", "realistic loop, our master, wall (us/base step)"),
                      ("master_cpu_us", "realistic loop, our master, CPU (us/base step)"),
                      ("host_cpu_us", "realistic loop, native C host, CPU (us/base step)")):
        p, s = statistics.median(py[key]), statistics.median(sa[key])
        rows += [(what, p, s), ("  real-time factor", h_us / p, h_us / s)]
    res["table"] = [{"what": w.strip(), "python": p, "standalone": s, "ratio": s / p} for w, p, s in rows]
    res["load_average"] = {"before": load_before, "after": os.getloadavg()}
    a.out.write_text(json.dumps(res, indent=1))
    print(f"{'':52s} {'Python FMUs':>12s} {'standalone':>12s} {'ratio':>8s}")
    for w, p, s in rows:
        print(f"{w:52s} {p:12.2f} {s:12.2f} {s / p:8.3f}")
    print(f"load average {load_before[0]:.2f} before, {res['load_average']['after'][0]:.2f} after; written {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
