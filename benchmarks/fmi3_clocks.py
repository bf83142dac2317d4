"""FMI 3.0 clocks against the FMI 2.0 multi-rate plan, in one run on one machine: our master's compiled loop and
the native C hosts (tests/native/host.c for FMI 2.0, tests/native/host3.c for FMI 3.0, no Python).

    .venv/bin/python benchmarks/fmi3_clocks.py [--fmus DIR] [--steps N] [--repeat R] [--callgrind] [--only KEYS]

Cases (the systems of tests/test_master_fmi3_realistic.py and tests/test_master_fmi3_paper.py):

* ``realistic2``: scenarios/realistic_setpoint.toml (run sliding_pd_retuned) on the FMI 2.0 standalone FMUs, the
  multi-rate plan (reference, controller and sensors at step multiple 20 of the plant's 50 us);
* ``realistic3``: the same on the FMI 3.0 FMUs, the controller on its 1 kHz clock, the five sensor groups on
  theirs (reference at step multiple 20); ``realistic_mixed``: FMI 2.0 plant and thrusters, the rest FMI 3.0;
* ``paper2`` / ``paper3``: the paper loop (reference, sliding PD, plant; h = 50 us), every component at every
  step: FMI 2.0 against FMI 3.0 with the controller's clock at every step (expected_step = h);
* ``paper2_100us`` / ``paper3_100us``: the controller and the reference at 100 us (step multiple 2 / clock).

Per case: the master's stepping loop, wall us per base step (its wall_time) and this thread's CPU us per step
(runs of 2N minus N steps), medians of R; with ``--callgrind``, instructions per base step (valgrind callgrind on
child processes: a run of 2M steps minus one of M, ``--cg-steps M``; deterministic, unlike timings on a shared
machine). The native hosts: CPU us per step (an N-step run minus a
0-step run, median of R) and, with ``--callgrind``, instructions per step (the two runs' totals differenced).
The FMI 2.0 and 3.0 runs of a pair give the same numbers bit for bit (the tests above).

Prints a table and writes benchmarks/fmi3_clocks.json (git-ignored). Nothing is asserted.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import resource
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "tests" / "native"))
sys.path.insert(0, str(ROOT / "benchmarks"))
MODELS = ("SubmarinePlant", "SlidingPDController", "ReferenceGenerator", "Thrusters", "Sensors")
PAIRS = (("realistic2", "realistic3"), ("realistic2", "realistic_mixed"), ("paper2", "paper3"),
         ("paper2_100us", "paper3_100us"))
CASES = ("realistic2", "realistic3", "realistic_mixed", "paper2", "paper3", "paper2_100us", "paper3_100us")
#: the FMI 3.0 cases: their FMI 2.0 twin (whose instances the native host's plan takes) and their FMI 3.0 models
FMI3_CASES = {"realistic3": ("realistic2", MODELS),
              "realistic_mixed": ("realistic2", ("ReferenceGenerator", "SlidingPDController", "Sensors")),
              "paper3": ("paper2", MODELS), "paper3_100us": ("paper2_100us", MODELS)}


def build(out: Path) -> Path:
    """The FMI 2.0 standalone FMUs in out/fmus, the FMI 3.0 ones beside (out/fmus3)."""
    from subcontact.assembly import fmi3_dir
    from subcontact.build import build_all
    from subcontact.build_fmi3 import build_all3
    d = out / "fmus"
    build_all(d, models=list(MODELS), kind="standalone", platforms=["linux64"])
    build_all3(fmi3_dir(d), models=list(MODELS), platforms=("x86_64-linux",))
    return d


def scenario_file(case: str, tmp: Path) -> tuple[Path, str]:
    """(scenario file, run name) of a case."""
    from test_master_fmi3_paper import _scenario
    from test_master_fmi3_realistic import COMPONENTS, realistic
    if case.startswith("realistic"):
        fmi3 = {"realistic2": (), "realistic3": tuple(COMPONENTS),
                "realistic_mixed": ("reference", "controller", "sensors")}[case]
        return realistic(tmp, case, fmi3, stop=1.0), "sliding_pd_retuned"
    v = 3 if case.startswith("paper3") else 2
    p = _scenario(tmp, case, v, v, v, stop=1.0)
    if not case.endswith("_100us"):
        p.write_text(p.read_text().replace("step = 1e-4\n", "step = 5e-5\n"))
    return p, "sliding_pd"


def system(case: str, fmu_dir: Path, tmp: Path):
    from subcontact.assembly import assemble
    from subcontact.scenario import load_scenario
    path, run_name = scenario_file(case, tmp)
    scen = load_scenario(path)
    run = next(r for r in scen.runs if r.name == run_name)
    return scen, assemble(scen, run, fmu_dir, warn=lambda msg: None)


def master_times(case: str, fmu_dir: Path, tmp: Path, n: int, repeat: int) -> dict:
    from fmi3_loop import per_step
    scen, cs = system(case, fmu_dir, tmp)
    return per_step(list(cs.instances), list(cs.connections), list(cs.record), scen.step, n, repeat,
                    scen.algorithm, cs.allow_unconnected)


def child(case: str, fmu_dir: Path, n: int) -> None:
    """One master run of n steps (the process callgrind watches)."""
    with tempfile.TemporaryDirectory() as d:
        scen, cs = system(case, fmu_dir, Path(d))
        m = cs.master(warn=lambda msg: None)
        m.run(scen.start, n * scen.step, scen.step)
        assert m.executor == "compiled", m.executor_reason


def callgrind_total(cmd: list[str], out: Path) -> int:
    """Instructions (Ir) callgrind counts in a run of ``cmd``."""
    args = ["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}"]
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "PYTHONHASHSEED": "0"}
    r = subprocess.run(args + cmd, capture_output=True, text=True, env=env)
    if r.returncode != 0:
        raise SystemExit(f"callgrind failed: {r.stderr[-2000:]}")
    m = re.search(r"^(?:summary|totals):\s*(\d+)", out.read_text(), re.M)
    return int(m.group(1)) if m else 0


def master_callgrind(case: str, fmu_dir: Path, n: int, tmp: Path) -> float:
    """Instructions per base step of the master's run: a child's run of 2n steps minus one of n (start-up,
    instantiation and initialization cancel; PYTHONHASHSEED=0 for the same dict layouts in both)."""
    def total(steps: int) -> int:
        cmd = [sys.executable, str(Path(__file__).resolve()), "--child", case, "--fmus", str(fmu_dir),
               "--steps", str(steps)]
        return callgrind_total(cmd, tmp / f"cg_{case}_{steps}.out")
    return (total(2 * n) - total(n)) / n


def host_plans(case: str, fmu_dir: Path, tmp: Path, n: int) -> tuple[str, dict]:
    """(which host, {steps: plan file}) of a case for the native hosts, three recorded columns."""
    from dataclasses import replace

    from plan import write_plan

    from fmi3_builds import write_plan3
    from subcontact.cosim.master import Master
    from subcontact.runner import run_system
    from subcontact.scenario import load_scenario
    fmi3 = case in FMI3_CASES
    if case == "realistic_mixed":      # host3 runs FMI 3.0 FMUs only
        return "none", {}
    two = FMI3_CASES[case][0] if fmi3 else case
    path, run_name = scenario_file(two, tmp)
    scen = load_scenario(path)
    run = next(r for r in scen.runs if r.name == run_name)
    rs = run_system(scen, run, fmu_dir)
    inst, con = list(rs.instances), list(rs.connections)
    rec = [r for r in rs.record if r[0] in ("q.x", "lambda", "u.X")]
    order = Master(inst, con, rec, algorithm=scen.algorithm, allow_unconnected=rs.allow_unconnected).check()
    inst = sorted(inst, key=lambda i: order.index(i.name))
    plans = {}
    if fmi3:
        from subcontact.assembly import fmi3_dir
        from subcontact.cosim.system import model_info
        models3 = FMI3_CASES[case][1]
        new = []
        for i in inst:
            model = Path(i.fmu).stem
            if model in models3:
                fmu = fmi3_dir(fmu_dir) / f"{model}.fmu"
                clocked = bool(model_info(fmu).clocks)
                i = replace(i, fmu=fmu, start_values=dict(i.start_values), step_multiple=1 if clocked else
                            i.step_multiple)
            new.append(i)
        inst = new
    for steps in (0, n):
        plans[steps] = tmp / f"plan_{case}_{steps}.txt"
        if fmi3:
            write_plan3(plans[steps], inst, con, rec, scen.start, scen.step, steps, tmp / f"u_{case}")
        else:
            write_plan(plans[steps], inst, con, rec, scen.start, scen.step, steps, tmp / f"u_{case}", scen.algorithm)
    return ("host3" if fmi3 else "host"), plans


def _child_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def host_figures(exe: Path, plans: dict, n: int, repeat: int, tmp: Path, cg: bool) -> dict:
    def cpu(plan: Path) -> float:
        c0 = _child_cpu()
        r = subprocess.run([str(exe), "run", str(plan), str(tmp / "out.csv")], capture_output=True, text=True)
        if r.returncode != 0:
            raise SystemExit(f"{exe.name} failed: {r.stderr[-2000:]}")
        return _child_cpu() - c0
    out: dict = {"cpu_us_per_step": statistics.median((cpu(plans[n]) - cpu(plans[0])) / n * 1e6
                                                     for _ in range(repeat))}
    if cg:
        a = callgrind_total([str(exe), "run", str(plans[n]), str(tmp / "out.csv")], tmp / "cg_h1.out")
        b = callgrind_total([str(exe), "run", str(plans[0]), str(tmp / "out.csv")], tmp / "cg_h0.out")
        out["instructions_per_step"] = (a - b) / n
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fmus", type=Path, help="our FMI 2.0 standalone FMUs, the FMI 3.0 ones in DIR3 beside "
                                              "(default: built here)")
    ap.add_argument("--steps", type=int, default=20000, help="base steps per run (a multiple of 20; default 20000)")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--callgrind", action="store_true", help="also valgrind callgrind instruction counts")
    ap.add_argument("--cg-steps", type=int, default=4000, help="base steps of the callgrind runs (default 4000)")
    ap.add_argument("--only", default="", help="comma-separated cases")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "fmi3_clocks.json")
    a = ap.parse_args(argv)
    if a.child:
        child(a.child, a.fmus, a.steps)
        return 0
    cases = [c for c in CASES if not a.only or c in a.only.split(",")]
    from plan import compile_host

    from fmi3_builds import compile_host3
    load_before = os.getloadavg()
    res: dict = {"steps": a.steps, "repeat": a.repeat, "cases": {}}
    with tempfile.TemporaryDirectory(prefix="subcontact-bench-fmi3-") as tmp_s:
        tmp = Path(tmp_s)
        fmu_dir = a.fmus or build(tmp)
        hosts = {"host": compile_host(tmp), "host3": compile_host3(tmp)}
        for case in cases:
            r = {"master": master_times(case, fmu_dir, tmp, a.steps, a.repeat)}
            if a.callgrind:
                r["master"]["instructions_per_step"] = master_callgrind(case, fmu_dir, a.cg_steps, tmp)
            which, plans = host_plans(case, fmu_dir, tmp, a.steps)
            if plans:
                r[which] = host_figures(hosts[which], plans, a.steps, a.repeat, tmp, False)
                if a.callgrind:
                    _, cg_plans = host_plans(case, fmu_dir, tmp, a.cg_steps)
                    r[which]["instructions_per_step"] = host_figures(hosts[which], cg_plans, a.cg_steps, 1, tmp,
                                                                     True)["instructions_per_step"]
            res["cases"][case] = r
    res["load_average"] = {"before": load_before, "after": os.getloadavg()}
    a.out.write_text(json.dumps(res, indent=1))
    rows = [("master wall us/step", "master", "us_per_step"), ("master CPU us/step", "master", "cpu_us_per_step"),
            ("master instructions/step", "master", "instructions_per_step"),
            ("native host CPU us/step", "host*", "cpu_us_per_step"),
            ("native host instructions/step", "host*", "instructions_per_step")]
    for two, three in PAIRS:
        if two not in res["cases"] or three not in res["cases"]:
            continue
        print(f"\n{two} -> {three}")
        for label, who, key in rows:
            x = res["cases"][two].get("host" if who == "host*" else who, {}).get(key)
            y = res["cases"][three].get("host3" if who == "host*" else who, {}).get(key)
            if x is not None and y is not None:
                print(f"  {label:32s} {x:14.2f} {y:14.2f}   ratio {y / x:6.3f}")
    print(f"\nload average {load_before[0]:.2f} before, {res['load_average']['after'][0]:.2f} after; written {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
