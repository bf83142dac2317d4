"""A scenario's results in memory (:class:`ScenarioResults`, one :class:`RunOutcome` per run) and their
publication as a results directory (:meth:`ScenarioResults.save`: CSV per run, summary.json,
metadata.json, optional .mat files and figures, published all-or-nothing)."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .assembly import CheckedSystem
from .cosim.outcome import CosimResult, Status
from .results import ResultsTarget, atomic_write, write_csv_atomic, write_json_atomic
from .scenario import Scenario

__all__ = ["RunOutcome", "ScenarioResults", "write_mat", "mat_name", "status_text"]


def status_text(status: Status, reason: str = "", time: float | None = None) -> str:
    """summary.json's ``status`` of a run: ``completed``, ``unstable: <why>``, ``diverged at t = T s:
    <reason>``, ``failed[ at t = T s]: <reason>``."""
    if status is Status.COMPLETED:
        return "completed"
    if status is Status.DIVERGED:
        return f"diverged at t = {time:.9g} s: {reason}"
    at = f" at t = {time:.9g} s" if time is not None else ""
    if status is Status.UNSTABLE:
        return f"unstable: {reason}"
    return f"{status.value}{at}: {reason}"


@dataclass(frozen=True)
class RunOutcome:
    """One run co-simulated in memory (:func:`subcontact.pipeline.simulate_run`).

    ``result``: its samples (a :class:`~subcontact.cosim.outcome.CosimResult`; for a failed or diverged
    run the samples before it); ``status`` (:class:`~subcontact.cosim.outcome.Status`) and ``reason``
    (why it is not completed; "" when it is); ``diverged_at``: the communication point of a divergence
    or failure (None when it completed); ``summary``: summary.json's entry; ``system``: the checked
    system it ran; ``error``: the MasterError of a failed run (None otherwise)."""

    name: str
    result: CosimResult
    status: Status
    reason: str
    summary: dict
    system: CheckedSystem
    diverged_at: float | None = None
    error: Exception | None = None

    @property
    def units(self) -> dict[str, str]:
        """Unit of each recorded column, from the FMUs' own modelDescriptions."""
        return self.system.units()


def mat_name(column: str) -> str:
    """The MATLAB variable name of a result column: ``q.z`` -> ``q_z`` (letters, digits, ``_``)."""
    name = re.sub(r"\W", "_", column, flags=re.ASCII)
    return name if name[:1].isalpha() else f"v_{name}"


def write_mat(path: Path, columns, data: np.ndarray, units: dict) -> None:
    """One run as a MATLAB file (scipy.io.savemat, format 5): a column vector per signal under
    :func:`mat_name` of its column (``time`` first), plus ``columns`` (the CSV's column names, a cell
    array), ``units`` (their units, in the same order) and ``variables`` (the MATLAB names)."""
    from scipy.io import savemat
    names = [mat_name(c) for c in columns]
    if len(set(names)) != len(names):
        raise ValueError(f"{path.name}: two columns map to one MATLAB name: {sorted(names)}")
    content = {n: np.ascontiguousarray(data[:, i], dtype=float).reshape(-1, 1) for i, n in enumerate(names)}
    content["columns"] = np.array(list(columns), dtype=object)
    content["units"] = np.array([units.get(c, "") for c in columns], dtype=object)
    content["variables"] = np.array(names, dtype=object)
    atomic_write(path, lambda fh: savemat(fh, content, format="5", oned_as="column"), mode="wb")


@dataclass(frozen=True)
class ScenarioResults:
    """Every run of a scenario, in memory (:func:`subcontact.pipeline.simulate_scenario`): ``runs`` by
    name in the scenario's order, the stop and transient used, and each run's FMU provenance."""

    scenario: Scenario
    runs: dict
    stop_used: float
    transient_used: float
    fmus: dict = field(default_factory=dict)
    versions: dict = field(default_factory=dict)

    def summaries(self) -> dict:
        """{run: summary.json's entry}."""
        return {n: o.summary for n, o in self.runs.items()}

    def statuses(self) -> dict:
        """{run: Status}."""
        return {n: o.status for n, o in self.runs.items()}

    def failures(self) -> list[str]:
        """'name: status' of every run that did not complete normally."""
        return [f"{n}: {o.summary['status']}" for n, o in self.runs.items() if o.status is not Status.COMPLETED]

    def failed(self) -> list[str]:
        """'name: status' of every failed run (an FMU error; exit 1 whatever allow_unstable_step says)."""
        return [f"{n}: {o.summary['status']}" for n, o in self.runs.items() if o.status is Status.FAILED]

    def units(self) -> dict[str, str]:
        """metadata.json's ``units``: every run's recorded columns (the later run's unit for a shared name)."""
        out: dict[str, str] = {}
        for o in self.runs.values():
            out.update(o.units)
        return out

    def metadata(self, out_dir: Path | None) -> dict:
        """metadata.json of these results published in ``out_dir`` (None: in memory, no ``files``)."""
        return {"units": self.units(), "scenario": self.scenario.resolved(), "stop_used": self.stop_used,
                "transient_used": self.transient_used, "versions": self.versions, "fmus": self.fmus,
                "files": {n: str(Path(out_dir) / f"{n}.csv") for n in self.runs} if out_dir is not None else {}}

    def save(self, out_dir, *, figures: bool | None = None, mat: bool = False) -> Path:
        """Publish as the results directory ``out_dir`` all-or-nothing (docs/results.md): written into a
        stage next to it under its lock, then exchanged in one step; a foreign or unusable directory is
        refused (ResultsDirError) before anything is written. ``figures`` (default: the scenario's
        ``figures``), ``mat``: also the figures and one ``<run>.mat`` per run. Returns the directory."""
        target = ResultsTarget(Path(out_dir))
        target.check()
        with target.locked():
            self.publish(target, figures=figures, mat=mat)
        return target.requested

    def publish(self, target: ResultsTarget, *, figures: bool | None = None, mat: bool = False,
                stage: Path | None = None) -> None:
        """:meth:`save` into a target the caller has checked and locked (``stage``: one the caller made
        with ``target.new_stage()`` and removes)."""
        from . import procs
        if stage is None:
            stage = target.new_stage()
            try:
                with procs.removing(stage):
                    self.publish(target, figures=figures, mat=mat, stage=stage)
            finally:
                procs.remove_tree(stage)
            return
        self._write(stage, target.requested, mat)
        plottable = not any("note" in o.summary for o in self.runs.values())   # the figures need the roles' signals
        if (self.scenario.figures if figures is None else figures) and plottable:
            from .plots import plot_results
            plot_results(stage)
        with procs.critical():
            target.publish(stage)

    def _write(self, stage: Path, out_dir: Path, mat: bool) -> None:
        units: dict[str, str] = {}
        for name, o in self.runs.items():
            write_csv_atomic(stage / f"{name}.csv", o.result.columns, o.result.data)
            units.update(o.units)
            if mat:
                write_mat(stage / f"{name}.mat", o.result.columns, o.result.data, units)
        write_json_atomic(stage / "summary.json", self.summaries())
        write_json_atomic(stage / "metadata.json", self.metadata(out_dir))
