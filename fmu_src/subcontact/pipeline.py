"""The one run path: scenario -> :func:`~subcontact.assembly.assemble` -> checked system -> master ->
:class:`~subcontact.resultset.RunOutcome` in memory -> (only when asked) a results directory.

:func:`simulate_run` co-simulates one run of a scenario and summarizes it; ``subcontact run``,
:func:`subcontact.run`, the sweep's workers, the cross-check's fmpy leg and the docs' report scripts
all call it. :func:`simulate_scenario` runs every run of a scenario (in memory, no file written);
:func:`run_scenario` does that and publishes the results directory (``subcontact run``).
"""

from __future__ import annotations

import math
import os
import sys
from pathlib import Path

import numpy as np

from . import fmustore
from .assembly import CheckedSystem, assemble, fmi3_dir
from .cosim.master import MasterError
from .cosim.outcome import CosimResult, Status
from .fmustore import default_fmu_dir, ensure_fmus, ensure_fmus3
from .metrics import instability, summarize, thruster_summary, transient_used
from .results import ResultsTarget
from .resultset import RunOutcome, ScenarioResults, status_text

__all__ = ["simulate_run", "simulate_scenario", "run_scenario", "run_and_publish", "ensure_fmi3_builds", "RunOutcome", "ScenarioResults", "Status",
           "CheckedSystem", "assemble", "RunInterrupted"]


class RunInterrupted(KeyboardInterrupt):
    """Ctrl-C (SIGINT) stopped a run: still a KeyboardInterrupt (whoever catches that sees it), with the
    run's ``outcome`` (status INTERRUPTED, the samples before it) for a caller that wants them."""

    def __init__(self, outcome: RunOutcome):
        super().__init__(outcome.reason)
        self.outcome = outcome


def _performance(res: CosimResult, step: float, master=None) -> dict:
    if master is None:           # a run that failed: no speed to report
        return {"steps": res.steps, "wall_time_s": res.wall_time, "us_per_step": None, "real_time_factor": None}
    perf = {"steps": res.steps, "wall_time_s": res.wall_time,
            "us_per_step": 1e6 * res.wall_time / res.steps if res.steps else None,
            "real_time_factor": (res.steps * step) / res.wall_time if res.wall_time else None,
            "step_loop": master.executor}          # "compiled" (the default) or "python" (cosim/_executor.py)
    if master.executor_reason:
        perf["step_loop_reason"] = master.executor_reason
    return perf


def _failed(run_name: str, exc: MasterError, system: CheckedSystem, transient: float) -> RunOutcome:
    """The outcome of a run that ended with ``exc`` and is not kept as a divergence."""
    part = exc.partial
    if part is None:                       # it failed before its first step (instantiation, initialization)
        part = CosimResult(columns=["time"] + [c for c, _ in system.record],
                           data=np.empty((0, 1 + len(system.record))), wall_time=0.0, steps=0)
    summary = summarize(part.columns, part.data, transient)
    summary["status"] = status_text(Status.FAILED, str(exc), exc.time)
    summary["samples"] = int(len(part.data))
    summary["performance"] = _performance(part, 0.0)
    return RunOutcome(run_name, part, Status.FAILED, str(exc), summary, system,
                      diverged_at=None if exc.time is None else float(exc.time), error=exc)


def simulate_run(scen, run, fmu_dir: Path, *, stop: float | None = None, warn=None, pool=None,
                 keep_diverged: bool | None = None, progress: bool = False, system: CheckedSystem | None = None,
                 quiet: bool = True, fmu_remap=None, decimation: int | None = None) -> RunOutcome:
    """Co-simulate one run of a scenario through its system (any ``[system]``: the paper loop, thrusters
    and sensors, multi-rate components) and summarize it, in memory.

    Never raises for the run itself: an FMU error, a divergence or a wall-clock limit is the outcome's
    ``status`` (FAILED, DIVERGED) and ``reason``. A divergence keeps the samples before it as DIVERGED
    with ``keep_diverged`` (default: the scenario's ``allow_unstable_step``), otherwise it is FAILED.
    A run that completes but is flagged by :func:`~subcontact.metrics.instability` is UNSTABLE.
    Raises InvalidSystem (a system that cannot run); Ctrl-C during the steps raises :class:`RunInterrupted`
    (a KeyboardInterrupt) holding the INTERRUPTED outcome.

    ``pool``: a :class:`~subcontact.cosim.master.InstancePool` (a sweep worker's: instances reused with
    fmi2Reset); ``system``: the run's :func:`~subcontact.assembly.assemble` result when the caller has
    it; ``fmu_remap``: see :func:`~subcontact.assembly.fmu_path`; ``decimation``: record every n-th
    communication point instead of the scenario's choice."""
    t_stop = scen.stop if stop is None else stop
    transient = transient_used(scen, t_stop)
    if system is None:
        system = assemble(scen, run, fmu_dir, warn=warn, fmu_remap=fmu_remap)
    master = system.master(warn=warn, pool=pool)
    keep = scen.allow_unstable_step if keep_diverged is None else keep_diverged
    t_div: float | None                     # where the run diverged (None: it completed)
    try:
        res = master.run(scen.start, t_stop, scen.step, progress=progress,
                         decimation=scen.decimation if decimation is None else decimation,
                         progress_desc=f"{scen.name}/{run.name}")
    except RunInterrupted:
        raise
    except KeyboardInterrupt as exc:
        part = getattr(exc, "partial", None)
        if part is None:                   # before the step loop began
            raise
        summary = summarize(part.columns, part.data, transient)
        summary.update(status=status_text(Status.INTERRUPTED, part.reason, part.time), samples=int(len(part.data)),
                       performance=_performance(part, 0.0))
        raise RunInterrupted(RunOutcome(run.name, part, Status.INTERRUPTED, part.reason, summary, system,
                                        diverged_at=part.time)) from None
    except MasterError as exc:
        if not (keep and exc.partial is not None and exc.status is Status.DIVERGED):
            return _failed(run.name, exc, system, transient)
        res = exc.partial
        if not quiet:   # the reason: the FMU's own [Error] line, printed as it came
            print(f"{scen.name}/{run.name}: diverged at t = {exc.time:.9g} s; keeping the {len(res.data)} "
                  f"samples before it", file=sys.stderr)
        status, reason = Status.DIVERGED, str(exc)
        t_div = float(exc.time) if exc.time is not None else math.nan
    else:
        status, reason, t_div = Status.COMPLETED, "", None
    summary = summarize(res.columns, res.data, transient)
    thr = thruster_summary(res.columns, res.data, transient)
    if thr:
        summary["thrusters"] = thr
    if status is Status.COMPLETED:
        why = instability(scen, run, summary, res.columns, res.data)
        if why is not None:
            status, reason = Status.UNSTABLE, why
    summary["status"] = status_text(status, reason, t_div)
    summary["samples"] = int(len(res.data))
    if res.notes:
        summary["notes"] = list(res.notes)       # e.g. a fresh instance where an FMU refused fmi2Reset
    summary["performance"] = _performance(res, scen.step, master)
    return RunOutcome(run.name, res, status, reason, summary, system, diverged_at=t_div)


def _fmu_dir(scen, fmu_dir, quiet: bool, kind: str = "standalone") -> Path:
    """Our FMUs' directory for a scenario: built or rebuilt where it is the default one (and, for the
    components with ``fmi = 3``, their FMI 3.0 builds beside it, assembly.fmi3_dir); a directory given is
    used as it is."""
    comps = [c for r in scen.runs for c in scen.system_of(r).components if c.builtin]
    if not comps:
        return Path(fmu_dir) if fmu_dir is not None else default_fmu_dir(kind)    # only the user's FMUs: build nothing
    d = ensure_fmus(fmu_dir, quiet=quiet, kind=kind)
    ensure_fmi3_builds(scen, d, quiet=quiet, kind=kind)
    return d


def ensure_fmi3_builds(scen, fmu_dir: Path, quiet: bool = True, kind: str = "standalone") -> None:
    """The FMI 3.0 builds of our FMUs that the scenario's components with ``fmi = 3`` ask for, (re)built beside
    ``fmu_dir`` (assembly.fmi3_dir) when that is our default directory; a directory given is used as it is
    (assembly then says how to build what is missing)."""
    fmi3 = {c.fmu for r in scen.runs for c in scen.system_of(r).components if c.builtin and c.fmi == 3}
    if fmi3 and os.path.realpath(fmu_dir) == os.path.realpath(fmustore.default_fmu_dir(kind)):
        ensure_fmus3(fmi3_dir(fmu_dir), fmi3, quiet=quiet)


def simulate_scenario(scen, fmu_dir: Path | None = None, *, stop: float | None = None, quiet: bool = True,
                      warn=None, watch=None, kind: str = "standalone") -> ScenarioResults:
    """Every run of a scenario, in memory (no file is written; our FMUs are built into the default
    directory only when it is used and they are missing or stale).

    Every run's system is checked before the first one starts (InvalidSystem). A failed run does not
    take the others with it (its outcome says FAILED); when every run failed, MasterError (naming each
    run) is raised. ``watch``: a :class:`~subcontact.procs.Watchdog` enforcing ``experiment.timeout``.
    ``kind``: which of our FMUs the default directory holds and builds, "standalone" (C, no Python; the
    default) or "python" (fmustore.ensure_fmus); an ``fmu_dir`` given is used as it is."""
    from .provenance import fmus_used, versions
    fmu_dir = _fmu_dir(scen, fmu_dir, quiet, kind)
    t_stop = scen.stop if stop is None else stop
    systems = {run.name: assemble(scen, run, fmu_dir, warn=warn) for run in scen.runs}
    outcomes, fmus = {}, {}
    for run in scen.runs:
        est = (t_stop - scen.start) / scen.step * 1.5e-4
        if watch is not None:
            watch.limit(scen.timeout, f"run '{run.name}' of {scen.path}")
        try:
            out = simulate_run(scen, run, fmu_dir, stop=t_stop, system=systems[run.name],
                               progress=(not quiet and est > 2.0), quiet=quiet, warn=warn)
        finally:
            if watch is not None:
                watch.limit(None)
        if out.status is Status.FAILED and not quiet:
            print(f"{scen.name}/{run.name}: {out.summary['status']}; going on with the other runs", file=sys.stderr)
        outcomes[run.name] = out
        fmus[run.name] = fmus_used(out.system)
    failed = {n: o.error for n, o in outcomes.items() if o.status is Status.FAILED}
    if failed and len(failed) == len(scen.runs):     # nothing to keep
        if len(failed) == 1:
            error = next(iter(failed.values()))
            assert error is not None        # a failed run keeps its MasterError
            raise error
        raise MasterError("; ".join(f"run '{n}': {e}" for n, e in failed.items()))
    return ScenarioResults(scen, outcomes, t_stop, transient_used(scen, t_stop), fmus, versions())


def run_and_publish(scen, out_dir: Path, fmu_dir: Path | None = None, *, quiet: bool = False,
                    stop: float | None = None, figures: bool | None = None, warn=None,
                    mat: bool = False, kind: str = "standalone") -> ScenarioResults:
    """Run every run of the scenario and publish the results directory ``out_dir`` (``subcontact run``);
    returns the results, statuses included.

    The results directory is checked before any work, locked for the whole run and published
    all-or-nothing when every run has finished (:meth:`ScenarioResults.publish`), so an interrupted run
    leaves the previous results as they were (never a mixture). A run that fails does not take the
    other runs with it: its summary's status says so, its CSV holds the samples before the failure;
    only when every run failed is nothing published (MasterError)."""
    from . import procs
    target = ResultsTarget(Path(out_dir))
    target.check()                       # a foreign or unusable --out is refused before any work
    procs.remove_stale()
    # a second SIGINT/SIGTERM, or a run past experiment.timeout that never returns from an FMU's call,
    # ends the process at once: the stage goes, nothing is published (docs/results.md)
    watch = procs.Watchdog(kept=f"the previous results in {target.requested} are untouched")
    with watch, target.locked():
        stage = target.new_stage()
        try:
            with procs.removing(stage):
                res = simulate_scenario(scen, fmu_dir, stop=stop, quiet=quiet, warn=warn, watch=watch, kind=kind)
                res.publish(target, figures=figures, mat=mat, stage=stage)
        finally:
            procs.remove_tree(stage)
    return res


def run_scenario(scen, out_dir: Path, fmu_dir: Path | None = None, quiet: bool = False,
                 stop: float | None = None, figures: bool | None = None, warn=None, mat: bool = False,
                 kind: str = "standalone") -> dict:
    """:func:`run_and_publish`, returning {run name: summary}."""
    return run_and_publish(scen, out_dir, fmu_dir, quiet=quiet, stop=stop, figures=figures, warn=warn,
                           mat=mat, kind=kind).summaries()
