"""Standalone FMUs (C, no Python) against today's Python FMUs, in one run on one machine: ratios beside the
absolute figures.

    .venv/bin/python benchmarks/standalone.py [--python-fmus DIR] [--standalone-fmus DIR] [--n N] [--repeat R]

* ``native doStep``: ns per fmi2DoStep of each FMU of the paper loop in the native C host (tests/native/host.c
  ``bench``: this thread's CPU time, median of 5 x N calls), both kinds of FMU;
* ``b``: the paper set-point co-simulation (scenarios/paper_setpoint.toml, sliding PD, h = 50 us) with our
  master, us per step: the stepping loop's wall time (the master's wall_time) and the run's CPU time, median of
  R runs, both kinds;
* ``real-time factor`` of (b);
* ``size``: each FMU file's bytes.

Writes benchmarks/standalone.json (git-ignored) and prints a table. The issue's targets: plant and controller
doStep <= 0.25x, (b) <= 0.35x, each standalone FMU <= 300 KB.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))
SCENARIO = ROOT / "scenarios" / "paper_setpoint.toml"
PAPER = ("SubmarinePlant", "SlidingPDController", "PDController", "ReferenceGenerator")


def build(kind: str, out: Path) -> Path:
    from subcontact.build import build_all
    build_all(out, models=list(PAPER), kind=kind, platforms=["linux64"])
    return out


def b_us_per_step(fmu_dir: Path, n: int, repeat: int) -> tuple[list[float], list[float]]:
    """(wall, CPU) us per step of (b), R runs each: the stepping loop's wall time (the master's wall_time) and this
    process's CPU time of the run (instantiation included), which a loaded machine inflates less."""
    from subcontact.cosim.master import Master
    from subcontact.runner import closed_loop
    from subcontact.scenario import load_scenario
    scen = load_scenario(SCENARIO)
    run = next(r for r in scen.runs if r.name == "sliding_pd")
    inst, con, rec = closed_loop(scen, run, fmu_dir)
    wall, cpu = [], []
    for _ in range(repeat):
        c0 = time.process_time()
        res = Master(inst, con, rec, algorithm=scen.algorithm).run(0.0, n * scen.step, scen.step, decimation=20)
        cpu.append((time.process_time() - c0) / n * 1e6)
        wall.append(res.wall_time / n * 1e6)
    return wall, cpu


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--python-fmus", type=Path, help="directory of Python FMUs (default: built here)")
    ap.add_argument("--standalone-fmus", type=Path, help="directory of standalone FMUs (default: built here)")
    ap.add_argument("--n", type=int, default=20000, help="steps of (b) and calls per native timing (default 20000)")
    ap.add_argument("--repeat", type=int, default=3, help="runs of (b) (default 3)")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "standalone.json")
    a = ap.parse_args(argv)
    from run import native_calls  # benchmarks/run.py: the native host's bench mode on the paper plan
    with tempfile.TemporaryDirectory(prefix="subcontact-bench-standalone-") as tmp:
        dirs = {"python": a.python_fmus or build("python", Path(tmp) / "python"),
                "standalone": a.standalone_fmus or build("standalone", Path(tmp) / "standalone")}
        res: dict = {"n": a.n, "repeat": a.repeat}
        for kind, d in dirs.items():
            calls = native_calls(d, a.n)
            res[kind] = {
                "doStep_ns": {m: calls[f"{inst} doStep"] for inst, m in
                              (("plant", "SubmarinePlant"), ("controller", "SlidingPDController"),
                               ("reference", "ReferenceGenerator"), ("pd_alone", "PDController"))
                              if f"{inst} doStep" in calls},
                **dict(zip(("b_us", "b_cpu_us"), b_us_per_step(d, a.n, a.repeat))),
                "size_bytes": {m: (d / f"{m}.fmu").stat().st_size for m in PAPER},
            }
    py, sa = res["python"], res["standalone"]
    h_us = 50.0
    rows = []
    for m in sorted(set(py["doStep_ns"]) & set(sa["doStep_ns"])):
        rows.append((f"native doStep {m} (ns)", py["doStep_ns"][m], sa["doStep_ns"][m]))
    bp, bs = statistics.median(py["b_us"]), statistics.median(sa["b_us"])
    rows.append(("(b) paper loop, our master, wall (us/step)", bp, bs))
    rows.append(("(b) real-time factor", h_us / bp, h_us / bs))
    cp, cs = statistics.median(py["b_cpu_us"]), statistics.median(sa["b_cpu_us"])
    rows.append(("(b) paper loop, our master, CPU (us/step)", cp, cs))
    rows.append(("(b) real-time factor on CPU time", h_us / cp, h_us / cs))
    for m in PAPER:
        rows.append((f"size {m} (KB)", py["size_bytes"][m] / 1024, sa["size_bytes"][m] / 1024))
    res["table"] = [{"what": w, "python": p, "standalone": s, "ratio": s / p} for w, p, s in rows]
    res["load_average"] = os.getloadavg()
    a.out.write_text(json.dumps(res, indent=1))
    print(f"{'':44s} {'Python FMUs':>12s} {'standalone':>12s} {'ratio':>8s}")
    for w, p, s in rows:
        print(f"{w:44s} {p:12.2f} {s:12.2f} {s / p:8.3f}")
    print(f"load average {res['load_average'][0]:.2f}; written {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
