"""FMI cross-check style reference files per FMU: ``<Model>_in.csv``, ``<Model>_ref.csv``, ``<Model>_ref.opt``.

Made by ``subcontact reference-files``: each FMU is simulated alone with ``fmpy.simulate_fmu`` over
0.05 s at a 5e-5 s step from the inputs in ``_in.csv`` (the plant: a constant push into the wall plus a
heave command; the controllers, thrusters and sensors: plant measurements, references and commands recorded
from the paper set-point's sliding-PD run, co-simulated by :func:`subcontact.pipeline.simulate_run`; the
reference generator has no inputs).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from . import registry
from .build import repo_root
from .fmu_glue.specs import Q_NAMES, U_NAMES, V_NAMES

__all__ = ["make_reference_files", "REF_OPTIONS", "model_inputs"]

REF_OPTIONS = {"StartTime": 0.0, "StopTime": 0.05, "StepSize": 5e-5, "RelTol": 1e-6}
FOLDERS = registry.FOLDERS


def _times():
    n = int(round((REF_OPTIONS["StopTime"] - REF_OPTIONS["StartTime"]) / REF_OPTIONS["StepSize"]))
    return REF_OPTIONS["StartTime"] + REF_OPTIONS["StepSize"] * np.arange(n + 1)


_LOOP: dict = {}


def _closed_loop_samples(fmu_dir: Path):
    """Every communication point of the paper set-point's sliding-PD run over the reference files'
    interval, co-simulated by the one run path (our FMUs under our master), once per FMU directory."""
    key = str(Path(fmu_dir).resolve())
    if key not in _LOOP:
        from .api import load
        from .cosim.outcome import Status
        from .pipeline import simulate_run
        scen = load("paper_setpoint", overrides={"experiment.stop": REF_OPTIONS["StopTime"],
                                                 "experiment.step": REF_OPTIONS["StepSize"],
                                                 "experiment.decimation": 1})
        run = next(r for r in scen.runs if r.name == "sliding_pd")
        out = simulate_run(scen, run, Path(fmu_dir))
        if out.status is not Status.COMPLETED:
            raise RuntimeError(f"the reference files' closed loop did not complete: {out.summary['status']}")
        _LOOP[key] = out.result
    return _LOOP[key]


def model_inputs(model: str, fmu_dir: Path):
    """(names, rows) of the input signals of one FMU's reference simulation, or None."""
    t = _times()
    if model == "SubmarinePlant":
        names = [f"u.{n}" for n in U_NAMES]
        rows = np.zeros((len(t), 6))
        rows[:, 0] = -170.0          # push into the wall (X < 0 along n = +x)
        rows[:, 2] = 500.0 * (t > 0.01)
        return names, np.column_stack([t, rows])
    if registry.entry(model).has_inputs:
        # the others: recorded from the paper set-point (RexROV on the wall, z 1 -> 1.5 m, theta 5 -> 0 deg,
        # lambda_d = 170 N) in closed loop with the sliding PD
        res = _closed_loop_samples(fmu_dir)
        if model == "Thrusters":     # the sliding PD's commanded wrench (saturates RexROV's thrusters)
            names = [f"u.{n}" for n in U_NAMES]
        elif model == "Sensors":     # the plant's outputs
            names = [f"q.{n}" for n in Q_NAMES] + [f"v.{n}" for n in V_NAMES] + ["lambda"]
        else:
            names = ([f"q.{n}" for n in Q_NAMES] + [f"v.{n}" for n in V_NAMES] + ["lambda"]
                     + [f"q_d.{n}" for n in Q_NAMES] + [f"q_dot_d.{n}" for n in Q_NAMES] + ["lambda_d"])
        return names, np.column_stack([t] + [res[n] for n in names])
    return None


def model_outputs(model: str) -> list[str]:
    if model == "SubmarinePlant":
        return [f"q.{n}" for n in Q_NAMES] + [f"v.{n}" for n in V_NAMES] + ["lambda", "varphi"]
    if model == "ReferenceGenerator":
        return [f"q_d.{n}" for n in Q_NAMES] + [f"q_dot_d.{n}" for n in Q_NAMES] + ["lambda_d"]
    if model == "Thrusters":
        return [f"tau.{n}" for n in U_NAMES] + [f"f.{i}" for i in range(8)] + ["saturated_fraction"]
    if model == "Sensors":
        return [f"q_m.{n}" for n in Q_NAMES] + [f"v_m.{n}" for n in V_NAMES] + ["lambda_m"]
    extra = ["mode"] if model == "ApproachPushController" else []
    return [f"u.{n}" for n in U_NAMES] + [f"S_qp.{n}" for n in Q_NAMES] + ["S_qF"] + extra


def simulate_alone(model: str, fmu: Path):
    """Simulate one FMU with fmpy.simulate_fmu from its _in signals; returns (names, rows)."""
    from fmpy import simulate_fmu
    inp = model_inputs(model, Path(fmu).parent)
    kw = {}
    if inp is not None:
        names, rows = inp
        dtype = [("time", np.float64)] + [(n, np.float64) for n in names]
        kw["input"] = np.array([tuple(r) for r in rows], dtype=dtype)
    outs = model_outputs(model)
    from .cosim import fmilog
    try:
        res = simulate_fmu(str(fmu), start_time=REF_OPTIONS["StartTime"], stop_time=REF_OPTIONS["StopTime"],
                           step_size=REF_OPTIONS["StepSize"], output_interval=REF_OPTIONS["StepSize"],
                           output=outs, fmi_type="CoSimulation", **kw)
    finally:
        fmilog.claim()    # simulate_fmu pointed fmpy's process-wide logger proxy at its own, now freed, callback
    return ["time"] + outs, np.column_stack([res[c] for c in ["time"] + outs])


def make_reference_files(fmu_dir: Path, out_dirs: dict[str, Path] | None = None) -> list[Path]:
    from .results import write_csv_atomic
    written = []
    for model, folder in FOLDERS.items():
        out = Path(out_dirs[model]) if out_dirs else repo_root() / folder
        out.mkdir(parents=True, exist_ok=True)
        inp = model_inputs(model, fmu_dir)
        if inp is not None:
            names, rows = inp
            write_csv_atomic(out / f"{model}_in.csv", ["time"] + names, rows)
            written.append(out / f"{model}_in.csv")
        cols, data = simulate_alone(model, Path(fmu_dir) / f"{model}.fmu")
        write_csv_atomic(out / f"{model}_ref.csv", cols, data)
        (out / f"{model}_ref.opt").write_text("".join(f"{k}, {v}\n" for k, v in REF_OPTIONS.items()))
        written += [out / f"{model}_ref.csv", out / f"{model}_ref.opt"]
    return written


def crosscheck_export(out_root: Path, fmu_dir: Path) -> list[Path]:
    """The modelica/fmi-cross-check layout, one folder per FMU:
    ``fmus/2.0/cs/linux64/subcontact/<version>/<Model>/{<Model>.fmu, _in.csv, _ref.csv, _ref.opt, ReadMe.md}``.
    """
    import shutil

    from . import __version__
    base = Path(out_root) / "fmus" / "2.0" / "cs" / "linux64" / "subcontact" / __version__
    dirs = {m: base / m for m in FOLDERS}
    written = make_reference_files(fmu_dir, dirs)
    for model, d in dirs.items():
        shutil.copyfile(Path(fmu_dir) / f"{model}.fmu", d / f"{model}.fmu")
        readme = d / "ReadMe.md"
        inputs = model_inputs(model, fmu_dir)
        readme.write_text(
            f"# {model}\n\n"
            f"Exported by subcontact {__version__} (pythonfmu 0.7.0; needs a Python 3.11+ with numpy at run time).\n\n"
            f"Simulated alone with fmpy.simulate_fmu from {REF_OPTIONS['StartTime']} to {REF_OPTIONS['StopTime']} s, "
            f"communication step {REF_OPTIONS['StepSize']} s"
            + (f", inputs from `{model}_in.csv` ({len(inputs[0])} signals)" if inputs else ", no inputs")
            + f". `{model}_ref.csv` holds the outputs {', '.join(model_outputs(model))}.\n\n"
            "See https://github.com/modelica/fmi-cross-check for the layout rules; compare a result with "
            "`fmpy.util.validate_result`.\n")
        written += [d / f"{model}.fmu", readme]
    return written
