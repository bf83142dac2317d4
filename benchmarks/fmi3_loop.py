"""The master's step loop with FMI 3.0 support against the FMI 2.0 path, in one run on one machine.

    .venv/bin/python benchmarks/fmi3_loop.py --fmus DIR [--fmus3 DIR] [--n N] [--repeat R] [--json OUT]

* ``b``: the paper set-point co-simulation (scenarios/paper_setpoint.toml, sliding PD, h = 50 us) on the FMI 2.0
  FMUs in DIR (standalone ones: ``subcontact build``), our master's compiled loop, us per step (the stepping
  loop only: the master's wall_time), median of R runs. Run it with this checkout and with another (e.g.
  ``/work/main/.venv/bin/python benchmarks/fmi3_loop.py ...``) to compare the FMI 2.0 path's cost: the script
  uses only the API both have.
* ``b_multirate``: the same with the controller and the reference at 100 us (step multiple 2: within the
  sampled force-loop bound of 151 us), FMI 2.0.
* ``fmi3_arrays``: our FMI 2.0 plant driving the FMI 3.0 test state space (tests/fmi3_models: x' = A x + B u,
  u = q[6], x[2]) and the clocked test counter (1 ms), us per step; needs a C compiler.
* ``b3`` / ``b3_mixed`` (with ``--fmus3``, our FMI 3.0 builds): the paper loop with the FMI 3.0 plant and the
  clocked FMI 3.0 controller (1 ms), and the FMI 2.0 plant with that controller.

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
    from subcontact.cosim.master import Master
    out, executor = [], None
    for _ in range(repeat):
        m = Master(inst, con, rec, algorithm=algorithm, allow_unconnected=allow, warn=lambda msg: None)
        res = m.run(0.0, n * h, h, decimation=20)
        out.append(res.wall_time / n * 1e6)
        executor = m.executor
    return {"us_per_step": statistics.median(out), "runs": out, "executor": executor}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fmus", type=Path, required=True, help="our FMI 2.0 FMUs (subcontact build --out DIR)")
    ap.add_argument("--fmus3", type=Path, help="our FMI 3.0 FMUs (subcontact build --fmi 3 --out DIR)")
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
    if args.fmus3 is not None:
        from fmi3_loop_paper import paper3   # beside this file: the FMI 3.0 paper loops
        for key, mixed in (("b3", False), ("b3_mixed", True)):
            if not only or key in only:
                inst, con, rec, h = paper3(args.fmus, args.fmus3, mixed=mixed)
                res[key] = per_step(inst, con, rec, h, args.n, args.repeat)
    print(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
