"""The names callers of the single-run machinery import from here, defined in the modules of their
concern: :mod:`.fmustore` (our FMUs and their checks), :mod:`.assembly` (scenario run ->
checked system), :mod:`.pipeline` (the one run path), :mod:`.metrics`, :mod:`.resultset` (results in
memory and their publication), :mod:`.report` (the summary table).

Results under ``out_dir``: ``<run>.csv`` per run, ``summary.json``, ``metadata.json``, figures.
"""

from __future__ import annotations

from dataclasses import dataclass

from .assembly import (
    CheckedSystem,
    RunSystem,
    assemble,
    closed_loop,
    fmu_path,
    given_values,
    record_units,
    role_parameters,
    run_system,
)
from .cosim.master import MasterError
from .cosim.outcome import Status
from .fmustore import FMU_SIZE_LIMIT, FMUError, check_fmu, default_fmu_dir, ensure_fmus
from .metrics import assess, summarize, thruster_summary
from .pipeline import run_scenario
from .pipeline import simulate_run as _simulate_run
from .report import failed_runs, format_summary, run_failures
from .results import ResultsDirError, save_figure_atomic, write_csv_atomic, write_json_atomic
from .resultset import mat_name, write_mat

__all__ = ["run_scenario", "ensure_fmus", "check_fmu", "FMUError", "FMU_SIZE_LIMIT", "default_fmu_dir",
           "closed_loop", "run_system", "RunSystem", "CheckedSystem", "assemble", "role_parameters", "given_values",
           "fmu_path", "record_units", "simulate_run", "prepare_run", "RunOutcome", "write_csv_atomic",
           "write_json_atomic", "save_figure_atomic", "summarize", "thruster_summary", "assess", "ResultsDirError",
           "run_failures", "failed_runs", "format_summary", "write_mat", "mat_name"]


@dataclass(frozen=True)
class RunOutcome:
    """One run as :func:`simulate_run` returns it here: its samples (``result``), ``status`` (summary.json's
    text), ``summary``, the divergence time (None if it did not diverge), the system it ran, and the
    :class:`~subcontact.resultset.RunOutcome` of :func:`subcontact.pipeline.simulate_run` (``outcome``)."""

    result: object
    status: str
    summary: dict
    diverged_at: float | None
    system: CheckedSystem
    outcome: object = None


def prepare_run(scen, run, fmu_dir, warn=None, pool=None, fmu_remap=None):
    """(CheckedSystem, Master) of one run (InvalidSystem names the scenario and run)."""
    system = assemble(scen, run, fmu_dir, warn=warn, fmu_remap=fmu_remap)
    return system, system.master(warn=warn, pool=pool)


def simulate_run(scen, run, fmu_dir, *, stop=None, warn=None, pool=None, keep_diverged=None, progress=False,
                 prepared=None, quiet=True, fmu_remap=None) -> RunOutcome:
    """:func:`subcontact.pipeline.simulate_run` with the contract this module's callers rely on: a run
    that fails (or diverges without ``keep_diverged``) raises its MasterError."""
    out = _simulate_run(scen, run, fmu_dir, stop=stop, warn=warn, pool=pool, keep_diverged=keep_diverged,
                        progress=progress, system=prepared[0] if prepared is not None else None, quiet=quiet,
                        fmu_remap=fmu_remap)
    if out.status is Status.FAILED:
        raise out.error if out.error is not None else MasterError(out.reason)
    return RunOutcome(out.result, out.summary["status"], out.summary, out.diverged_at, out.system, out)
