"""One row of a sweep: co-simulate one (point, run) and compute its metrics; the worker's FMU instance
pool; the run's time series on the sweep's shared time grid."""

from __future__ import annotations

import math
import os
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from ..cosim.outcome import Status
from ..cosim.units import adopt_extracted
from ..metrics import sweep_metrics
from ..scenario import Scenario, force_bound
from .shipping import materialize

__all__ = ["worker_pool", "own_pool", "one_line", "resample", "run_task", "bounds", "failed_row", "warm_up"]


_POOL = None


def worker_pool():
    """This process's FMU instance pool (cosim.master.InstancePool): a worker instantiates each FMU
    once and fmi2Reset's it for every later run."""
    global _POOL
    if _POOL is None:
        import atexit

        from ..cosim.master import InstancePool
        _POOL = InstancePool()
        atexit.register(_POOL.close)
    return _POOL


@contextmanager
def own_pool():
    """A pool for the runs made inside (this process's sweep of one worker), freed at its end: a caller's
    process keeps no FMU instance alive after the sweep."""
    global _POOL
    from ..cosim.master import InstancePool
    saved, _POOL = _POOL, InstancePool()
    try:
        yield
    finally:
        pool, _POOL = _POOL, saved
        pool.close()


def one_line(msg: str, limit: int = 1000) -> str:
    """A row's message: one line of at most ``limit`` characters, its head (who failed, where) and its
    tail kept (an FMU's log may hold a traceback, whose last line names the exception)."""
    line = " | ".join(ln.strip() for ln in msg.splitlines() if ln.strip())
    if len(line) <= limit:
        return line
    head = limit * 2 // 5
    return line[:head] + " ... " + line[len(line) - (limit - head - 5):]


def _simulate(scen: Scenario, run_name: str, fmu_dir: Path, reuse: bool = True, fmu_remap=None):
    """(RunOutcome or None, Status, diverged_at, message) of one run, co-simulated by
    :func:`subcontact.pipeline.simulate_run`, the one run path (``subcontact run``, :func:`subcontact.run`),
    with this worker's instance pool when ``reuse``. The row's status is the outcome's: ``completed``,
    ``unstable`` (finite but flagged by the assessment; the reason is the message), ``diverged`` (the
    samples before it are kept; a divergence before the second sample is ``failed``) or ``failed`` (no
    metrics)."""
    from ..cosim.outcome import Status
    from ..pipeline import simulate_run
    run = next(r for r in scen.runs if r.name == run_name)
    out = simulate_run(scen, run, fmu_dir, warn=lambda msg: None, pool=worker_pool() if reuse else None,
                       keep_diverged=True, fmu_remap=fmu_remap)
    if out.status is Status.DIVERGED and len(out.result.data) > 1:
        return out, Status.DIVERGED, out.diverged_at, one_line(out.reason)
    if out.status in (Status.FAILED, Status.DIVERGED, Status.INTERRUPTED):
        # one line: an FMU's log may hold a traceback, whose last line names the exception
        return None, Status.FAILED, math.nan, one_line(out.reason)
    if out.status is Status.UNSTABLE:
        return out, Status.UNSTABLE, math.nan, out.reason[:500]
    return out, Status.COMPLETED, math.nan, "; ".join(out.summary.get("notes", ()))[:500]


def resample(columns, data, t0: float, interval: float, t_stop: float) -> np.ndarray:
    """The samples on the shared grid t_j = t0 + j interval (j = 0 .. while t_j <= t_stop and within
    the run's samples): a sample at t_j (to 1e-9 of the interval) is taken as it is, anything between
    two samples is linear interpolation of them. Used for the sweep's time series, so runs at different
    steps (or decimations) share one time grid (docs/sweeps.md)."""
    t = data[:, 0]
    n = int(math.floor((t_stop - t0) / interval + 1e-9))
    grid = t0 + interval * np.arange(n + 1)
    grid = grid[grid <= t[-1] + 1e-9 * interval]
    out = np.empty((len(grid), data.shape[1]))
    out[:, 0] = grid
    idx = np.clip(np.searchsorted(t, grid - 1e-9 * interval), 0, len(t) - 1)
    exact = np.abs(t[idx] - grid) <= 1e-9 * interval
    with np.errstate(over="ignore", invalid="ignore"):
        for i in range(1, data.shape[1]):
            col = np.interp(grid, t, data[:, i])
            col[exact] = data[idx[exact], i]
            out[:, i] = col
    return out


def run_task(task: dict, fmu_dir=None, fmu_blobs=None) -> dict:
    """One row: simulate ``task["scenario"]``'s run ``task["run"]`` and compute its metrics (and, with
    ``task["extra_metrics"]``, a module-level function (outcome, scenario) -> dict, its values too). Never
    raises for a failure of the run itself: that is the row's status."""
    t_start = time.perf_counter()
    remap = None
    if task.get("extracted"):          # the parent's extraction of FMUs this worker was not given at its start
        adopt_extracted(task["extracted"])
    if fmu_blobs is not None:
        fmu_dir, remap = materialize(fmu_blobs)
    scen: Scenario = task["scenario"]
    row = {"point": task["point"], "run": task["run"], "hash": task["hash"]}
    row.update(task["values"])
    try:
        out, status, t_div, msg = _simulate(scen, task["run"], Path(fmu_dir), reuse=task.get("reuse", True),
                                            **({"fmu_remap": remap} if remap else {}))
    except Exception as exc:  # noqa: BLE001 - a row, never the end of the sweep
        out, status, t_div, msg = None, Status.FAILED, math.nan, f"{type(exc).__name__}: {exc}"[:500]
    row.update({"status": status.value, "diverged_at": t_div, "message": msg})
    if out is not None:
        row.update(sweep_metrics(out.result.columns, out.result.data, out.summary["transient"],
                                 task.get("force_tolerance", 0.01), summary=out.summary))
        if task.get("extra_metrics") is not None:     # a caller's further metrics of the outcome (subcontact score)
            row.update(task["extra_metrics"](out, scen))
    run = next(r for r in scen.runs if r.name == task["run"])
    row["step"] = scen.step
    row["h_bound"], row["force_loop_rho"] = bounds(scen, run)
    row["steps"] = out.result.steps if out is not None else 0
    row["sim_time_s"] = out.result.wall_time if out is not None else 0.0
    if task.get("timeseries_dir") and out is not None and len(out.result.data):
        _write_timeseries(Path(task["timeseries_dir"]) / f"{task['hash']}.parquet", out.result, scen,
                          task.get("timeseries_interval"))
    row["task_time_s"] = time.perf_counter() - t_start
    return row


def bounds(scen: Scenario, run) -> tuple[float, float]:
    """(h_bound, force_loop_rho): the paper loop's sampled force-loop bound h_max of a sliding-PD run,
    or, for a system with the controller at its own step, thrusters or sensors, NaN and the spectral
    radius of the generalised sampled force loop (< 1: stable; docs/force_loop_bound.md)."""
    from ..scenario import realistic_force_loop
    b = force_bound(scen, run) if scen.wall.mode != "none" else None
    if b is None:
        return math.nan, math.nan
    loop = realistic_force_loop(scen, run, b.G)
    if loop is None:
        return b.h_max, math.nan
    return math.nan, float(loop.rho)


def _write_timeseries(p: Path, res, scen: Scenario, interval):
    """One run's samples as Parquet, on the sweep's shared time grid (``interval``; None: as recorded)."""
    import pyarrow as pa
    import pyarrow.parquet as pq
    data = res.data
    if interval is not None:
        data = resample(res.columns, data, scen.start, interval, scen.stop)
    table = pa.Table.from_arrays([pa.array(data[:, i]) for i in range(data.shape[1])], names=list(res.columns))
    tmp = p.with_name(p.name + f".{os.getpid()}.tmp")
    try:
        pq.write_table(table, tmp)
        os.replace(tmp, p)
    finally:
        tmp.unlink(missing_ok=True)


def warm_up(scen: Scenario, run_name: str, fmu_dir) -> bool:
    """Load, instantiate and initialise the FMUs of one run's system into this process's instance pool
    and take the fewest whole steps its components allow, so that the first run of a worker is a reset
    like every later one (a worker does this in its initializer, before its first task). Best effort:
    False if anything fails (the run itself then reports it, as a row). The rows are the same either way
    (fmi2Reset gives what a fresh instance gives: tests/test_sweep.py)."""
    from ..assembly import assemble
    try:
        run = next(r for r in scen.runs if r.name == run_name)
        rs = assemble(scen, run, Path(fmu_dir), warn=lambda msg: None)
        m = rs.master(warn=lambda msg: None, pool=worker_pool())
        k = math.lcm(*[i.step_multiple for i in rs.instances])
        m.run(scen.start, scen.start + k * scen.step, scen.step)
    except Exception:  # noqa: BLE001 - best effort, see above
        return False
    return True


def failed_row(task, message: str) -> dict:
    scen = task["scenario"]
    row = {"point": task["point"], "run": task["run"], "hash": task["hash"], **task["values"],
           "status": Status.FAILED.value, "diverged_at": math.nan, "message": message[:500]}
    try:
        run = next(r for r in scen.runs if r.name == task["run"])
        row["step"] = scen.step
        row["h_bound"], row["force_loop_rho"] = bounds(scen, run)
    except Exception:  # noqa: BLE001 - the row's own columns are best effort here
        pass
    row.update(steps=0, sim_time_s=0.0, task_time_s=math.nan)
    return row


