"""The Python API: run a scenario and get the results back as data.

    import subcontact
    res = subcontact.run("paper_setpoint", overrides={"experiment.stop": 1.0})
    df = res["sliding_pd"].data            # pandas DataFrame indexed by time [s]
    df.attrs["units"]["lambda"]            # 'N'
    res["sliding_pd"].summary["final_error"]["lambda"]
    again = subcontact.load_results("results/paper_setpoint")

Scenarios come from a file, a shipped scenario's name, a dict shaped like the TOML file
(:func:`scenario_from_dict`) or a loaded :class:`~subcontact.scenario.Scenario`; overrides are a dict
of the dotted keys ``--set`` takes. Every change is validated like a file (ScenarioError naming the key).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Union

import numpy as np

from .core.textfile import clip
from .scenario import Scenario, ScenarioError, check_figure_texts, load_scenario, scenario_from_data, with_overrides

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["run", "load_results", "scenario_from_dict", "load", "Results", "RunResult", "ScenarioLike", "run_sweep"]

#: what ``run`` accepts as a scenario
ScenarioLike = Union[str, "os.PathLike[str]", Mapping[str, Any], Scenario]


@dataclass(frozen=True)
class RunResult:
    """One run: ``data`` (DataFrame indexed by ``time`` [s], one column per recorded signal, units in
    ``data.attrs["units"]``), its ``summary`` (summary.json's entry) and ``units`` (column -> unit)."""

    name: str
    data: pd.DataFrame
    summary: dict[str, Any]
    units: dict[str, str]
    label: str = ""

    def unit(self, column: str) -> str:
        return self.units.get(column, "")


@dataclass(frozen=True)
class Results:
    """The results of one scenario: ``runs`` by name, the whole ``metadata`` (metadata.json) and the
    directory they were read from (None when ``run`` kept them in memory)."""

    runs: dict[str, RunResult]
    metadata: dict[str, Any]
    directory: Path | None = None
    summary: dict[str, dict[str, Any]] = field(default_factory=dict)

    def __getitem__(self, run: str) -> RunResult:
        try:
            return self.runs[run]
        except KeyError:
            raise KeyError(f"no run {run!r}; runs: {', '.join(self.runs)}") from None

    def __iter__(self):
        return iter(self.runs.values())

    def __len__(self) -> int:
        return len(self.runs)


def scenario_from_dict(data: Mapping[str, Any], base_dir: str | os.PathLike[str] = ".") -> Scenario:
    """A scenario from a dict shaped like the TOML file (``{"experiment": {"stop": 1.0, "step": 5e-5},
    "runs": [{"controller": "sliding_pd"}], ...}``), validated like a file. Relative paths (vehicle
    files, FMUs) are taken from ``base_dir``."""
    import copy
    if not isinstance(data, Mapping):
        raise ScenarioError(f"a scenario must be a dict, got {type(data).__name__}")
    return scenario_from_data(copy.deepcopy(dict(data)), Path(base_dir).resolve() / "<dict>")


def load(scenario: ScenarioLike, overrides: Mapping[str, Any] | None = None) -> Scenario:
    """The validated scenario of ``scenario`` (see run) with ``overrides`` applied."""
    from .resources import scenario_path
    if isinstance(scenario, Scenario):
        scen = scenario
    elif isinstance(scenario, Mapping):
        scen = scenario_from_dict(scenario)
    elif isinstance(scenario, (str, os.PathLike)):
        scen = load_scenario(scenario_path(scenario))
    else:
        raise ScenarioError(f"scenario must be a path, a shipped scenario's name, a dict or a Scenario, "
                            f"got {type(scenario).__name__}")
    if overrides:
        scen = with_overrides(scen, overrides)
    return scen


def run(scenario: ScenarioLike, overrides: Mapping[str, Any] | None = None,
        out: str | os.PathLike[str] | None = None, *, fmu_dir: str | os.PathLike[str] | None = None,
        stop: float | None = None, figures: bool = False, quiet: bool = True) -> Results:
    """Co-simulate every run of a scenario and return the results.

    ``out``: a results directory to write (CSV per run, summary.json, metadata.json, published
    all-or-nothing as by ``subcontact run``); None: nothing is written, the results stay in memory
    (our FMUs are built into the default directory if they are missing or stale there).
    ``stop`` ends the runs earlier than the scenario (a number on the step grid). Raises ScenarioError
    (bad scenario, override or argument), InvalidSystem (a system that cannot run: names component and
    variable) or MasterError (a run failed: when others completed, their results are written to ``out``
    as by ``subcontact run`` and the exception's ``results`` holds them all, the failed run marked in
    its summary's status). All of them are :class:`~subcontact.SubcontactError`.
    """
    from .cosim.master import MasterError
    from .pipeline import run_and_publish

    scen = load(scenario, overrides)
    if figures:
        check_figure_texts(scen)
    if stop is not None:
        import numbers

        from .timegrid import grid_problem, whole_steps
        if isinstance(stop, bool) or not isinstance(stop, numbers.Real):
            raise ScenarioError(f"stop = {clip(repr(stop), 60)}: must be a number of seconds (a float), got "
                                f"{type(stop).__name__}")
        given, stop = stop, float(stop)          # the message echoes what was given
        if not (scen.start < stop <= scen.stop):
            longer = (f"; to run past the scenario's stop, set it: overrides={{'experiment.stop': {given!r}}}"
                      if stop > scen.stop else "")
            raise ScenarioError(f"stop = {given!r}: must be in ({scen.start!r}, {scen.stop!r}] (the scenario's "
                                f"experiment.start and experiment.stop){longer}")
        if whole_steps(scen.start, stop, scen.step) is None:
            raise ScenarioError(f"stop = {given!r}: {grid_problem(scen.start, stop, scen.step)}")
    fmus = Path(fmu_dir) if fmu_dir is not None else None
    if out is not None:
        failed = run_and_publish(scen, Path(out), fmus, quiet=quiet, stop=stop, figures=figures).failed()
        res = load_results(Path(out))
    else:
        sr = _simulate_in_memory(scen, fmus, stop, quiet)
        res = results_in_memory(sr)
        failed = sr.failed()
    if failed:
        exc = MasterError("; ".join(failed) + (f" (all runs' results written to {out})" if out is not None else ""))
        exc.results = res
        raise exc
    return res


def _simulate_in_memory(scen: Scenario, fmu_dir: Path | None, stop: float | None, quiet: bool):
    from . import procs
    from .pipeline import simulate_scenario
    procs.remove_stale()
    with procs.Watchdog(kept="no file was written") as watch:
        return simulate_scenario(scen, fmu_dir, stop=stop, quiet=quiet, watch=watch)


def _frame(name: str, columns, data, units: dict, scenario_name: str):
    import pandas as pd
    df = pd.DataFrame(data[:, 1:], columns=list(columns[1:]), index=pd.Index(data[:, 0], name="time"))
    run_units = {c: units.get(c, "") for c in df.columns}
    df.attrs["units"] = dict(run_units)
    df.attrs["time_unit"] = "s"
    df.attrs["run"] = name
    df.attrs["scenario"] = scenario_name
    return df, run_units


def results_in_memory(sr) -> Results:
    """:class:`Results` of a :class:`~subcontact.resultset.ScenarioResults` (``directory`` None): the same
    frames, summaries and metadata as :func:`load_results` reads once it is saved (minus the files)."""
    from .results import json_ready
    meta = json_ready(sr.metadata(None))
    summary = json_ready(sr.summaries())
    units = dict(meta.get("units", {}))
    runs = {}
    specs = {r.get("name"): r for r in meta["scenario"].get("runs", []) if isinstance(r, dict)}
    for name, o in sr.runs.items():
        df, run_units = _frame(name, o.result.columns, np.asarray(o.result.data, dtype=np.float64), units,
                               meta["scenario"]["name"])
        label = specs.get(name, {}).get("label")
        runs[name] = RunResult(name, df, summary[name], run_units, label if isinstance(label, str) else name)
    return Results(runs, meta, None, summary)


def load_results(directory: str | os.PathLike[str]) -> Results:
    """Read a results directory (written by ``subcontact run`` or :func:`run`) back as data.

    Each run's CSV is checked against metadata.json and summary.json (its rows against the recorded
    samples, a completed run's last time against the stop time; run names that are not file names of
    this directory are refused): ResultsReadError (a SubcontactError and a ValueError) names the file and
    what is wrong, e.g. a truncated CSV."""
    from .results import read_results

    d = Path(directory)
    meta, summary, tables = read_results(d)
    units = dict(meta.get("units", {}))
    runs = {}
    for t in tables:
        # the doubles as read by numpy (each number to the nearest double: bit-identical to what was written)
        df, run_units = _frame(t.name, t.columns, t.data, units, meta["scenario"]["name"])
        label = t.spec.get("label")
        runs[t.name] = RunResult(t.name, df, t.summary, run_units, label if isinstance(label, str) else t.name)
    return Results(runs, meta, d, summary)


def run_sweep(sweep: str | os.PathLike[str], out: str | os.PathLike[str], *,
              overrides: Mapping[str, Any] | None = None, workers: int | None = None, dask: str | None = None,
              fmu_dir: str | os.PathLike[str] | None = None, progress: bool = False,
              plots: bool = True) -> pd.DataFrame:
    """Run a sweep file (docs/sweeps.md; or a shipped sweep's name, e.g. ``"example"``) into ``out`` (resumed when ``out`` holds it already) and
    return its table: one row per run, the varied values, the metrics (docs/metrics.md) and the
    status. ``overrides``: dotted scenario keys applied to every run (``--set``); ``workers`` local
    processes (default: one per core) or ``dask`` (a scheduler address or ``"local:N"``). The
    invocation's report (counts, wall time, files) is ``table.attrs["report"]``. Raises SweepError (bad
    sweep file or options, a ValueError naming the file and key)."""
    import pandas as pd

    from .reader import toml_value
    from .resources import sweep_path
    from .sweep import load_sweep
    from .sweep import run_sweep as _run_sweep
    sets = [f"{k}={toml_value(v)}" for k, v in (overrides or {}).items()]
    sw = load_sweep(sweep_path(sweep), overrides=sets)
    report = _run_sweep(sw, Path(out), workers=workers, dask=dask,
                        fmu_dir=Path(fmu_dir) if fmu_dir is not None else None, progress=progress, plots=plots)
    table = pd.read_parquet(report["table"])
    table.attrs["report"] = report
    return table
