"""The benchmark's tasks: ``tasks/*.toml`` (docs/benchmark.md), read and validated by the one reader
(:mod:`subcontact.reader`): every problem at once, one line each, naming the file and the key.

A task is a scenario (a shipped one by name or a file relative to the task file) with overrides, a set
of variants (named ones, noise seeds or Monte Carlo draws of the vehicle), the metric that ranks the
controllers and the thresholds a controller must meet to pass. :func:`task_scenario` resolves one
variant of a task into a validated :class:`~subcontact.scenario.Scenario` whose runs are the given
controllers.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path

from ..core.textfile import InputFileError, clip, load_toml
from ..metrics import SCORE_UNITS
from ..reader import InputError, Reader, toml_value
from ..sweep.load import base_scenario_path  # a task's scenario resolves as a sweep's does

__all__ = ["TaskError", "Task", "Variant", "Threshold", "load_task", "load_tasks", "shipped_tasks", "task_path",
           "task_scenario", "METRICS", "DEFAULT_METRICS"]

#: every metric a scorecard row holds (units: metrics.SCORE_UNITS; definitions: docs/metrics.md)
METRICS = ("lambda_rms_error", "lambda_max_error", "lambda_final_error", "settling_lambda", "settling_posture",
           "position_rms_error", "attitude_rms_error", "z_rms_error", "theta_rms_error", "x_max_error",
           "contact_losses", "time_off_surface", "saturation_fraction", "effort_force", "effort_moment",
           "chattering_force", "chattering_moment", "thrust_tv")
#: the metrics a task's table shows unless it names its own
DEFAULT_METRICS = ("lambda_rms_error", "lambda_max_error", "settling_lambda", "settling_posture",
                   "position_rms_error", "attitude_rms_error", "contact_losses", "effort_force", "chattering_force")
_TOP = {"task", "variants", "montecarlo", "thresholds", "runs"}
_HEAD = {"name", "description", "scenario", "set", "seeds", "seed_keys", "metrics", "rank_by", "pass_fraction",
         "requires"}
#: at most this many variants per task (each is a run per controller)
MAX_VARIANTS = 1000


class TaskError(InputError):
    """An invalid task file (one line per problem: file, key, problem) or an unknown task name."""


@dataclass(frozen=True)
class Threshold:
    metric: str
    max: float = math.inf
    min: float = -math.inf

    def holds(self, value) -> bool:
        """The value is a number within [min, max] (NaN, a missing value or an unsettled +inf fail a max)."""
        if value is None or isinstance(value, bool) or not isinstance(value, (int, float)) or math.isnan(value):
            return False
        return self.min <= value <= self.max

    def text(self) -> str:
        unit = SCORE_UNITS.get(self.metric, "")
        unit = "" if unit in ("", "1") else f" {unit}"
        if math.isinf(self.min):
            return f"{self.metric} <= {self.max:g}{unit}"
        if math.isinf(self.max):
            return f"{self.metric} >= {self.min:g}{unit}"
        return f"{self.min:g} <= {self.metric} <= {self.max:g}{unit}"


@dataclass(frozen=True)
class Variant:
    name: str
    overrides: tuple[str, ...] = ()
    seed: int | None = None           # the noise seed, or the Monte Carlo draw's index
    values: dict = field(default_factory=dict)      # a Monte Carlo draw's sampled values (key -> value)


@dataclass(frozen=True)
class Task:
    path: Path
    name: str
    description: str
    scenario: Path
    overrides: tuple[str, ...]
    variants: tuple[Variant, ...]
    metrics: tuple[str, ...]
    rank_by: str
    thresholds: tuple[Threshold, ...]
    pass_fraction: float
    requires: str = ""                   # a plant feature the scenario needs; skipped (with this) when missing
    runs: tuple = ()                     # extra baseline runs of this task ([[runs]] tables of the scenario schema)
    nominal: bool = False                # Monte Carlo over the vehicle: every controller keeps the nominal M_hat
    montecarlo: dict = field(default_factory=dict)   # {"sweep": path, "samples": n, "seed": s} (for the report)

    def available(self) -> bool:
        return self.scenario.is_file()

    def skip_reason(self) -> str:
        return (f"needs {self.requires}: the scenario {self.scenario} is not in this installation"
                if self.requires else "")


def task_dir() -> Path:
    from ..resources import data_root
    return data_root() / "tasks"


def shipped_tasks() -> list[Path]:
    """The default battery: every tasks/*.toml, in name order."""
    return sorted(task_dir().glob("*.toml"))


def task_path(name: str) -> Path:
    """A task file: an existing path as given, else a shipped task by name (``paper_setpoint``)."""
    p = Path(name)
    if os.path.exists(p) or len(p.parts) > 1 or p.suffix == ".toml" and p.exists():
        return p
    stem = p.name[:-5] if p.name.endswith(".toml") else p.name
    return task_dir() / f"{stem}.toml"


def _head(rd: Reader, data: dict, path: Path) -> dict:
    t = rd.table(data, "task", _HEAD, required=("scenario",))
    name = rd.string(t, "name", "task", default=path.stem)
    if not name or not name.replace("_", "").replace("-", "").isalnum() or not name.isascii() or len(name) > 100:
        raise rd.err("task.name", f"must be at most 100 ASCII letters, digits, '_' or '-', got {clip(repr(name))}")
    desc = rd.string(t, "description", "task", default="")
    scen = rd.string(t, "scenario", "task")
    overrides = rd.strings(t, "set", "task", '"KEY=VALUE" strings like --set, e.g. ["experiment.stop=3.0"]')
    for i, item in enumerate(overrides):
        if "=" not in item:
            raise rd.err(f"task.set[{i}]", f"must be KEY=VALUE, got {clip(repr(item))}")
    metrics = tuple(rd.strings(t, "metrics", "task", "metric names")) or DEFAULT_METRICS
    for m in metrics:
        if m not in METRICS:
            raise rd.err("task.metrics", f"unknown metric {clip(repr(m))}; known: {', '.join(METRICS)}")
    rank_by = rd.string(t, "rank_by", "task", default="lambda_rms_error", choices=METRICS)
    frac = rd.number(t, "pass_fraction", "task", default=1.0, low=0.0, high=1.0)
    requires = rd.string(t, "requires", "task", default="")
    seeds = t.get("seeds", [])
    if not isinstance(seeds, list) or any(isinstance(s, bool) or not isinstance(s, int) or s < 0 for s in seeds):
        raise rd.err("task.seeds", f"must be a list of integers >= 0, got {clip(repr(seeds))}")
    if len(set(seeds)) != len(seeds):
        raise rd.err("task.seeds", f"has a seed twice: {clip(repr(seeds))}")
    seed_keys = rd.strings(t, "seed_keys", "task", 'scenario keys each seed sets, e.g. '
                                                   '["system.components.3.parameters.seed"]')
    if seeds and not seed_keys:
        raise rd.err("task.seed_keys", "missing: the scenario keys that each of task.seeds sets")
    if seed_keys and not seeds:
        raise rd.err("task.seeds", "missing: task.seed_keys is given without seeds")
    return {"name": name, "description": desc, "scenario": base_scenario_path(path, scen), "scenario_name": scen,
            "overrides": tuple(overrides), "metrics": metrics, "rank_by": rank_by, "pass_fraction": frac,
            "requires": requires, "seeds": seeds, "seed_keys": seed_keys}


def _variants(rd: Reader, data: dict) -> list[Variant]:
    raw = data.get("variants", [])
    if not isinstance(raw, list) or not all(isinstance(v, dict) for v in raw):
        raise rd.err("variants", "must be an array of tables ([[variants]] with name and set)")
    out, names = [], set()
    for i, v in enumerate(raw):
        where = f"variants[{i}]"
        rd.no_unknown(v, where, {"name", "set"})
        name = rd.string(v, "name", where)
        if not name or not name.replace("_", "").replace("-", "").replace(".", "").isalnum() or name in names:
            raise rd.err(f"{where}.name", f"must be a new name of letters, digits, '_', '-', '.', "
                                          f"got {clip(repr(name))}")
        names.add(name)
        sets = rd.strings(v, "set", where, '"KEY=VALUE" strings')
        for j, item in enumerate(sets):
            if "=" not in item:
                raise rd.err(f"{where}.set[{j}]", f"must be KEY=VALUE, got {clip(repr(item))}")
        out.append(Variant(name, tuple(sets)))
    return out


def _thresholds(rd: Reader, data: dict) -> list[Threshold]:
    t = rd.table(data, "thresholds", None)
    out = []
    for metric, spec in t.items():
        where = f"thresholds.{metric}"
        if metric not in METRICS:
            raise rd.err(where, f"unknown metric; known: {', '.join(METRICS)}")
        if not isinstance(spec, dict) or not spec:
            raise rd.err(where, "must be a table { max = ... } and/or { min = ... }")
        rd.no_unknown(spec, where, {"max", "min"})
        hi = rd.number(spec, "max", where, default=math.inf) if "max" in spec else math.inf
        lo = rd.number(spec, "min", where, default=-math.inf) if "min" in spec else -math.inf
        if lo > hi:
            raise rd.err(where, f"min {lo:g} > max {hi:g}")
        out.append(Threshold(metric, hi, lo))
    return out


def _montecarlo(rd: Reader, data: dict, path: Path, head: dict | None):
    """(variants, {"sweep", "samples", "seed"}) of the [montecarlo] table: the distributions of a sweep
    file (its [montecarlo], seed and base values), drawn ``samples`` times."""
    if "montecarlo" not in data:
        return [], {}
    mc = rd.table(data, "montecarlo", {"sweep", "samples"}, required=("sweep", "samples"))
    from dataclasses import replace

    from ..resources import sweep_path
    from ..sweep import SweepError, expand, load_sweep
    name = rd.string(mc, "sweep", "montecarlo")
    n = rd.number(mc, "samples", "montecarlo", integer=True, low=1, high=MAX_VARIANTS)
    p = Path(name)
    sp = path.parent / p if not p.is_absolute() and (path.parent / p).exists() else sweep_path(name)
    try:
        sw = load_sweep(sp)
    except SweepError as exc:
        raise rd.err("montecarlo.sweep", f"{sp}: {exc.problems[0]}") from None
    if not sw.montecarlo:
        raise rd.err("montecarlo.sweep", f"{sp} has no [montecarlo] table")
    if sw.grid:
        raise rd.err("montecarlo.sweep", f"{sp} has a [grid]: a task takes its Monte Carlo distributions only")
    sw = replace(sw, samples=n)
    variants = [Variant(f"draw{pt.index:03d}", tuple(f"{k}={toml_value(v)}" for k, v in pt.values.items()),
                        pt.index, dict(pt.values)) for pt in expand(sw)]
    return variants, {"sweep": str(sp), "samples": n, "seed": sw.seed, "nominal": sw.pin_controller_model,
                      "keys": list(sw.varied)}


def _runs(rd: Reader, data: dict) -> tuple:
    raw = data.get("runs", [])
    if not isinstance(raw, list) or not all(isinstance(r, dict) for r in raw):
        raise rd.err("runs", "must be an array of tables ([[runs]] as in a scenario file)")
    for i, r in enumerate(raw):
        if not isinstance(r.get("name"), str):
            raise rd.err(f"runs[{i}].name", "missing key: an extra baseline needs a name")
    return tuple(raw)


def load_task(path) -> Task:
    """Read and validate a task file; raise TaskError listing every problem (file, key, problem). Each
    variant's scenario is resolved once here (with the baselines as its runs), so a key the scenario
    refuses is reported now, not in the middle of a score."""
    path = Path(path)
    try:
        data = load_toml(path)
    except InputFileError as exc:
        raise TaskError(f"{clip(path, 300)}: {'task file ' if 'not found' in str(exc) else ''}{exc}") from None
    rd = Reader(path, error=TaskError)
    rd.section(rd.no_unknown, data, "", _TOP)
    head = rd.section(_head, rd, data, path)
    named = rd.section(_variants, rd, data)
    thresholds = rd.section(_thresholds, rd, data)
    mc = rd.section(_montecarlo, rd, data, path, head)
    runs = rd.section(_runs, rd, data)
    rd.done()
    assert head is not None and named is not None and thresholds is not None and mc is not None and runs is not None
    variants = list(named)
    if head["seeds"]:
        if variants or mc[0]:
            rd.add(rd.err("task.seeds", "give one kind of variants: seeds, [[variants]] or [montecarlo]"))
        variants = [Variant(f"seed{s}", tuple(f"{k}={s}" for k in head["seed_keys"]), s) for s in head["seeds"]]
    if mc[0]:
        if named:
            rd.add(rd.err("variants", "give one kind of variants: seeds, [[variants]] or [montecarlo]"))
        variants = mc[0]
    rd.done()
    task = Task(path=path, name=head["name"], description=head["description"], scenario=head["scenario"],
                overrides=head["overrides"], variants=tuple(variants or [Variant("nominal")]),
                metrics=head["metrics"], rank_by=head["rank_by"], thresholds=tuple(thresholds),
                pass_fraction=head["pass_fraction"], requires=head["requires"], runs=runs,
                nominal=bool(mc[1].get("nominal", False)), montecarlo=mc[1])
    if not task.available():
        if task.requires:
            return task                      # skipped when scored, with its reason
        raise TaskError(f"{path}: task.scenario: {head['scenario_name']!r}: scenario not found ({task.scenario})")
    from ..scenario import ScenarioError
    from .controllers import BASELINES
    for v in task.variants:
        try:
            task_scenario(task, v, BASELINES)
        except ScenarioError as exc:
            for p in exc.problems:
                rd.add(TaskError(f"{path}: variant {v.name}: {p}"))
    rd.done()
    return task


def load_tasks(names=None) -> list[Task]:
    """The tasks named (shipped names or files; None: the default battery), every problem of every file
    at once (TaskError)."""
    given = [str(n) for n in names] if names else [str(p) for p in shipped_tasks()]
    if not given:
        raise TaskError(f"no task files in {task_dir()}")
    tasks, problems = [], []
    for name in given:
        p = task_path(name)
        if not p.is_file():
            known = ", ".join(q.stem for q in shipped_tasks())
            problems.append(f"--tasks: {clip(name, 200)}: no such task file ({p}); shipped tasks: {known}")
            continue
        try:
            tasks.append(load_task(p))
        except TaskError as exc:
            problems.extend(exc.problems)
    names_seen: dict[str, Path] = {}
    for t in tasks:
        if t.name in names_seen:
            problems.append(f"{t.path}: task.name: {t.name!r} is also the name of {names_seen[t.name]}")
        names_seen[t.name] = t.path
    if problems:
        raise TaskError(problems)
    return tasks


def task_scenario(task: Task, variant: Variant, runs: list[dict]):
    """The validated scenario of one variant of a task with ``runs`` (scenario [[runs]] tables) as its
    runs (the task's own extra baselines appended). With a Monte Carlo over the vehicle and the nominal
    controller model, each run with gains keeps the nominal vehicle's M_hat (a user's FMU gets it as its
    ``M_hat.*`` parameters when it has them: the controllers' own pins are in ``runs``)."""
    import copy

    from ..scenario import scenario_from_data
    from ..scenario.overrides import apply_overrides
    base = load_toml(task.scenario)
    sets = tuple(task.overrides) + tuple(variant.overrides)
    data = apply_overrides(base, sets) if sets else copy.deepcopy(base)
    data["runs"] = [copy.deepcopy(r) for r in list(runs) + list(task.runs)]
    return scenario_from_data(data, task.scenario, sets)
