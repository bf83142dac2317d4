"""Scoring in another co-simulation engine (``subcontact score --engine libcosim|ecos``): each run of the
battery exported as an SSP archive (:func:`subcontact.ssp.export_ssp`) and run by the engine in its own
process, the same way the cross-check runs it (:func:`subcontact.crosscheck.run_isolated`; docs/crosscheck.md),
recording the columns our master would record; the row's metrics are then computed by the same functions
as for our engine's rows (metrics.summarize, sweep_metrics, score_metrics).

What the engines can run: both are fixed-step Jacobi masters of FMI 2.0 co-simulation FMUs. So a run is put
on the Jacobi scheme (``experiment.algorithm = "jacobi"``: the controllers' stability checks are told so too),
and a task is skipped, its rows saying why, when its system has an FMI 3.0 component (our FMI 3.0 FMUs,
clocks), when its scenario refuses the Jacobi scheme (a step beyond the Jacobi force-loop bound), or, under
ecos, which steps every FMU at the one base step, a component at its own step (the real vehicle's tasks).
libcosim takes a component's own step from the SSP (the OSP annotation StepSizeHint, added to the exported
archive here) with our master's multi-rate semantics (docs/multirate.md).
"""

from __future__ import annotations

import math
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from ..cosim.outcome import CosimResult, Status

__all__ = ["ENGINES", "OURS", "JACOBI", "engine_problem", "run_engine_tasks"]

#: the engines a score can run in: ours (the default) and the two that the cross-check compares with
OURS = "subcontact"
ENGINES = (OURS, "libcosim", "ecos")
#: the override that puts a run on the engines' scheme
JACOBI = 'experiment.algorithm="jacobi"'


#: the engines that take a component's own step from the SSP (libcosim: the OSP annotation StepSizeHint, with
#: docs/multirate.md's semantics, tests/test_multirate_libcosim.py); ecos steps every FMU at the base step
MULTIRATE = ("libcosim",)


def engine_problem(engine: str, scen, run) -> str:
    """Why ``engine`` cannot run ``run`` of ``scen`` ('' when it can)."""
    if engine == OURS:
        return ""
    for c in scen.system_of(run).components:
        if c.fmi == 3:
            return (f"{engine} runs FMI 2.0 co-simulation FMUs only; component '{c.name}' is FMI 3.0")
        if (engine not in MULTIRATE and c.step is not None
                and not math.isclose(c.step, scen.step, rel_tol=1e-12)):
            return (f"{engine} steps every FMU at the one base step of the SSP; component '{c.name}' runs at its "
                    f"own step {c.step:g} s (base {scen.step:g} s)")
    return ""


def _with_step_hints(ssp: Path, steps: dict[str, float]) -> None:
    """Give the SSP's components that run at their own step libcosim's annotation of it (osp:StepSizeHint in
    an annotation of type com.opensimulationplatform), in place."""
    import zipfile

    from lxml import etree

    from ..ssp.common import NS
    with zipfile.ZipFile(ssp) as z:
        items = [(i, z.read(i.filename)) for i in z.infolist()]
    out = []
    for info, data in items:
        if info.filename == "SystemStructure.ssd":
            root = etree.fromstring(data)
            for comp in root.iter(f"{{{NS['ssd']}}}Component"):
                h = steps.get(comp.get("name"))
                if h is None:
                    continue
                anns = comp.find(f"{{{NS['ssd']}}}Annotations")
                if anns is None:
                    anns = etree.SubElement(comp, f"{{{NS['ssd']}}}Annotations")
                ann = etree.SubElement(anns, f"{{{NS['ssc']}}}Annotation", type="com.opensimulationplatform")
                etree.SubElement(ann, f"{{{NS['osp']}}}StepSizeHint", value=repr(float(h)))
            data = etree.tostring(root, xml_declaration=True, encoding="UTF-8")
        out.append((info, data))
    with zipfile.ZipFile(ssp, "w", zipfile.ZIP_DEFLATED) as z:
        for info, data in out:
            z.writestr(info, data)


def _engine_outcome(engine: str, scen, run, fmu_dir: Path, tmp: Path):
    """The run in the engine: (CosimResult, status, reason, summary) as our pipeline's, from the engine's
    samples of our recording's columns at the scenario's decimation (the last sample always)."""
    from ..assembly import run_system
    from ..crosscheck import run_isolated
    from ..metrics import instability, summarize, thruster_summary, transient_used
    from ..ssp import export_ssp
    from ..timegrid import whole_steps
    rs = run_system(scen, run, fmu_dir)
    cols = ["time"] + [c for c, _ in rs.record]
    signals = [tuple(ref.split(".", 1)) for _, ref in rs.record]
    n = whole_steps(scen.start, scen.stop, scen.step)
    if n is None:
        raise ValueError(f"(stop - start) is not a whole number of steps of {scen.step} s")
    t0 = time.perf_counter()
    ssp = export_ssp(scen, tmp / f"{scen.name}.ssp", run=run.name, fmu_dir=fmu_dir)
    own = {i.name: i.step_multiple * scen.step for i in rs.instances if i.step_multiple > 1}
    if own:
        _with_step_hints(ssp, own)
    data = run_isolated(engine, scen, ssp, n, tmp, signals)
    wall = time.perf_counter() - t0
    keep = np.arange(0, n + 1, scen.decimation)
    if keep[-1] != n:
        keep = np.append(keep, n)
    data = data[keep]
    status, reason, t_div = Status.COMPLETED, "", None
    bad = ~np.isfinite(data).all(axis=1)
    if bad.any():
        k = int(np.argmax(bad))
        t_div = float(data[k, 0])
        status, reason = Status.DIVERGED, f"{engine}: a recorded value is not finite at t = {t_div:.9g} s"
        data = data[:k]
    res = CosimResult(cols, data, wall_time=wall, steps=n)
    transient = transient_used(scen)
    with np.errstate(over="ignore", invalid="ignore"):
        summary = summarize(cols, data, transient)
        thr = thruster_summary(cols, data, transient)
    if thr:
        summary["thrusters"] = thr
    if status is Status.COMPLETED:
        why = instability(scen, run, summary, cols, data)
        if why is not None:
            status, reason = Status.UNSTABLE, why
    summary["transient"] = transient
    return res, status, reason, t_div, summary


def _engine_row(task: dict, fmu_dir: Path, engine: str) -> dict:
    """One scorecard row run in ``engine`` (the executors' row: rows.run_task's keys); never raises."""
    from .. import procs
    from ..metrics import sweep_metrics
    t_start = time.perf_counter()
    scen = task["scenario"]
    run = next(r for r in scen.runs if r.name == task["run"])
    row = {"point": task["point"], "run": task["run"], "hash": task["hash"], **task["values"]}
    tmp: str | None = None
    try:
        tmp = procs.temp_dir("scoreengine")
        res, status, reason, t_div, summary = _engine_outcome(engine, scen, run, fmu_dir, Path(tmp))
    except Exception as exc:  # noqa: BLE001 - a row, never the end of the score
        row.update({"status": Status.FAILED.value, "diverged_at": math.nan,
                    "message": f"{engine}: {type(exc).__name__}: {exc}"[:500], "steps": 0})
        row["task_time_s"] = time.perf_counter() - t_start
        return row
    finally:
        if tmp is not None:
            procs.remove_tree(tmp)
    row.update({"status": status.value, "diverged_at": math.nan if t_div is None else t_div, "message": reason})
    row.update(sweep_metrics(res.columns, res.data, summary["transient"], task.get("force_tolerance", 0.01),
                             summary=summary))
    if task.get("extra_metrics") is not None:
        row.update(task["extra_metrics"](SimpleNamespace(result=res, summary=summary), scen))
    row["steps"] = res.steps
    row["sim_time_s"] = res.wall_time
    row["task_time_s"] = time.perf_counter() - t_start
    return row


def run_engine_tasks(todo: list[dict], fmu_dir: Path, engine: str, workers: int):
    """The rows of the executor tasks ``todo`` run in ``engine``, ``workers`` engine processes at a time
    (each run is a process of its own), in the order they finish."""
    from concurrent.futures import as_completed
    with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
        futures = [pool.submit(_engine_row, t, fmu_dir, engine) for t in todo]
        for f in as_completed(futures):
            yield f.result()
