"""Running a sweep: every point not already in the output directory's table, on the local or the Dask
executor, each row journalled as it arrives, the table checkpointed; the report of an invocation."""

from __future__ import annotations

import hashlib
import json
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from ..cosim.outcome import Status
from ..metrics import transient_used
from ..scenario import ScenarioError, load_scenario
from .dask_executor import check_dask_address, probe_scheduler, run_dask
from .local import LocalWorkers, run_local
from .spec import JOURNAL, STATE, TABLE, Sweep, SweepError, expand, identity_difference, scenario_hash, sweep_identity
from .table import Journal, column_kinds, read_table, write_table

__all__ = ["run_sweep", "format_report", "shared_interval", "default_workers", "warn_stderr"]


def shared_interval(sweep: Sweep, scenarios) -> float:
    """The spacing of the sweep's shared time grid: ``[outputs] timeseries_interval``, else the coarsest
    recording interval (step x decimation) of its runs, so no run's series is finer than it was
    recorded and all share t_j = start + j interval."""
    if sweep.timeseries_interval is not None:
        return sweep.timeseries_interval
    return max(s.step * s.decimation for s in scenarios)


def default_workers() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def run_sweep(sweep: Sweep, out: Path, workers: int | None = None, dask: str | None = None,
              fmu_dir: Path | None = None, progress: bool = True, plots: bool = True,
              checkpoint_s: float = 5.0, reuse: bool = True, warn=None, kind: str = "standalone") -> dict:
    """Run every point of the sweep not already in ``out``'s table; returns a report dict
    (points, rows, executed, skipped, by status, wall time, files).

    Each row is appended to a journal (rows.jsonl) as it arrives; the table is rewritten atomically
    every ``checkpoint_s`` seconds (longer for a table that takes more than 5 % of that to write), and
    at the end (then the journal goes), so an interrupted or killed sweep resumes with every row it
    finished. ``reuse``: each worker keeps its FMU instances and fmi2Reset's them between runs (default);
    False instantiates them for every run.

    ``out`` is locked for the whole invocation (the lock of ``subcontact run``, results.ResultsTarget: a
    second sweep or run into it is refused, naming the first one's pid), and a resumed sweep must have
    the identity of the one that wrote the table (:func:`sweep_identity`; SweepError naming the
    difference otherwise). ``warn``: called with each warning (a damaged journal line; default: printed
    to stderr). ``kind``: our FMUs of the default directory, "standalone" (default) or "python"
    (fmustore.ensure_fmus)."""
    from ..results import ResultsDirError, ResultsTarget
    out = Path(out)
    if dask is not None:
        hp = check_dask_address(dask)
        if hp is not None:            # a scheduler's address: is it one? (before anything is written)
            probe_scheduler(dask, *hp)
    if out.exists() and not out.is_dir():
        raise SweepError(f"--out {out}: exists and is not a directory")
    try:
        with ResultsTarget(out).locked(marker=False):
            return _run_sweep_locked(sweep, out, workers=workers, dask=dask, fmu_dir=fmu_dir, progress=progress,
                                     plots=plots, checkpoint_s=checkpoint_s, reuse=reuse,
                                     warn=warn or warn_stderr, kind=kind)
    except ResultsDirError as exc:
        raise SweepError(str(exc)) from None


def warn_stderr(msg: str) -> None:
    print(f"subcontact: warning: {msg}", file=sys.stderr)


def _previous_state(out: Path, sweep: Sweep):
    """The sweep.json of an output directory that holds something (None: it holds nothing yet); a
    SweepError when it is not this sweep's output directory."""
    if not (out.is_dir() and any(n.name != ".subcontact-lock" for n in out.iterdir())):  # (the lock, when inside)
        return None
    try:
        prev = json.loads((out / STATE).read_text())
    except (OSError, ValueError):
        prev = None
    if not isinstance(prev, dict) or prev.get("kind") != "subcontact sweep":
        raise SweepError(f"--out {out}: exists and is not a sweep's output directory (no {STATE}); "
                         "choose another directory")
    if prev.get("name") != sweep.name:
        raise SweepError(f"--out {out}: holds sweep {prev.get('name')!r}, not {sweep.name!r}; choose another directory")
    return prev


@dataclass
class _Plan:
    """What one invocation of a sweep runs: the tasks, the rows it starts with, its state (sweep.json)."""
    points: list
    rows: list
    tasks: list = field(default_factory=list)
    valid: list = field(default_factory=list)
    n_invalid: int = 0
    state: dict = field(default_factory=dict)
    early: LocalWorkers | None = None


def _units(sweep: Sweep, fmu_dir: Path) -> dict:
    """The unit of every column the selected runs of the base scenario record, from the FMUs' own
    modelDescriptions (what ``subcontact compare`` labels a sweep's series with); a run whose system
    cannot run contributes none (its rows say why)."""
    from ..assembly import assemble
    from ..core.errors import SubcontactError
    units: dict = {}
    for run in sweep.base.runs:
        if run.name in sweep.selected_runs():
            try:
                units.update(assemble(sweep.base, run, fmu_dir).units())
            except (SubcontactError, OSError):
                continue
    return units


def _invalid_row(pt, run: str, h: str, exc: ScenarioError) -> dict:
    """The row of a point whose sampled value the scenario refuses (e.g. a negative mass from a normal
    distribution)."""
    return {"point": pt.index, "run": run, "hash": h, **pt.values, "status": Status.FAILED.value,
            "diverged_at": math.nan, "message": f"invalid scenario: {exc}"}


def _tasks(sweep: Sweep, plan: _Plan, done: set, reuse: bool, ts_dir: Path | None) -> None:
    """Resolve every point's scenario: a task per (point, run) not in the table yet, a failed row per
    (point, run) whose scenario is invalid."""
    seen = set(done)
    for pt in plan.points:
        try:
            scen = load_scenario(sweep.scenario, overrides=pt.overrides)
        except ScenarioError as exc:
            for run in sweep.selected_runs():
                h = hashlib.sha256(json.dumps([list(pt.overrides), run]).encode()).hexdigest()[:16]
                if h not in seen:
                    seen.add(h)
                    plan.rows.append(_invalid_row(pt, run, h, exc))
                    plan.n_invalid += 1
            continue
        plan.valid.append(scen)
        for run in sweep.selected_runs():
            h = scenario_hash(scen, run)
            if h in seen:
                continue
            seen.add(h)
            plan.tasks.append({"point": pt.index, "run": run, "hash": h, "values": pt.values, "scenario": scen,
                               "force_tolerance": sweep.force_tolerance, "reuse": reuse,
                               "timeseries_dir": str(ts_dir) if ts_dir else None})


def _plan(sweep: Sweep, out: Path, prev, old, identity: dict, *, fmu_dir: Path, workers: int, dask, reuse: bool,
          ts_dir: Path | None) -> _Plan:
    """The tasks and the state of this invocation (sweep.json written); a fresh local sweep's workers
    started (they warm up while the state is written)."""
    from ..results import write_json_atomic
    plan = _Plan(points=expand(sweep), rows=old.to_dict("records") if old is not None else [])
    done = set(old["hash"]) if old is not None and "hash" in old else set()
    try:
        _tasks(sweep, plan, done, reuse, ts_dir)
        if not dask and old is None and min(workers, len(plan.tasks)) > 1:
            # a fresh sweep: its workers start now and each loads the FMUs into its instance pool (not with
            # reuse=False, which instantiates for every run) while this process writes the sweep's state.
            # After the points' resolution, not during it: on 2 cores the three processes contended and one
            # worker started 15-20 ms behind the other (T2 of 16 runs of 0.5 s: 0.562 -> 0.550 s with the
            # deferred first checkpoint below, medians of 15 interleaved, benchmarks/README.md)
            plan.early = LocalWorkers(min(workers, len(plan.tasks)), fmu_dir,
                                      [{"scenario": sweep.base, "run": r} for r in sweep.selected_runs()]
                                      if reuse else [])
        interval = None
        if ts_dir is not None:
            interval = shared_interval(sweep, plan.valid or [sweep.base])
            prev_dt = prev.get("timeseries_interval") if isinstance(prev, dict) else None
            if prev_dt is not None and prev_dt != interval:
                interval = prev_dt          # resumed: keep the grid of the series already written
            for t in plan.tasks:
                t["timeseries_interval"] = interval
        executor = f"dask {dask}" if dask else f"local processes x {workers}"
        plan.state = {"kind": "subcontact sweep", "name": sweep.name, "description": sweep.description,
                      "sweep_file": str(sweep.path), "scenario_file": str(sweep.scenario),
                      "fixed": list(sweep.fixed), "varied": list(sweep.varied), "points": len(plan.points),
                      "rows_expected": len(plan.points) * len(sweep.selected_runs()), "seed": sweep.seed,
                      "executor": executor, "base_values": sweep.base_values, "identity": identity,
                      "transient": transient_used(sweep.base)}
        if ts_dir is not None:
            plan.state["timeseries_interval"] = interval
        plan.state["units"] = _units(sweep, fmu_dir)
        write_json_atomic(out / STATE, plan.state)
    except BaseException:
        if plan.early is not None:
            plan.early.close(kill=True)
        raise
    return plan


def _execute(sweep: Sweep, out: Path, plan: _Plan, old, *, fmu_dir: Path, workers: int, dask, progress: bool,
             checkpoint_s: float):
    """Run the plan's tasks, each row into the journal as it arrives, the table rewritten at checkpoints
    and at the end; returns (the table, rows executed)."""
    from tqdm import tqdm

    from .. import procs
    total = plan.state["rows_expected"]
    executed = 0
    bar = tqdm(total=total, initial=total - len(plan.tasks), desc=f"sweep {sweep.name}",
               unit="run", disable=not progress, file=sys.stderr, dynamic_ncols=True, mininterval=0.5)
    rows = plan.rows
    journal = Journal(out)
    if old is not None and (out / JOURNAL).stat().st_size:   # fold the previous journal into the table
        write_table(out, rows, list(sweep.varied))
        journal.checkpointed()
    # the first checkpoint after checkpoint_s, like every later one: until then the journal holds every
    # finished row (a resumed sweep reads it), and a table write (13-16 ms of pandas and pyarrow) would take
    # a core from a worker just as the runs begin
    last, every = time.perf_counter(), checkpoint_s
    # a second SIGINT/SIGTERM ends the sweep at once, also while a run in this process is inside an FMU
    # that never returns: the workers are killed, the rows finished so far stay in the journal
    watch = procs.Watchdog(kept=f"the rows finished so far are in {out / JOURNAL} (the next sweep into "
                                f"{out} resumes from them)")
    try:
        watch.__enter__()
        it = ((run_dask(plan.tasks, fmu_dir, dask) if dask else run_local(plan.tasks, fmu_dir, workers, plan.early))
              if plan.tasks else iter(()))
        for row in it:
            rows.append(row)
            journal.add(row)
            executed += 1
            bar.update(1)
            now = time.perf_counter()
            if now - last > every:
                write_table(out, rows, list(sweep.varied))
                journal.checkpointed()
                last = time.perf_counter()
                # a large table takes long to write: at most 5 % of the time goes to checkpoints (the
                # journal keeps every row meanwhile)
                every = max(checkpoint_s, 20.0 * (last - now))
    finally:
        if plan.early is not None:
            plan.early.close(kill=True)
        bar.close()
        df = write_table(out, rows, list(sweep.varied))
        journal.close(remove=True)
        watch.__exit__(None, None, None)
    return df, executed


def _run_sweep_locked(sweep: Sweep, out: Path, workers: int | None = None, dask: str | None = None,
                      fmu_dir: Path | None = None, progress: bool = True, plots: bool = True,
                      checkpoint_s: float = 5.0, reuse: bool = True, warn=warn_stderr,
                      kind: str = "standalone") -> dict:
    """run_sweep's work, with ``out`` locked."""
    t_enter = time.perf_counter()
    from .. import procs
    from ..fmustore import ensure_fmus
    from ..results import write_json_atomic
    procs.remove_stale()               # what killed sweeps and runs left in the temporary directory
    prev = _previous_state(out, sweep)
    fmu_dir = ensure_fmus(fmu_dir, kind=kind)
    from ..pipeline import ensure_fmi3_builds
    ensure_fmi3_builds(sweep.base, fmu_dir, kind=kind)     # the components with fmi = 3, as `subcontact run` does
    identity = sweep_identity(sweep, fmu_dir)
    old = read_table(out, kinds=column_kinds(sweep), warn=warn)
    if old is not None and len(old):
        before = prev.get("identity") if isinstance(prev, dict) else None
        if before != identity:
            raise SweepError(f"--out {out}: holds {len(old)} rows of sweep {sweep.name!r} with other settings "
                             f"({identity_difference(before, identity)}); resuming would mix them in one table: "
                             f"give the same settings, or another --out")
    out.mkdir(parents=True, exist_ok=True)
    ts_dir = None
    if sweep.timeseries:
        ts_dir = out / "timeseries"
        ts_dir.mkdir(exist_ok=True)
    workers = workers or default_workers()
    plan = _plan(sweep, out, prev, old, identity, fmu_dir=fmu_dir, workers=workers, dask=dask, reuse=reuse,
                 ts_dir=ts_dir)
    t0 = time.perf_counter()
    df, executed = _execute(sweep, out, plan, old, fmu_dir=fmu_dir, workers=workers, dask=dask, progress=progress,
                            checkpoint_s=checkpoint_s)
    wall = time.perf_counter() - t0
    counts = df["status"].value_counts().to_dict() if len(df) else {}
    total = plan.state["rows_expected"]
    report = {"points": len(plan.points), "rows": len(df), "executed": executed,
              "skipped": total - executed - plan.n_invalid, "invalid": plan.n_invalid,
              "status": {k: int(v) for k, v in counts.items()}, "wall_time_s": wall,
              "prepare_time_s": t0 - t_enter,
              "executor": plan.state["executor"], "table": str(out / f"{TABLE}.parquet")}
    plan.state["last_invocation"] = report
    write_json_atomic(out / STATE, plan.state)
    if plots and sweep.plots and len(df):
        from .plots import draw_plots
        report["figures"] = [str(p) for p in draw_plots(sweep, df, out)]
    return report


def format_report(sweep: Sweep, report: dict, df=None) -> str:
    st = ", ".join(f"{v} {k}" for k, v in sorted(report["status"].items()))
    lines = [f"sweep {sweep.name}: {report['rows']} rows ({st}); ran {report['executed']} now, "
             f"{report['skipped']} already in the table; {report['wall_time_s']:.1f} s with {report['executor']}"]
    if df is not None and len(df) and "lambda_ok" in df:
        for run, g in df.groupby("run"):
            n = len(g)
            ok = g["lambda_ok"].fillna(False).astype(bool)
            po = g["posture_ok"].fillna(False).astype(bool)
            lines.append(f"  {run}: |lambda - lambda_d| < {100 * sweep.force_tolerance:g} % after the transient "
                         f"in {ok.sum()}/{n} ({100 * ok.mean():.1f} %), posture kept in {po.sum()}/{n}, both in "
                         f"{(ok & po).sum()}/{n}")
            if "saturation_fraction" in g and g["saturation_fraction"].notna().any():
                sat = g["saturation_fraction"].dropna()
                lines.append(f"  {run}: thrusters saturated {100 * sat.min():.3g}-{100 * sat.max():.3g} % of the time "
                             f"(median {100 * sat.median():.3g} %)")
    lines.append(f"table: {report['table']} (and .csv)")
    for f in report.get("figures", []):
        lines.append(f"figure: {f}")
    return "\n".join(lines)
