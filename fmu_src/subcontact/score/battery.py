"""Scoring a controller: every (task, variant, controller) of the battery is one run through the one run
path (:func:`subcontact.pipeline.simulate_run`, by the sweep's rows and executors: local worker processes
or Dask), its metrics from :mod:`subcontact.metrics`; the result is an in-memory :class:`Scorecard`
(:mod:`subcontact.score.card`), published only when asked (:mod:`subcontact.score.publish`)."""

from __future__ import annotations

import math
import os
import time
from pathlib import Path

import numpy as np

from ..metrics import score_metrics
from .card import Scorecard, build_scorecard
from .controllers import USER, UserController, runs_for, user_controller
from .engines import ENGINES, JACOBI, OURS, engine_problem, run_engine_tasks
from .tasks import Task, Variant, load_tasks, task_scenario

__all__ = ["score", "plan", "row_extra", "SERIES_POINTS"]

#: at most this many samples of each run's time series go into the scorecard (the report's figures)
SERIES_POINTS = 400


def row_extra(out, scen) -> dict:
    """A row's further metrics (metrics.score_metrics) and its time series, thinned to SERIES_POINTS
    samples, for the report's figures (a worker's function: rows.run_task calls it)."""
    res = out.result
    m = score_metrics(res.columns, res.data, out.summary["transient"], out.summary)
    thr = out.summary.get("thrusters", {})          # metrics.thruster_summary's, with a Thrusters component
    if "thrust_tv" in thr:
        m["thrust_tv"] = thr["thrust_tv"]
    cols = {c: i for i, c in enumerate(res.columns)}
    if len(res.data) and all(c in cols for c in ("lambda", "lambda_d", "q.z", "q_d.z")):
        idx = np.unique(np.linspace(0, len(res.data) - 1, min(SERIES_POINTS, len(res.data))).astype(int))
        d = res.data[idx]
        with np.errstate(over="ignore", invalid="ignore"):
            m["_series"] = {"time": d[:, 0].tolist(), "lambda": d[:, cols["lambda"]].tolist(),
                            "lambda_d": d[:, cols["lambda_d"]].tolist(),
                            "z_error": (d[:, cols["q.z"]] - d[:, cols["q_d.z"]]).tolist()}
    return m


def _nominal_m_hat(task: Task):
    """The nominal vehicle's M_hat of a task whose Monte Carlo varies the vehicle (None otherwise)."""
    if not (task.nominal and any(k.startswith("vehicle") for k in task.montecarlo.get("keys", ()))):
        return None
    return task_scenario(task, Variant("nominal"), runs_for(None)).vehicle.M_hat()


def _variant_scenario(task: Task, v: Variant, runs, extra: tuple, engine: str):
    """(the variant's scenario, '') or (None, why the engine cannot run it): another engine runs the
    Jacobi scheme, which the scenario may refuse (a step beyond its force-loop bound)."""
    from ..core.errors import SubcontactError
    if engine == OURS:
        return task_scenario(task, Variant(v.name, v.overrides + extra, v.seed, v.values), runs), ""
    try:
        return task_scenario(task, Variant(v.name, v.overrides + extra + (JACOBI,), v.seed, v.values), runs), ""
    except SubcontactError as exc:
        return None, f"{engine} is a Jacobi master, which this task's scenario refuses: {exc}"[:600]


def plan(tasks: list[Task], user: UserController | None, timeout: float | None = None, engine: str = OURS):
    """(executor tasks, rows known without running: skipped tasks, runs the engine cannot do and a user's
    FMU that does not fit the role)."""
    from ..sweep.spec import scenario_hash
    todo: list[dict] = []
    known: list[dict] = []
    for task in tasks:
        names = ([USER] if user is not None else []) + [r["name"] for r in runs_for(None)] \
            + [r["name"] for r in task.runs]
        if not task.available():
            known += [{"task": task.name, "variant": v.name, "run": n, "status": "skipped",
                       "message": task.skip_reason()} for v in task.variants for n in names]
            continue
        if user is not None and not user.fits:
            known += [{"task": task.name, "variant": v.name, "run": USER, "status": "failed",
                       "message": user.reason()} for v in task.variants]
        runs = runs_for(user, _nominal_m_hat(task))
        for v in task.variants:
            extra = (f"experiment.timeout={timeout!r}",) if timeout is not None and engine == OURS else ()
            scen, why = _variant_scenario(task, v, runs, extra, engine)
            if scen is None:
                known += [{"task": task.name, "variant": v.name, "run": r["name"], "status": "skipped",
                           "message": why} for r in runs + list(task.runs)]
                continue
            for run in scen.runs:
                why = engine_problem(engine, scen, run)
                if why:
                    known.append({"task": task.name, "variant": v.name, "run": run.name, "status": "skipped",
                                  "message": why})
                    continue
                todo.append({"point": len(todo), "run": run.name, "hash": scenario_hash(scen, run.name),
                             "values": {"task": task.name, "variant": v.name}, "scenario": scen,
                             "reuse": True, "extra_metrics": row_extra,
                             "cost": (scen.stop - scen.start) / scen.step * len(scen.system_of(run).components)})
    # the longest runs first: the last ones to finish are short, so the workers end together
    todo.sort(key=lambda t: -t["cost"])
    return todo, known


def score(controller, tasks=None, *, workers: int | None = None, dask: str | None = None,
          fmu_dir: Path | None = None, progress: bool = False, timeout: float | None = None,
          baselines_only: bool = False, engine: str = OURS) -> Scorecard:
    """Score the controller FMU ``controller`` on ``tasks`` (names or task files, or loaded Tasks; None: the
    default battery, tasks/*.toml) against the baselines, in memory: every run a row of the returned
    :class:`Scorecard`, whatever happened to it (a run that fails, diverges or is unstable is a row with
    its status and reason; a FMU that does not meet the controller role gives failed rows naming what is
    missing). ``workers``: local worker processes (default: one per core; 1 runs in this process);
    ``dask``: ``local:N`` or a scheduler's address instead. ``timeout``: wall-clock limit of each run (s).
    ``engine``: the co-simulation engine of the runs, ours (default) or libcosim or ecos
    (:mod:`subcontact.score.engines`: the Jacobi scheme, ``workers`` engine processes at a time; what an
    engine cannot run is a skipped row with the reason).
    Raises TaskError (a task file or name), ControllerError (not a readable file), ValueError (the engine)."""
    from ..fmustore import ensure_fmus
    from ..sweep.run import default_workers
    if engine not in ENGINES:
        raise ValueError(f"engine {engine!r}: one of {', '.join(ENGINES)}")
    if engine != OURS and dask:
        raise ValueError(f"--engine {engine} runs on this machine: give --workers, not --dask")
    t0 = time.perf_counter()
    task_list = list(tasks) if tasks and all(isinstance(t, Task) for t in tasks) else load_tasks(tasks)
    user = None if baselines_only else user_controller(controller)
    fmu_dir = ensure_fmus(fmu_dir, quiet=True)
    todo, rows = plan(task_list, user, timeout, engine)
    workers = workers or default_workers()
    executor = f"dask {dask}" if dask else f"local processes x {min(workers, max(1, len(todo)))}"
    if engine != OURS:
        executor = f"{engine} (Jacobi), {min(workers, max(1, len(todo)))} engine processes at a time"
    if todo:
        from ..sweep.dask_executor import run_dask
        from ..sweep.local import run_local
        if engine != OURS:
            it = run_engine_tasks(todo, fmu_dir, engine, workers)
        else:
            it = run_dask(todo, fmu_dir, dask) if dask else run_local(todo, fmu_dir, workers)
        bar = None
        if progress:
            import sys

            from tqdm import tqdm
            bar = tqdm(total=len(todo), desc="score", unit="run", file=sys.stderr, dynamic_ncols=True,
                       mininterval=0.5)
        try:
            for row in it:
                rows.append(row)
                if bar is not None:
                    bar.update(1)
        finally:
            if bar is not None:
                bar.close()
    wall = time.perf_counter() - t0
    meta = {"engine": engine, "executor": executor, "wall_time_s": wall, "runs": len(todo),
            "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
            "timeout": timeout if timeout is not None else math.nan}
    return build_scorecard(task_list, user, rows, meta)
