"""Our FMI 3.0 FMUs in fmusim (the Modelica Association's FMI importer from the Reference FMUs) against the
same FMUs driven through fmpy's FMU3Slave with fmusim's call sequence (docs/crosscheck.md, "fmusim").

    .venv/bin/python docs/fmusim_report.py --fmusim /tmp/fmusim_c/out/fmusim [--fmus build/fmus3] [--steps 400]

Per FMU: fmusim runs it (``--interface-type cs``, a step of H = 50 us, constant inputs as start values;
the clocked controller with ``--event-mode-used`` and its clock ``sample`` from an input file), writes its
outputs (CSV, ``%.16g``) and its final FMU state (``--final-fmu-state-file``, the FMU's serialized bytes).
fmpy drives the same binary with the same calls (start values, initialization, doStep from t_k = k H with
the step t_{k+1} - t_k, for the controller the event mode at each tick) and records the same outputs.
Printed: the largest difference of every output over the run (absolute, and relative to the output's
largest magnitude), whether fmusim's text equals fmpy's values written as fmusim writes them (%.16g),
and whether the final FMU states are the same bytes.
"""

from __future__ import annotations

import argparse
import csv
import math
import subprocess
import tempfile
from pathlib import Path

import numpy as np

H = 5e-5
PLANT_U = (-300.0, 0.0, 500.0, 0.0, -50.0, 0.0)
#: constant inputs per model (start values): what fmusim is given with --start-value
CASES = {
    "SubmarinePlant": {"u": PLANT_U},
    "ReferenceGenerator": {},
    "Thrusters": {"u": PLANT_U},
    "Sensors": {"q": (2.0, 0.0, 1.0, 0.0, 0.05, 0.0), "v": (0.0, 0.0, 0.01, 0.0, 0.0, 0.0), "lambda": 170.0},
    "SlidingPDController": {"q": (2.0, 0.0, 1.0, 0.0, 0.05, 0.0), "q_d": (2.0, 0.0, 1.5, 0.0, 0.0, 0.0),
                            "lambda": 150.0, "lambda_d": 170.0, "expected_step": H},
    "PDController": {"q": (2.0, 0.0, 1.0, 0.0, 0.05, 0.0), "q_d": (2.0, 0.0, 1.5, 0.0, 0.0, 0.0),
                     "lambda": 150.0, "lambda_d": 170.0, "expected_step": H},
    "ApproachPushController": {"q": (2.0, 0.0, 0.997, 0.0, 0.0, 0.0), "v": (0.0, 0.0, 0.02, 0.0, 0.0, 0.0),
                               "q_d": (2.0, 0.0, 1.0, 0.0, 0.0, 0.0), "lambda_d": 170.0, "expected_step": H},
}


def _text(v) -> str:
    return " ".join(repr(float(x)) for x in v) if isinstance(v, (list, tuple)) else repr(float(v))


def run_fmusim(exe: Path, fmu: Path, starts: dict, n: int, work: Path, clocked: bool):
    out, state = work / f"{fmu.stem}.csv", work / f"{fmu.stem}.state"
    cmd = [str(exe), "--interface-type", "cs", "--stop-time", repr(n * H), "--output-interval", repr(H),
           "--output-file", str(out), "--final-fmu-state-file", str(state)]
    for k, v in starts.items():
        cmd += ["--start-value", k, _text(v)]
    if clocked:
        # the clock ticks at t_k = k H, k >= 1: two rows per tick (inactive, then active), so that fmusim
        # sees a change of the clock at every t_k and sets it in event mode
        inp = work / f"{fmu.stem}_clock.csv"
        rows = ["time,sample", "0,0"] + [f"{repr(k * H)},{v}" for k in range(1, n + 1) for v in (0, 1)]
        inp.write_text("\n".join(rows) + "\n")
        cmd += ["--event-mode-used", "--input-file", str(inp)]
    p = subprocess.run(cmd + [str(fmu)], capture_output=True, text=True)
    if p.returncode != 0:
        return None, None, (p.stdout + p.stderr).strip()
    with open(out) as fh:
        rows = list(csv.reader(fh))
    header, body = rows[0], rows[1:]
    last: dict[str, list[str]] = {}
    for r in body:                       # after an event, fmusim records the time again: keep the last row
        last[r[0]] = r
    return header, list(last.values()), state.read_bytes()


def run_fmpy(fmu: Path, starts: dict, n: int, work: Path, clocked: bool, names):
    from fmpy import extract, read_model_description
    from fmpy.fmi3 import FMU3Slave
    md = read_model_description(str(fmu))
    var = {v.name: v for v in md.modelVariables}
    s = FMU3Slave(guid=md.guid, unzipDirectory=extract(str(fmu), unzipdir=str(work / f"{fmu.stem}_x")),
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName=fmu.stem)
    s.instantiate(eventModeUsed=clocked)
    for k, v in starts.items():
        vals = list(v) if isinstance(v, (list, tuple)) else [v]
        s.setFloat64([var[k].valueReference], [float(x) for x in vals])
    s.enterInitializationMode(startTime=0.0)
    s.exitInitializationMode()
    if clocked:
        s.updateDiscreteStates()
        s.enterStepMode()

    def sample():
        out = []
        for name in names:
            v = var[name]
            m = int(np.prod(v.shape)) if getattr(v, "shape", None) else 1
            out.append(s.getFloat64([v.valueReference], nValues=m))
        return out
    rows = [sample()]
    clock = var["sample"].valueReference if clocked else None
    for k in range(n):
        t, t1 = k * H, (k + 1) * H
        s.doStep(currentCommunicationPoint=t, communicationStepSize=t1 - t)
        if clocked:
            s.enterEventMode()
            s.setClock([clock], [True])
            s.updateDiscreteStates()
            s.enterStepMode()
        rows.append(sample())
    state = s.serializeFMUState(s.getFMUState())
    s.terminate()
    s.freeInstance()
    return rows, bytes(state)


def compare(exe: Path, fmu: Path, n: int, work: Path) -> None:
    clocked = fmu.stem.endswith("Controller")
    starts = CASES[fmu.stem]
    header, rows, state = run_fmusim(exe, fmu, starts, n, work, clocked)
    if header is None:
        print(f"{fmu.stem}: fmusim failed: {state}")
        return
    names = header[1:]
    ours, our_state = run_fmpy(fmu, starts, n, work, clocked, names)
    print(f"{fmu.stem}: {len(rows)} rows (fmusim) / {len(ours)} (fmpy), {len(names)} outputs, "
          f"{'clock sample at every step' if clocked else 'unclocked'}")
    same_text = True
    for j, name in enumerate(names):
        a = np.array([[float(x) for x in r[j + 1].split()] for r in rows])
        b = np.array([list(r[j]) for r in ours])
        txt = all(" ".join("%.16g" % x for x in ours[i][j]) == rows[i][j + 1] for i in range(len(rows)))
        same_text &= txt
        scale = float(np.max(np.abs(b))) if b.size else 0.0
        d = float(np.max(np.abs(a - b))) if a.shape == b.shape else math.nan
        print(f"  {name:10s} max |fmusim - fmpy| {d:.3g} (relative {d / scale if scale else 0.0:.3g}); "
              f"text {'equal' if txt else 'DIFFERS'}")
    print(f"  outputs as text: {'all equal' if same_text else 'some differ'}; final FMU state "
          f"({len(our_state)} bytes): {'the same bytes' if state == our_state else 'DIFFERENT bytes'}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fmusim", required=True, help="the fmusim executable")
    ap.add_argument("--fmus", default="build/fmus3", help="directory of our FMI 3.0 FMUs")
    ap.add_argument("--steps", type=int, default=400)
    a = ap.parse_args(argv)
    print(subprocess.run([a.fmusim, "--version"], capture_output=True, text=True).stdout.strip())
    with tempfile.TemporaryDirectory() as tmp:
        for model in CASES:
            compare(Path(a.fmusim), Path(a.fmus) / f"{model}.fmu", a.steps, Path(tmp))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
