"""The master's step loop with FMI 3.0 support against the FMI 2.0 path, in one run on one machine.

    .venv/bin/python benchmarks/fmi3_loop.py --fmus DIR [--fmi3] [--n N] [--repeat R] [--only KEYS]

* ``b``: the paper set-point co-simulation (scenarios/paper_setpoint.toml, sliding PD, h = 50 us) on the FMI 2.0
  FMUs in DIR (standalone ones: ``subcontact build``), our master's compiled loop, us per step (the stepping
  loop only: the master's wall_time), median of R runs. Run it with this checkout and with another (e.g.
  ``/work/main/.venv/bin/python benchmarks/fmi3_loop.py ...``) to compare the FMI 2.0 path's cost: the script
  uses only the API both have.
* ``b_multirate``: the same with the controller and the reference at 100 us (step multiple 2: within the
  sampled force-loop bound of 151 us), FMI 2.0.
* ``fmi3_arrays``: our FMI 2.0 plant driving the FMI 3.0 test state space (tests/fmi3_models: x' = A x + B u,
  u = q[6], x[2]) and the clocked test counter (1 ms), us per step; needs a C compiler.
* ``b2_100us`` / ``b3`` / ``b3_mixed`` (with ``--fmi3``: our FMI 3.0 builds in DIR3 beside DIR, as scenarios
  take them): the paper loop of tests/test_master_fmi3_paper.py, FMI 2.0 with the controller and reference
  at step multiple 2, the same with the FMI 3.0 plant, reference and clocked controller (100 us clock), and
  the FMI 2.0 plant with the FMI 3.0 reference and controller.

Prints one JSON object. Nothing is asserted; figures vary with the machine's load: compare ratios of one run.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SCENARIO = ROOT / "scenarios" / "paper_setpoint.toml"


def _paper(fmu_dir: Path, controller_multiple: int = 1):
    from subcontact.cosim.master import Instance
    from subcontact.runner import closed_loop
    from subcontact.scenario import load_scenario
    scen = load_scenario(SCENARIO)
    run = next(r for r in scen.runs if r.name == "sliding_pd")
    inst, con, rec = closed_loop(scen, run, fmu_dir)
    if controller_multiple != 1:
        extra = {"controller": {"expected_step": controller_multiple * scen.step}}
        inst = [Instance(i.name, i.fmu, {**i.start_values, **extra.get(i.name, {})},
                         step_multiple=controller_multiple) if i.name in ("controller", "reference") else i
                for i in inst]
    return scen, inst, con, rec


def per_step(inst, con, rec, h: float, n: int, repeat: int, algorithm: str = "gauss-seidel", allow=()) -> dict:
    """us per step: the stepping loop's wall time (the master's wall_time) and, less sensitive to a loaded
    machine, this thread's CPU time per step from a run of 2n steps minus a run of n (the fixed costs
    cancel); medians of ``repeat``."""
    import time

    from subcontact.cosim.master import Master
    out, cpu, executor = [], [], None

    def one(steps):
        m = Master(inst, con, rec, algorithm=algorithm, allow_unconnected=allow, warn=lambda msg: None)
        t = time.thread_time()
        res = m.run(0.0, steps * h, h, decimation=20)
        return m, res, time.thread_time() - t
    for _ in range(repeat):
        m, res, c1 = one(n)
        _, _, c2 = one(2 * n)
        out.append(res.wall_time / n * 1e6)
        cpu.append((c2 - c1) / n * 1e6)
        executor = m.executor
    return {"us_per_step": statistics.median(out), "cpu_us_per_step": statistics.median(cpu), "runs": out,
            "executor": executor}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fmus", type=Path, required=True, help="our FMI 2.0 FMUs (subcontact build --out DIR)")
    ap.add_argument("--fmi3", action="store_true", help="also the FMI 3.0 paper loops (FMUs in DIR3 beside DIR)")
    ap.add_argument("--n", type=int, default=20000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--only", default="", help="comma-separated keys")
    args = ap.parse_args(argv)
    only = set(filter(None, args.only.split(",")))
    res: dict = {"python": sys.executable}
    if not only or "b" in only:
        scen, inst, con, rec = _paper(args.fmus)
        res["b"] = per_step(inst, con, rec, scen.step, args.n, args.repeat, scen.algorithm)
    if not only or "b_multirate" in only:
        scen, inst, con, rec = _paper(args.fmus, 2)
        res["b_multirate"] = per_step(inst, con, rec, scen.step, args.n, args.repeat, scen.algorithm)
    if (not only or "fmi3_arrays" in only) and (ROOT / "tests" / "fmi3_models").is_dir():
        sys.path.insert(0, str(ROOT / "tests"))
        try:
            from fmi3_models.build import build
            from subcontact.cosim.master import Connection, Instance
        except ImportError as exc:        # a checkout without FMI 3.0 support
            res["fmi3_arrays"] = {"skipped": str(exc)}
        else:
            with tempfile.TemporaryDirectory() as d:
                ss, cnt = build("StateSpace", Path(d)), build("ClockedCounter", Path(d))
                names = ("x", "y", "z", "phi", "theta", "psi")
                cons = [Connection(f"plant.q.{e}", f"ss.u[{i}]") for i, e in enumerate(names, 1)]
                cons.append(Connection("plant.q.z", "c.increment"))
                inst = [Instance("plant", args.fmus / "SubmarinePlant.fmu"),
                        Instance("ss", ss, {"A": [0.0, 1.0, -4.0, -0.4], "B": [0.1] * 12, "x0": [1.0, 0.0]}),
                        Instance("c", cnt, {"period": 1e-3})]
                rec = [("x1", "ss.x[1]"), ("count", "c.count"), ("q.x", "plant.q.x")]
                res["fmi3_arrays"] = per_step(inst, cons, rec, 5e-5, args.n, args.repeat, allow=["plant.*"])
    if args.fmi3:
        sys.path.insert(0, str(ROOT / "tests"))
        from subcontact.assembly import assemble
        from subcontact.scenario import load_scenario
        from test_master_fmi3_paper import _scenario
        with tempfile.TemporaryDirectory() as d:
            for key, fmi in (("b2_100us", (2, 2, 2)), ("b3", (3, 3, 3)), ("b3_mixed", (3, 3, 2))):
                if only and key not in only:
                    continue
                scen = load_scenario(_scenario(Path(d), key, *fmi))
                run = next(r for r in scen.runs if r.name == "sliding_pd")
                cs = assemble(scen, run, args.fmus, warn=lambda msg: None)
                res[key] = per_step(list(cs.instances), list(cs.connections), list(cs.record), scen.step, args.n,
                                    args.repeat)
    print(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
