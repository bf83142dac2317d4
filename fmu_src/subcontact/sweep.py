"""Studies at scale: ``subcontact sweep SWEEP.toml`` (schema and metrics: docs/sweeps.md, docs/metrics.md).

A sweep file names a base scenario and what varies: a ``[grid]`` (cartesian product of value lists)
and/or ``[montecarlo]`` (uniform, normal, log-uniform or relative +-x % around the base value, with a
seed and N samples) over any scenario key. Every sampled point becomes ``KEY=VALUE`` overrides applied
and validated exactly like ``--set`` (:func:`subcontact.scenario.load_scenario`), so a sweep accepts
precisely the keys and values a scenario accepts.

The result is one tidy table, one row per (point, run of the scenario): the varied values, the run's
metrics and its status (``completed`` / ``diverged`` at t / ``failed`` with the message), as Parquet and
CSV. A failed or diverged run is a row. Rows are keyed by a hash of the resolved scenario and the run,
so a sweep started again skips what its table already holds (resume).

Executors: local processes (default, one per core) or Dask distributed (``--dask ADDRESS`` or
``--dask local:N``; optional extra ``subcontact[dask]``). The client validates every point and ships the
resolved scenario; the FMUs travel to the Dask workers as bytes, extracted once per worker process.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
import sys
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import runner as _runner  # noqa: F401 - the single-run machinery every sweep uses: imported with
# this module (~30 ms), not inside run_sweep (benchmarks/sweep_scaling.py times run_sweep after the imports)
from .scenario import Scenario, ScenarioError, force_bound, load_scenario
from .core.errors import SubcontactError

__all__ = ["SweepError", "Sweep", "Dist", "load_sweep", "expand", "run_sweep", "metrics", "scenario_hash",
           "DISTRIBUTIONS", "TABLE"]

DISTRIBUTIONS = ("uniform", "normal", "loguniform", "relative")
#: columns of a row besides the varied keys (definitions: docs/metrics.md)
METRICS = ("lambda_rms_error", "lambda_max_error", "lambda_final_error", "lambda_ok",
           "x_rms_error", "x_max_error", "x_final_error", "z_rms_error", "z_max_error", "z_final_error",
           "theta_rms_error", "theta_max_error", "theta_final_error",
           "settling_lambda", "settling_z", "settling_theta", "posture_ok",
           "saturation_fraction", "saturation_fraction_after_transient", "saturated_thrusters_max",
           "diverged_at", "step", "h_bound", "force_loop_rho", "steps", "sim_time_s", "task_time_s")
TABLE = "table"          # <out>/table.parquet, <out>/table.csv
_STATE = "sweep.json"
_JOURNAL = "rows.jsonl"  # the rows since the last checkpoint of the table, one JSON line each


class SweepError(SubcontactError, ValueError):
    """Invalid sweep file or options: the message names the file, key and problem."""


@dataclass(frozen=True)
class Dist:
    """One Monte Carlo distribution. ``relative``: uniform in base * (1 +- pct/100)."""
    kind: str
    low: float = math.nan
    high: float = math.nan
    mean: float = math.nan
    std: float = math.nan
    pct: float = math.nan

    def sample(self, rng: np.random.Generator, n: int, base: float | None = None) -> np.ndarray:
        if self.kind == "uniform":
            return rng.uniform(self.low, self.high, n)
        if self.kind == "normal":
            return rng.normal(self.mean, self.std, n)
        if self.kind == "loguniform":
            return np.exp(rng.uniform(math.log(self.low), math.log(self.high), n))
        f = self.pct / 100.0
        return base * rng.uniform(1.0 - f, 1.0 + f, n)


@dataclass(frozen=True)
class Plot:
    kind: str                    # line | heatmap | ecdf | histogram | sensitivity
    x: str = ""
    y: str = ""
    z: str = ""
    metric: str = ""
    by: str = "run"
    logx: bool = False
    logy: bool = False
    threshold: float = math.nan
    bound: bool = False
    title: str = ""

    @property
    def column(self) -> str:
        """The metric this plot shows: z of a heat map, y of a line, else metric."""
        return self.z if self.kind == "heatmap" else (self.y if self.kind == "line" else (self.metric or self.y))


@dataclass(frozen=True)
class Sweep:
    path: Path
    name: str
    description: str
    scenario: Path
    fixed: tuple[str, ...]                # KEY=VALUE applied to every point
    grid: tuple[tuple[str, tuple], ...]   # (key, values)
    montecarlo: tuple[tuple[str, Dist], ...]
    samples: int
    seed: int
    runs: tuple[str, ...]                 # which [[runs]] of the scenario (empty: all)
    pin_controller_model: bool            # M_hat of every run stays the nominal vehicle's
    timeseries: bool
    force_tolerance: float                # relative, for the lambda_ok criterion
    plots: tuple[Plot, ...] = ()
    timeseries_interval: float | None = None   # the shared time grid's spacing (None: the coarsest run's)
    base: Scenario | None = field(default=None, compare=False)
    base_values: dict = field(default_factory=dict, compare=False)

    @property
    def varied(self) -> tuple[str, ...]:
        return tuple(k for k, _ in self.grid) + tuple(k for k, _ in self.montecarlo)

    def size(self) -> int:
        n = math.prod(len(v) for _, v in self.grid) if self.grid else 1
        return n * (self.samples if self.montecarlo else 1) * len(self.selected_runs())

    def selected_runs(self) -> tuple[str, ...]:
        return self.runs or tuple(r.name for r in self.base.runs)


# ------------------------------------------------------------------------------------------------
# loading and validation

def _toml_value(v) -> str:
    """A Python value as a TOML value for an override (floats round-trip exactly)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {v!r} as a TOML value")


def _lookup(data, key: str):
    node = data
    for part in key.split("."):
        if isinstance(node, list) and part.isdigit() and int(part) < len(node):
            node = node[int(part)]
        elif isinstance(node, dict) and part in node:
            node = node[part]
        else:
            return None
    return node


def base_value(scen: Scenario, key: str):
    """The value of a scenario key in the resolved base scenario (for ``relative`` distributions):
    the file's value, else the vehicle preset's parameter, the run's gain, or the resolved value."""
    v = _lookup(scen.raw, key)
    if v is None and key.startswith("vehicle.overrides."):
        v = scen.vehicle.to_flat().get(key[len("vehicle.overrides."):])
    if v is None and key.startswith("runs."):
        parts = key.split(".")
        if len(parts) == 4 and parts[1].isdigit() and parts[2] == "gains" and int(parts[1]) < len(scen.runs):
            v = getattr(scen.runs[int(parts[1])].gains, parts[3], None)
    if v is None:
        v = _lookup(scen.resolved(), key)
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return None
    return float(v)


class _R:
    def __init__(self, path):
        self.path = path

    def err(self, key, problem):
        return SweepError(f"{self.path}: {key}: {problem}")

    def num(self, d, key, where, default=None, positive=False, integer=False):
        if key not in d:
            if default is None:
                raise self.err(f"{where}.{key}", "missing key")
            return default
        v = d[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or (integer and not isinstance(v, int)):
            raise self.err(f"{where}.{key}", f"must be {'an integer' if integer else 'a number'}, got {v!r}")
        if not math.isfinite(v):
            raise self.err(f"{where}.{key}", f"must be finite, got {v!r}")
        if positive and not v > 0:
            raise self.err(f"{where}.{key}", f"must be > 0, got {v!r}")
        return v

    def table(self, d, key, allowed):
        t = d.get(key, {})
        if not isinstance(t, dict):
            raise self.err(key, f"must be a table, got {type(t).__name__}")
        bad = sorted(set(t) - set(allowed)) if allowed is not None else []
        if bad:
            raise self.err(f"{key}.{bad[0]}", f"unknown key; allowed here: {', '.join(sorted(allowed))}")
        return t


#: at most this many rows (points x runs) per sweep: its points are resolved and held before the first run
#: (1-15 ms and ~14 kB per point: sweeps/model_uncertainty.toml's, measured on the loaded 2-core machine), so the
#: limit already means up to ~25 min of preparation and ~1.4 GB; a larger study is several sweeps
MAX_ROWS = 100_000
#: at most this many instants on the shared time grid of one run's series ([outputs] timeseries_interval)
MAX_SERIES_SAMPLES = 10_000_000


def _kind(v) -> str:
    """The TOML type of a value (a grid key's values must share it: they are one column of the table)."""
    if isinstance(v, bool):
        return "boolean"
    if isinstance(v, (int, float)):
        return "number"
    if isinstance(v, str):
        return "string"
    if isinstance(v, list):
        inner = {_kind(x) for x in v}
        return "array" if not inner else (f"array of {inner.pop()}" if len(inner) == 1 else "mixed array")
    if isinstance(v, dict):
        return "table"
    return type(v).__name__


def _base_scenario_path(sweep_path: Path, name: str) -> Path:
    """``[sweep] scenario``: a file relative to the sweep file (or absolute), else a shipped scenario by
    name (``paper_setpoint``), as ``subcontact run`` resolves them."""
    from .resources import scenario_path
    p = Path(name)
    if not p.is_absolute():
        rel = sweep_path.parent / p
        if os.path.exists(rel) or len(p.parts) > 1:
            return rel
    return scenario_path(name)


#: what the scenario's messages say for a value of the wrong type (a Monte Carlo key must take real numbers)
_NOT_REAL = ("must be an integer", "must be a string", "must be true or false")

_DIST_KEYS = {"uniform": ("low", "high"), "normal": ("mean", "std"), "loguniform": ("low", "high"),
              "relative": ("pct",)}
_PLOT_KINDS = ("line", "heatmap", "ecdf", "histogram", "sensitivity")


def _dist(rd: _R, key: str, t) -> Dist:
    where = f"montecarlo.{key}"
    if not isinstance(t, dict):
        raise rd.err(where, 'must be a table like { dist = "relative", pct = 50 }')
    kind = t.get("dist")
    if kind not in DISTRIBUTIONS:
        raise rd.err(f"{where}.dist", f"must be one of {', '.join(DISTRIBUTIONS)}, got {kind!r}")
    need = _DIST_KEYS[kind]
    bad = sorted(set(t) - set(need) - {"dist"})
    if bad:
        raise rd.err(f"{where}.{bad[0]}", f"unknown key for dist = {kind!r}; give {', '.join(need)}")
    kw = {k: float(rd.num(t, k, where)) for k in need}
    if kind in ("uniform", "loguniform") and not kw["high"] > kw["low"]:
        raise rd.err(f"{where}.high", f"must be > low ({kw['low']}), got {kw['high']}")
    if kind == "uniform" and not math.isfinite(kw["high"] - kw["low"]):
        raise rd.err(where, f"high - low must be a finite number (numpy samples low + (high - low) u), got "
                            f"{kw['high']} - {kw['low']}")
    if kind == "loguniform" and not kw["low"] > 0:
        raise rd.err(f"{where}.low", f"must be > 0 for a log-uniform distribution, got {kw['low']}")
    if kind == "normal" and not kw["std"] > 0:
        raise rd.err(f"{where}.std", f"must be > 0, got {kw['std']}")
    if kind == "relative" and not 0 < kw["pct"] < 100:
        raise rd.err(f"{where}.pct", f"must be in (0, 100) (per cent around the base value), got {kw['pct']}")
    return Dist(kind, **kw)


def load_sweep(path, overrides=()) -> Sweep:
    """Read and validate a sweep file; raise SweepError naming file, key and problem.

    The base scenario is loaded with the fixed overrides, and each varied key is checked once by
    loading the scenario with that key set (to its first grid value or a sample), so an unknown key or
    a value of the wrong type is reported here, not in the middle of the sweep."""
    path = Path(path)
    rd = _R(path)
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError:
        raise SweepError(f"{path}: sweep file not found") from None
    except IsADirectoryError:
        raise SweepError(f"{path}: is a directory, not a sweep file") from None
    except tomllib.TOMLDecodeError as exc:
        raise SweepError(f"{path}: not valid TOML: {exc}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SweepError(f"{path}: cannot read: {exc}") from None
    rd.table({"": data}, "", {"sweep", "grid", "montecarlo", "outputs", "plots"})
    sw = rd.table(data, "sweep", {"name", "description", "scenario", "set", "runs", "samples", "seed",
                                  "controller_model"})
    if "scenario" not in sw:
        raise rd.err("sweep.scenario", 'missing key: the base scenario file, e.g. scenario = "../scenarios/paper_setpoint.toml"')
    if not isinstance(sw["scenario"], str):
        raise rd.err("sweep.scenario", f"must be a file name, got {sw['scenario']!r}")
    scen_path = _base_scenario_path(path, sw["scenario"])
    name = sw.get("name", path.stem)
    if not isinstance(name, str) or not name or not name.replace("_", "").replace("-", "").isalnum():
        raise rd.err("sweep.name", f"must be letters, digits, '_' or '-' (it names the output directory), got {name!r}")
    desc = sw.get("description", "")
    if not isinstance(desc, str):
        raise rd.err("sweep.description", f"must be a string, got {desc!r}")
    fixed = sw.get("set", [])
    if not isinstance(fixed, list) or not all(isinstance(x, str) for x in fixed):
        raise rd.err("sweep.set", 'must be a list of "KEY=VALUE" strings like --set, e.g. ["experiment.stop=2.0"]')
    fixed = list(fixed) + list(overrides)
    runs = sw.get("runs", [])
    if not isinstance(runs, list) or not all(isinstance(x, str) for x in runs):
        raise rd.err("sweep.runs", 'must be a list of run names of the scenario, e.g. ["sliding_pd"]')
    cm = sw.get("controller_model", "nominal")
    if cm not in ("nominal", "actual"):
        raise rd.err("sweep.controller_model", f'must be "nominal" (M_hat of the base vehicle, the default) or '
                                                f'"actual" (M_hat of each varied vehicle), got {cm!r}')

    try:
        base = load_scenario(scen_path, overrides=fixed)
    except ScenarioError as exc:
        raise SweepError(f"{path}: sweep.scenario / sweep.set: {exc}") from None
    names = [r.name for r in base.runs]
    for r in runs:
        if r not in names:
            raise rd.err("sweep.runs", f"no run {r!r} in {scen_path}; runs: {', '.join(names)}")

    grid_t = rd.table(data, "grid", None)
    grid = []
    for key, vals in grid_t.items():
        if not isinstance(vals, list) or not vals:
            raise rd.err(f"grid.{key}", f"must be a non-empty list of values, got {vals!r}")
        kinds = {_kind(v) for v in vals}
        mixed = next((v for v in vals if "mixed array" in _kind(v)), None)
        if mixed is not None:
            raise rd.err(f"grid.{key}", f"value {mixed!r} mixes types in an array")
        if len(kinds) > 1:
            first = _kind(vals[0])
            odd = next(v for v in vals if _kind(v) != first)
            raise rd.err(f"grid.{key}", f"mixes value types ({first} {vals[0]!r} and {_kind(odd)} {odd!r}): the values "
                                        f"of one key are one column of the table; give one type")
        if len({_toml_value(v) for v in vals}) < len(vals):
            raise rd.err(f"grid.{key}", f"has repeated values: {vals!r}")
        grid.append((key, tuple(vals)))
    mc_t = rd.table(data, "montecarlo", None)
    mc = [(key, _dist(rd, key, t)) for key, t in mc_t.items()]
    dup = set(grid_t) & set(mc_t)
    if dup:
        raise rd.err(f"montecarlo.{sorted(dup)[0]}", "is also in [grid]; vary a key one way")
    samples = rd.num(sw, "samples", "sweep", default=0, integer=True)
    if mc and samples < 1:
        raise rd.err("sweep.samples", "[montecarlo] needs samples = N (an integer >= 1)")
    if samples and not mc:
        raise rd.err("sweep.samples", "given without a [montecarlo] table")
    seed = rd.num(sw, "seed", "sweep", default=0, integer=True)
    if seed < 0:
        raise rd.err("sweep.seed", f"must be an integer >= 0 (numpy's default_rng takes no negative seed), got {seed}")
    if not grid and not mc:
        raise rd.err("grid", "nothing varies: give a [grid] and/or a [montecarlo] table")
    n_runs = len(runs) or len(base.runs)
    n_points = math.prod(len(v) for _, v in grid) * (samples if mc else 1)
    if n_points * n_runs > MAX_ROWS:
        where = "sweep.samples" if mc and samples * n_runs > MAX_ROWS else "grid"
        sizes = " x ".join([str(len(v)) for _, v in grid] + ([f"{samples} samples"] if mc else []))
        raise rd.err(where, f"{sizes} x {n_runs} run(s) = {n_points * n_runs:.4g} rows, more than a sweep may have "
                            f"({MAX_ROWS}); split it into several sweeps")

    base_values = {}
    for key, d in mc:
        if d.kind == "relative":
            b = base_value(base, key)
            if b is None:
                raise rd.err(f"montecarlo.{key}", f"dist = \"relative\" needs a numeric base value, and {scen_path} "
                                                  f"has none for {key!r}; give dist = \"uniform\" with low, high")
            base_values[key] = b

    ot = rd.table(data, "outputs", {"timeseries", "force_tolerance", "timeseries_interval"})
    ts = ot.get("timeseries", False)
    if not isinstance(ts, bool):
        raise rd.err("outputs.timeseries", f"must be true or false, got {ts!r}")
    ts_dt = float(rd.num(ot, "timeseries_interval", "outputs", positive=True)) if "timeseries_interval" in ot else None
    if ts_dt is not None and not ts:
        raise rd.err("outputs.timeseries_interval", "given without timeseries = true")
    if ts_dt is not None and not ts_dt < base.stop - base.start:
        raise rd.err("outputs.timeseries_interval", f"must be shorter than the run ({base.stop - base.start} s), "
                                                    f"got {ts_dt}")
    if ts_dt is not None:
        stops = [v for k, vals in grid if k == "experiment.stop" for v in vals if _kind(v) == "number"]
        span = max([base.stop, *stops]) - base.start
        if span / ts_dt > MAX_SERIES_SAMPLES:
            raise rd.err("outputs.timeseries_interval", f"{ts_dt} s gives {span / ts_dt:.3g} samples per run over "
                                                        f"{span} s, more than {MAX_SERIES_SAMPLES}; give at least "
                                                        f"{span / MAX_SERIES_SAMPLES:.3g} s")
    tol = float(rd.num(ot, "force_tolerance", "outputs", default=0.01, positive=True))

    plots = []
    pl = data.get("plots", [])
    if not isinstance(pl, list):
        raise rd.err("plots", "must be an array of tables: [[plots]]")
    for i, p in enumerate(pl):
        where = f"plots[{i}]"
        if not isinstance(p, dict):
            raise rd.err(where, "must be a table")
        bad = sorted(set(p) - set(Plot.__dataclass_fields__))
        if bad:
            raise rd.err(f"{where}.{bad[0]}", f"unknown key; allowed: {', '.join(Plot.__dataclass_fields__)}")
        if p.get("kind") not in _PLOT_KINDS:
            raise rd.err(f"{where}.kind", f"must be one of {', '.join(_PLOT_KINDS)}, got {p.get('kind')!r}")
        for k, v in p.items():
            want = {"logx": bool, "logy": bool, "bound": bool, "threshold": (int, float)}.get(k, str)
            if not isinstance(v, want) or (want is not bool and isinstance(v, bool)):
                raise rd.err(f"{where}.{k}", f"must be {'true or false' if want is bool else 'a number' if k == 'threshold' else 'a string'}, "
                                             f"got {v!r}")
        if "title" in p:
            problem = _mathtext_problem(p["title"])
            if problem:
                raise rd.err(f"{where}.title", f"matplotlib cannot draw {p['title']!r}: {problem} (a literal $ is \\$)")
        try:
            plots.append(Plot(**{k: (float(v) if k == "threshold" else v) for k, v in p.items()}))
        except (TypeError, ValueError) as exc:
            raise rd.err(where, str(exc)) from None

    sweep = Sweep(path=path, name=name, description=desc, scenario=scen_path, fixed=tuple(fixed),
                  grid=tuple(grid), montecarlo=tuple(mc), samples=int(samples), seed=int(seed),
                  runs=tuple(runs), pin_controller_model=(cm == "nominal"), timeseries=ts,
                  force_tolerance=tol, plots=tuple(plots), timeseries_interval=ts_dt, base=base, base_values=base_values)
    # each varied key once, at a representative value: unknown keys and wrong types are schema errors
    probe = {k: v[0] for k, v in grid}
    rng = np.random.default_rng(seed)
    probe.update({k: float(d.sample(rng, 1, base_values.get(k))[0]) for k, d in mc})
    for key, val in probe.items():
        try:
            load_scenario(scen_path, overrides=list(sweep_pins(sweep)) + fixed + [f"{key}={_toml_value(val)}"])
        except ScenarioError as exc:
            where = "grid" if key in grid_t else "montecarlo"
            if "unknown" in str(exc) or "is a value, not a table" in str(exc) or "index" in str(exc):
                raise SweepError(f"{path}: {where}.{key}: not a scenario key: {exc}") from None
            if where == "grid":
                raise SweepError(f"{path}: grid.{key}: value {val!r}: {exc}") from None
            if any(w in str(exc) for w in _NOT_REAL):
                raise SweepError(f"{path}: montecarlo.{key}: a distribution draws real numbers, and this key takes "
                                 f"none: {exc}; vary it with [grid]") from None
    for key, _ in mc:
        v = _lookup(base.resolved(), key)
        if isinstance(v, (bool, str)):
            what = "true or false" if isinstance(v, bool) else "a string"
            raise rd.err(f"montecarlo.{key}", f"a distribution draws real numbers, and this key is {what} "
                                              f"({v!r} in {scen_path}); vary it with [grid]")
    known = set(sweep.varied)
    numeric = {k for k, v in grid if _kind(v[0]) == "number"} | {k for k, _ in mc}
    thrusters = _thruster_count(sweep)
    for i, p in enumerate(plots):
        for attr in ("x", "y"):
            v = getattr(p, attr)
            if p.kind in ("line", "heatmap") and attr == "x" and v not in known:
                raise rd.err(f"plots[{i}].x", f"must be one of the varied keys ({', '.join(sorted(known))}), got {v!r}")
        if p.kind == "heatmap" and p.y not in known:
            raise rd.err(f"plots[{i}].y", f"must be one of the varied keys ({', '.join(sorted(known))}), got {p.y!r}")
        if p.kind == "heatmap":
            for attr in ("x", "y"):
                if getattr(p, attr) not in numeric:
                    raise rd.err(f"plots[{i}].{attr}", f"a heat map's axes are numeric keys; "
                                                       f"{getattr(p, attr)!r} varies over non-numbers")
        what = {"heatmap": "z", "line": "y"}.get(p.kind, "metric")
        if p.column.startswith("thrust_max."):
            idx = p.column[len("thrust_max."):]
            if thrusters == 0:
                raise rd.err(f"plots[{i}].{what}", f"{p.column!r}: the swept runs' systems have no thrusters")
            if not (idx.isdigit() and (thrusters is None or int(idx) < thrusters)):
                raise rd.err(f"plots[{i}].{what}", f"{p.column!r}: no such thruster; the system has {thrusters} "
                                                   f"(thrust_max.0 .. thrust_max.{thrusters - 1})")
        elif p.column not in METRICS and p.column not in numeric:
            raise rd.err(f"plots[{i}].{what}", f"must be a metric ({', '.join(METRICS)}), thrust_max.<i> or a "
                                               f"numeric varied key, got {p.column!r}")
        if p.by not in ("", "run") and p.by not in known:
            raise rd.err(f"plots[{i}].by", f"must be \"run\", \"\" or a varied key ({', '.join(sorted(known))}), "
                                           f"got {p.by!r}")
    return sweep


def _mathtext_problem(text: str) -> str | None:
    """Why matplotlib cannot lay out ``text`` as a title (its $...$ mathtext), or None."""
    if "$" not in text:
        return None
    from matplotlib import cbook
    if not cbook.is_math_text(text):
        return None
    from matplotlib.font_manager import FontProperties
    from matplotlib.mathtext import MathTextParser
    try:
        MathTextParser("path").parse(text, 72, FontProperties())
    except ValueError as exc:
        return " ".join(str(exc).split())[:300]
    return None


def _thruster_count(sweep: Sweep) -> int | None:
    """The thruster slots (``f_cmd.<i>`` outputs) of our Thrusters FMU in the selected runs' systems of the
    base scenario: 0 without one; None when a user's FMU is in a system (its outputs are known only when
    it runs)."""
    from .fmu_glue.specs import THRUSTER_SLOTS
    n = 0
    for run in sweep.base.runs:
        if run.name not in sweep.selected_runs():
            continue
        for c in sweep.base.system_of(run).components:
            if not c.builtin:
                return None
            if c.fmu == "Thrusters":
                n = THRUSTER_SLOTS
    return n


def describe_sweep(path) -> str:
    """One line for ``subcontact list``: the sweep file's description and its points, from the file alone
    (without loading its base scenario: the full check is :func:`load_sweep`'s, when it runs)."""
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
        sw = data.get("sweep", {})
        grid = data.get("grid", {})
        n = math.prod(len(v) for v in grid.values()) * (int(sw.get("samples", 1)) if data.get("montecarlo") else 1)
        return f"{sw.get('description', '')} ({n} points)"
    except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError, AttributeError, TypeError, ValueError) as exc:
        raise SweepError(f"{path}: {exc}") from None


def sweep_pins(sweep: Sweep) -> list[str]:
    """Overrides that keep each run's M_hat at the base (nominal) vehicle's, when the vehicle varies."""
    if not sweep.pin_controller_model or not any(k.startswith("vehicle") for k in sweep.varied):
        return []
    return [f"runs.{i}.gains.M_hat={_toml_value(list(r.gains.M_hat))}" for i, r in enumerate(sweep.base.runs)]


# ------------------------------------------------------------------------------------------------
# expansion

@dataclass(frozen=True)
class Point:
    index: int                  # 0.. in expansion order
    values: dict                # varied key -> value
    overrides: tuple[str, ...]  # fixed + pins + varied, as --set items


def expand(sweep: Sweep) -> list[Point]:
    """Every point of the sweep: the grid's cartesian product (in file order, last key fastest), each
    combined with the same N Monte Carlo samples (common random numbers across grid points). Samples
    are drawn per key in file order from numpy's default generator seeded with ``seed``."""
    keys = [k for k, _ in sweep.grid]
    combos = list(itertools.product(*[v for _, v in sweep.grid])) if keys else [()]
    rng = np.random.default_rng(sweep.seed)
    mc = {k: d.sample(rng, sweep.samples, sweep.base_values.get(k)) for k, d in sweep.montecarlo}
    n_mc = sweep.samples if sweep.montecarlo else 1
    pins = sweep_pins(sweep)
    points = []
    for combo in combos:
        for j in range(n_mc):
            vals = dict(zip(keys, combo))
            vals.update({k: float(v[j]) for k, v in mc.items()})
            ov = tuple(pins) + tuple(sweep.fixed) + tuple(f"{k}={_toml_value(v)}" for k, v in vals.items())
            points.append(Point(len(points), vals, ov))
    return points


def scenario_hash(scen: Scenario, run: str, stop: float | None = None) -> str:
    """SHA-256 (16 hex digits) of the resolved scenario (without its file name, name, description and
    override list: the same values reached another way are the same run) and the run's name. Every
    run of the scenario is in it, so each (point, run) of a sweep is one row even when a run does not
    depend on the varied key (the PD when a sliding-PD gain varies)."""
    r = scen.resolved()
    for k in ("file", "overrides", "name", "description"):
        r.pop(k, None)
    text = json.dumps({"scenario": r, "run": run, "stop": stop}, sort_keys=True, default=_jsonable)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def sweep_identity(sweep: Sweep, fmu_dir: Path) -> dict:
    """What determines a sweep's rows besides the varied values, as JSON (what sweep.json keeps): the
    resolved base scenario (with the sweep's ``set`` and ``--set`` overrides, without its file name, name and
    description), the selected runs, the varied keys, the controller model, the Monte Carlo distributions
    and seed, the force tolerance, the time-series settings, the SHA-256 of every FMU file the selected
    runs' systems use, and subcontact's version. A resumed sweep must have the same identity; the grid's
    values and the number of samples may change (rows are keyed by their point, so only new points run)."""
    from . import __version__
    from .cosim.system import _digest
    from .results import _no_nan
    from .runner import fmu_path
    r = sweep.base.resolved()
    for k in ("file", "overrides", "name", "description"):
        r.pop(k, None)
    fmus = {}
    for run in sweep.base.runs:
        if run.name in sweep.selected_runs():
            for c in sweep.base.system_of(run).components:
                p = fmu_path(c, fmu_dir)
                try:
                    fmus[c.fmu if c.builtin else str(p)] = _digest(p)
                except OSError:
                    fmus[c.fmu if c.builtin else str(p)] = None     # the run reports the missing file, as a row
    ident = {"scenario": r, "runs": list(sweep.selected_runs()), "varied": sorted(sweep.varied),
             "controller_model": "nominal" if sweep.pin_controller_model else "actual",
             "montecarlo": {k: {f: getattr(d, f) for f in ("kind", *_DIST_KEYS[d.kind])} for k, d in sweep.montecarlo},
             "seed": sweep.seed if sweep.montecarlo else None, "force_tolerance": sweep.force_tolerance,
             "timeseries": sweep.timeseries, "timeseries_interval": sweep.timeseries_interval,
             "fmus": fmus, "subcontact": __version__}
    return json.loads(json.dumps(_no_nan(ident), default=_jsonable, sort_keys=True))


def _identity_difference(before, now: dict) -> str:
    """The first difference between two identities, for a message: 'experiment.stop: 5.0 then, 2.0 now'."""
    if not isinstance(before, dict):
        return "its sweep.json records no identity (written by an older subcontact)"
    names = {"scenario": "", "fmus": "FMU ", "montecarlo": "montecarlo."}

    def first(a, b, path):
        if isinstance(a, dict) and isinstance(b, dict):
            for k in sorted(set(a) | set(b), key=str):
                if k not in a or k not in b or a[k] != b[k]:
                    return first(a.get(k), b.get(k), path + [str(k)])
        if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
            for i, (x, y) in enumerate(zip(a, b)):
                if x != y:
                    return first(x, y, path + [str(i)])
        return path, a, b

    for part in sorted(set(before) | set(now)):
        if before.get(part) != now.get(part):
            path, a, b = first(before.get(part), now.get(part), [])
            where = names.get(part, part + ("." if path else "")) + ".".join(path)
            if part == "fmus":
                return f"FMU {'.'.join(path)}: sha256 {str(a)[:12]}... then, {str(b)[:12]}... now"
            return f"{where}: {json.dumps(a)[:80]} then, {json.dumps(b)[:80]} now"
    return "no difference"


def _jsonable(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, (tuple, set)):
        return list(o)
    return str(o)


# ------------------------------------------------------------------------------------------------
# metrics of one run (definitions: docs/metrics.md)

def metrics(columns, data, transient: float, tol: float = 0.01, summary: dict | None = None) -> dict:
    """The row metrics of one run's samples (``columns`` with ``time`` first). ``summary``: the run's
    :func:`subcontact.runner.summarize` result when the caller has it (the numbers ``subcontact run``
    writes to summary.json; computed here otherwise)."""
    from .runner import summarize
    m = {}
    if data is None or len(data) < 2:
        return m
    col = {c: data[:, i] for i, c in enumerate(columns)}
    t = col["time"]
    after = t >= t[0] + transient
    if "mode" in col and np.any(col["mode"] == 1.0):
        # the approach-and-push supervisor: the transient counts from its switch to push, as in the summary
        after = t >= t[int(np.argmax(col["mode"] == 1.0))] + transient
    m.update(saturation_metrics(col, after))
    if summary is None:
        with np.errstate(over="ignore", invalid="ignore"):   # the samples of a diverging run may be huge
            summary = summarize(list(columns), data, transient)
    s = summary
    if "note" in s:          # a system without the plant and reference roles: no tracking metrics
        return m
    el = col["lambda"] - col["lambda_d"]
    lam_scale = float(np.max(np.abs(col["lambda_d"])))
    with np.errstate(over="ignore", invalid="ignore"):
        m["lambda_rms_error"] = float(np.sqrt(np.mean(el[after] ** 2))) if after.any() else math.nan
    m["lambda_max_error"] = s["max_abs_lambda_error_after_transient"]
    m["lambda_final_error"] = s["final_error"]["lambda"]
    m["lambda_ok"] = bool(lam_scale > 0 and after.any() and m["lambda_max_error"] < tol * lam_scale)
    for n in ("x", "z", "theta"):
        e = col[f"q.{n}"] - col[f"q_d.{n}"]
        with np.errstate(over="ignore", invalid="ignore"):
            m[f"{n}_rms_error"] = float(np.sqrt(np.mean(e[after] ** 2))) if after.any() else math.nan
        m[f"{n}_max_error"] = float(np.max(np.abs(e[after]))) if after.any() else math.nan
        m[f"{n}_final_error"] = s["final_error"][f"q.{n}"]
    for n in ("lambda", "q.z", "q.theta"):
        v = s["settling_time_2pct"].get(n)
        key = f"settling_{n.replace('q.', '')}"
        m[key] = math.nan if v is None else (math.inf if not math.isfinite(v) else v)
    # posture kept: z and theta end within 2 % of their initial error (or 1 mm / 0.01 deg when the
    # initial error is zero) and x stays within 1 mm of the wall's reference after the transient
    ok = True
    for n, floor in (("z", 1e-3), ("theta", math.radians(0.01))):
        e = col[f"q.{n}"] - col[f"q_d.{n}"]
        band = max(0.02 * abs(e[0]), floor)
        ok = ok and abs(e[-1]) <= band
    ok = ok and (m["x_max_error"] <= 1e-3 if after.any() else False)
    m["posture_ok"] = bool(ok)
    return m


def _time_share(t: np.ndarray, flag: np.ndarray) -> float:
    """Share of [t_0, t_end] during which ``flag`` holds, each sample's value held until the next one
    (the master's samples are the FMUs' outputs at t_k, held over the interval that follows)."""
    if len(t) < 2 or not t[-1] > t[0]:
        return math.nan
    dt = np.diff(t)
    return float(np.sum(dt[flag[:-1]]) / (t[-1] - t[0]))


def saturation_metrics(col: dict, after: np.ndarray) -> dict:
    """Saturation of the thrusters (docs/metrics.md) when the system has a Thrusters component (its
    recorded outputs ``<name>.saturated_fraction`` and ``<name>.f_cmd.<i>``): NaN columns otherwise.

    ``saturation_fraction``: share of the run's time with at least one thruster at a limit (the FMU's
    ``saturated_fraction`` > 0), ``saturation_fraction_after_transient`` the same after the transient,
    ``saturated_thrusters_max``: the largest share of the thrusters at a limit at once, and one
    ``thrust_max.<i>`` per thruster: max |f_cmd.i| [N] over the run."""
    sat = [c for c in col if c.endswith(".saturated_fraction")]
    nan = math.nan
    if not sat:
        return {"saturation_fraction": nan, "saturation_fraction_after_transient": nan,
                "saturated_thrusters_max": nan}
    t = col["time"]
    frac = np.max(np.vstack([col[c] for c in sat]), axis=0)      # several Thrusters components: any of them
    flag = frac > 0
    m = {"saturation_fraction": _time_share(t, flag),
         "saturation_fraction_after_transient": _time_share(t[after], flag[after]) if after.sum() > 1 else nan,
         "saturated_thrusters_max": float(np.max(frac))}
    prefix = sat[0][: -len("saturated_fraction")]
    for c in col:
        if c.startswith(prefix + "f_cmd."):
            m[f"thrust_max.{c[len(prefix) + len('f_cmd.'):]}"] = float(np.max(np.abs(col[c])))
    return m


def chattering_metrics(col: dict) -> dict:
    """Chattering of the thrusters (docs/realistic.md) when the system has a Thrusters component (its
    recorded outputs ``<name>.f.<i>``, the delivered thrusts): ``thrust_tv``, the total variation
    sum |f_i(t_k+1) - f_i(t_k)| per second of run (N/s), and ``thrust_reversals_per_s``, the sign reversals
    of each thrust's change per second, both from the recorded samples (so at the recording interval) and
    averaged over the thrusters; {} without thrusters."""
    sat = [c for c in col if c.endswith(".saturated_fraction")]
    if not sat:
        return {}
    prefix = sat[0][: -len("saturated_fraction")]
    names = sorted((c for c in col if c.startswith(prefix + "f.") and c[len(prefix) + 2:].isdigit()),
                   key=lambda c: int(c[len(prefix) + 2:]))
    t = col["time"]
    if not names or len(t) < 3 or not t[-1] > t[0]:
        return {"thrust_tv": math.nan, "thrust_reversals_per_s": math.nan}
    d = np.diff(np.column_stack([col[c] for c in names]), axis=0)
    T = float(t[-1] - t[0])
    return {"thrust_tv": float(np.abs(d).sum(axis=0).mean() / T),
            "thrust_reversals_per_s": float((np.sign(d[1:]) * np.sign(d[:-1]) < 0).sum(axis=0).mean() / T)}


# ------------------------------------------------------------------------------------------------
# one run (the adapter onto the single-run machinery; switch to subcontact.run when it lands)

_FMU_CACHE: dict[str, Path] = {}


def _blobs_key(blobs: dict) -> str:
    """What identifies a set of shipped FMUs: their names and the sha256 of their bytes."""
    parts = sorted(blobs.get("builtin", {}).items()) + sorted(blobs.get("user", {}).items())
    return hashlib.sha256(b"".join(n.encode() + hashlib.sha256(b).digest() for n, b in parts)).hexdigest()


def _materialize(blobs: dict) -> tuple[Path, dict]:
    """Write shipped FMUs once per worker process into a private directory: ``blobs["builtin"]``
    ({file name: bytes}, our FMUs) and ``blobs["user"]`` ({the scenario's path: bytes}, users' FMUs of
    the systems). Returns (our FMUs' directory, {the scenario's path: local copy})."""
    import tempfile
    key = blobs.get("key") or _blobs_key(blobs)   # the client's key: no per-task hashing of megabytes
    got = _FMU_CACHE.get(key)
    if got is None and "builtin" not in blobs:
        raise SweepError("this Dask worker has not received the sweep's FMUs (it joined the cluster after the "
                         "sweep started?): run the sweep again")
    if got is None:
        d = Path(tempfile.mkdtemp(prefix="subcontact-fmus-"))
        for name, b in blobs.get("builtin", {}).items():
            (d / Path(name).name).write_bytes(b)
        remap = {}
        if blobs.get("user"):
            (d / "user").mkdir()
        for i, (orig, b) in enumerate(sorted(blobs.get("user", {}).items())):
            local = d / "user" / f"{i}_{Path(orig).name}"
            local.write_bytes(b)
            remap[orig] = str(local)
        import atexit
        import shutil
        atexit.register(shutil.rmtree, d, True)
        got = _FMU_CACHE[key] = (d, remap)
    return got


def _holds_fmus(key: str) -> bool:
    """On a Dask worker: has it written the FMUs of ``key`` (an earlier sweep's) and do they still exist?"""
    got = _FMU_CACHE.get(key)
    return got is not None and got[0].is_dir()


def _builtin_fmus(tasks) -> set[str]:
    """Our FMUs (model names) that the tasks' systems use."""
    out = set()
    for t in tasks:
        scen = t["scenario"]
        run = next(r for r in scen.runs if r.name == t["run"])
        out.update(c.fmu for c in scen.system_of(run).components if c.builtin)
    return out


def _user_fmus(tasks) -> list[str]:
    """The users' FMU files of every task's system (absolute paths, as the scenarios hold them)."""
    out = set()
    for t in tasks:
        scen = t["scenario"]
        run = next(r for r in scen.runs if r.name == t["run"])
        out.update(c.fmu for c in scen.system_of(run).components if not c.builtin)
    return sorted(out)


_POOL = None


def worker_pool():
    """This process's FMU instance pool (cosim.master.InstancePool): a worker instantiates each FMU
    once and fmi2Reset's it for every later run."""
    global _POOL
    if _POOL is None:
        import atexit

        from .cosim.master import InstancePool
        _POOL = InstancePool()
        atexit.register(_POOL.close)
    return _POOL


def _one_line(msg: str, limit: int = 1000) -> str:
    """A row's message: one line of at most ``limit`` characters, its head (who failed, where) and its
    tail kept (an FMU's log may hold a traceback, whose last line names the exception)."""
    line = " | ".join(ln.strip() for ln in msg.splitlines() if ln.strip())
    if len(line) <= limit:
        return line
    head = limit * 2 // 5
    return line[:head] + " ... " + line[len(line) - (limit - head - 5):]


def _simulate(scen: Scenario, run_name: str, fmu_dir: Path, reuse: bool = True, fmu_remap=None):
    """(RunOutcome or None, status, diverged_at, message) of one run, co-simulated by
    :func:`subcontact.runner.simulate_run`: the path of ``subcontact run`` and :func:`subcontact.run`
    (any ``[system]``, multi-rate components), with this worker's instance pool when ``reuse``.
    Status: ``completed``, ``unstable`` (finite but flagged by the runner's assessment: the step breaks
    the force-loop bound or the force blows up; the reason is the message), ``diverged`` (the samples
    before it are kept) or ``failed`` (no samples)."""
    from .cosim.master import MasterError
    from .runner import simulate_run
    run = next(r for r in scen.runs if r.name == run_name)
    try:
        out = simulate_run(scen, run, fmu_dir, warn=lambda msg: None, pool=worker_pool() if reuse else None,
                           keep_diverged=True, fmu_remap=fmu_remap)
    except MasterError as exc:
        # one line: an FMU's log may hold a traceback, whose last line names the exception
        return None, "failed", math.nan, _one_line(str(exc))
    st = out.status
    if st.startswith("diverged"):
        msg = _one_line(st.split(": ", 1)[1]) if ": " in st else st
        if ("diverg" in msg or "non-finite" in msg) and len(out.result.data) > 1:
            return out, "diverged", out.diverged_at, msg
        return None, "failed", math.nan, msg
    if st.startswith("unstable"):
        return out, "unstable", math.nan, st.split(": ", 1)[-1][:500]
    return out, "completed", math.nan, "; ".join(out.summary.get("notes", ()))[:500]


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
    """One row: simulate ``task["scenario"]``'s run ``task["run"]`` and compute its metrics. Never
    raises for a failure of the run itself: that is the row's status."""
    t_start = time.perf_counter()
    remap = None
    if task.get("extracted"):          # the parent's extraction of FMUs this worker was not given at its start
        from .cosim import master
        for k, v in task["extracted"].items():
            master._EXTRACTED.setdefault(k, v)
    if fmu_blobs is not None:
        fmu_dir, remap = _materialize(fmu_blobs)
    scen: Scenario = task["scenario"]
    row = {"point": task["point"], "run": task["run"], "hash": task["hash"]}
    row.update(task["values"])
    try:
        out, status, t_div, msg = _simulate(scen, task["run"], Path(fmu_dir), reuse=task.get("reuse", True),
                                            **({"fmu_remap": remap} if remap else {}))
    except Exception as exc:  # noqa: BLE001 - a row, never the end of the sweep
        out, status, t_div, msg = None, "failed", math.nan, f"{type(exc).__name__}: {exc}"[:500]
    row.update({"status": status, "diverged_at": t_div, "message": msg})
    transient = min(scen.transient, 0.5 * (scen.stop - scen.start))
    if out is not None:
        row.update(metrics(out.result.columns, out.result.data, transient, task.get("force_tolerance", 0.01),
                           summary=out.summary))
    run = next(r for r in scen.runs if r.name == task["run"])
    row["step"] = scen.step
    row["h_bound"], row["force_loop_rho"] = _bounds(scen, run)
    row["steps"] = out.result.steps if out is not None else 0
    row["sim_time_s"] = out.result.wall_time if out is not None else 0.0
    if task.get("timeseries_dir") and out is not None and len(out.result.data):
        _write_timeseries(Path(task["timeseries_dir"]) / f"{task['hash']}.parquet", out.result, scen,
                          task.get("timeseries_interval"))
    row["task_time_s"] = time.perf_counter() - t_start
    return row


def _bounds(scen: Scenario, run) -> tuple[float, float]:
    """(h_bound, force_loop_rho): the paper loop's sampled force-loop bound h_max of a sliding-PD run,
    or, for a system with the controller at its own step, thrusters or sensors, NaN and the spectral
    radius of the generalised sampled force loop (< 1: stable; docs/force_loop_bound.md)."""
    from .scenario import realistic_force_loop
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


# ------------------------------------------------------------------------------------------------
# executors

def _local_init(extracted=None, warm=()):
    import signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)   # Ctrl-C is the parent's to handle
    if extracted:                                  # the parent's extraction of the FMUs (spawned workers)
        from .cosim import master
        for k, v in extracted.items():
            master._EXTRACTED.setdefault(k, v)
    for scen, run_name, fmu_dir in warm:
        warm_up(scen, run_name, fmu_dir)


def warm_up(scen: Scenario, run_name: str, fmu_dir) -> bool:
    """Load, instantiate and initialise the FMUs of one run's system into this process's instance pool
    and take the fewest whole steps its components allow, so that the first run of a worker is a reset
    like every later one (a worker does this in its initializer, before its first task). Best effort:
    False if anything fails (the run itself then reports it, as a row). The rows are the same either way
    (fmi2Reset gives what a fresh instance gives: tests/test_sweep.py)."""
    from .runner import prepare_run
    try:
        run = next(r for r in scen.runs if r.name == run_name)
        rs, m = prepare_run(scen, run, Path(fmu_dir), warn=lambda msg: None, pool=worker_pool())
        k = math.lcm(*[i.step_multiple for i in rs.instances])
        m.run(scen.start, scen.start + k * scen.step, scen.step)
    except Exception:  # noqa: BLE001 - best effort, see above
        return False
    return True


_SHARED_EXTRACTION: dict[str, str] = {}
_SHARED_MEMBERS: dict[tuple, str] = {}     # (name in the archive, CRC-32, size) -> a file already unzipped
#: the members that may be shared between FMUs' directories: our FMUs' private package and the pythonfmu they
#: bundle (never written; a hard-linked file edited in place would change in every FMU holding it). Not the
#: FMU's binary: byte-identical copies of one library at two paths are one inode, which the dynamic loader
#: returns as the first copy's handle (with the first copy's location), nor anything of a user's FMU.
_SHAREABLE = ("resources/_subcontact_", "resources/pythonfmu/")


def _extract_deduplicated(path) -> str:
    """Unzip one FMU into a new directory (removed at exit). A member of our FMUs' private package (or of
    the pythonfmu they bundle, ``_SHAREABLE``) that an FMU unzipped before in this process holds too (same
    path in the archive, CRC-32 and size: ~3 MB of compiled modules each) is hard-linked to that copy
    instead of decompressed again; anything else, or where linking fails, is unzipped by fmpy (which
    checks every member's name)."""
    import atexit
    import shutil
    import tempfile
    import zipfile

    from fmpy import extract
    ud = tempfile.mkdtemp(prefix="subcontact-fmu-")
    atexit.register(shutil.rmtree, ud, True)
    with zipfile.ZipFile(path) as z:
        infos = [i for i in z.infolist() if not i.is_dir()]

    def plain(name):
        parts = name.split("/")
        return (name.startswith(_SHAREABLE) and all(x and x not in (".", "..") for x in parts)
                and "\\" not in name and ":" not in name)

    links = {i.filename: _SHARED_MEMBERS[k] for i in infos
             if plain(i.filename) and (k := (i.filename, i.CRC, i.file_size)) in _SHARED_MEMBERS}
    extract(str(path), unzipdir=ud, include=lambda n: n not in links)
    failed = []
    for name, src in links.items():
        dest = os.path.join(ud, *name.split("/"))
        try:
            os.makedirs(os.path.dirname(dest), exist_ok=True)
            os.link(src, dest)
        except OSError:
            failed.append(name)
    if failed:                                     # e.g. another file system: unzip those too
        with zipfile.ZipFile(path) as z:
            for name in failed:
                z.extract(name, ud)
    for i in infos:
        if plain(i.filename) and i.filename not in links:
            _SHARED_MEMBERS.setdefault((i.filename, i.CRC, i.file_size), os.path.join(ud, *i.filename.split("/")))
    return ud


def _pre_extract(tasks, fmu_dir: Path) -> dict:
    """Unzip every FMU the tasks' systems use once, in this process, without loading any (and without
    touching this process's own extraction cache, cosim.master._EXTRACTED): the local workers share
    these directories (read only) instead of each decompressing its own copy (0.1-0.3 s per worker),
    and members the FMUs have in common are unzipped once (:func:`_extract_deduplicated`).
    Returns {FMU sha256: directory}, what the workers put into their extraction cache."""
    from .cosim.system import InvalidSystem, model_info
    from .runner import fmu_path
    paths = set()
    for t in tasks:
        scen = t["scenario"]
        run = next(r for r in scen.runs if r.name == t["run"])
        paths.update(fmu_path(c, fmu_dir) for c in scen.system_of(run).components)
    out = {}
    for p in sorted(paths):
        try:
            info = model_info(p)
        except (InvalidSystem, OSError):
            continue                               # the run's own check reports it, as a row
        if info.sha256 not in _SHARED_EXTRACTION:
            try:
                ud = _extract_deduplicated(p)
            except Exception:  # noqa: BLE001 - zipfile and OS errors: the workers extract (and report) it
                continue
            _SHARED_EXTRACTION[info.sha256] = ud
        out[info.sha256] = _SHARED_EXTRACTION[info.sha256]
    return out


class _LocalWorkers:
    """The worker processes of a local sweep (2 or more), started once the sweep's points are resolved:
    the FMUs of the base scenario's selected runs are extracted here, the workers are forked and each warms
    up (:func:`warm_up`) before its first run."""

    def __init__(self, workers: int, fmu_dir: Path, warm_tasks=()):
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        from .cosim import master
        # fork starts a worker in milliseconds (spawn: ~1 s of imports each); it is safe while this process
        # has loaded no FMU (an FMU's embedded state must not be duplicated), else spawn
        ctx = mp.get_context("fork" if sys.platform == "linux" and not master._EXTRACTED else "spawn")
        self.extracted = _pre_extract(warm_tasks, fmu_dir)
        warm = [(t["scenario"], t["run"], str(fmu_dir)) for t in warm_tasks]
        self.workers = workers
        self.ex = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_local_init,
                                      initargs=(self.extracted, warm))
        self.ex.submit(int).add_done_callback(lambda f: None)    # start the processes now

    def close(self):
        if self.ex is not None:
            ex, self.ex = self.ex, None
            ex.shutdown(wait=True, cancel_futures=True)


def _run_local(tasks, fmu_dir: Path, workers: int, started: _LocalWorkers | None = None):
    """Yield rows as they finish, from a pool of ``workers`` processes (no FMU state is inherited;
    ``started``: the pool, already started by run_sweep); the FMUs are extracted once here and shared
    by the workers (each loads and instantiates its own)."""
    if workers == 1 and started is None:
        # in this process: a pool for this sweep only, freed at its end (a caller's process keeps no FMU
        # instance alive after the sweep; worker processes keep theirs until they exit)
        global _POOL
        from .cosim import master
        from .cosim.master import InstancePool
        for k, v in _pre_extract(tasks, fmu_dir).items():     # common members unzipped once
            master._EXTRACTED.setdefault(k, v)
        saved, _POOL = _POOL, InstancePool()
        try:
            for t in tasks:
                yield run_task(t, fmu_dir=fmu_dir)
        finally:
            pool, _POOL = _POOL, saved
            pool.close()
        return
    from concurrent.futures import FIRST_COMPLETED, wait

    pool = started if started is not None else _LocalWorkers(min(workers, len(tasks)), fmu_dir)
    workers = pool.workers
    extracted = _pre_extract(tasks, fmu_dir)
    extra = {k: v for k, v in extracted.items() if pool.extracted.get(k) != v}
    if extra:                 # FMUs the workers were not given at their start: with every task
        tasks = [dict(t, extracted=extra) for t in tasks]
    ex = pool.ex
    pending = set()
    it = iter(tasks)
    try:
        for t in itertools.islice(it, 2 * workers):
            pending.add(ex.submit(run_task, t, fmu_dir))
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for f in done:
                yield f.result()
                nxt = next(it, None)
                if nxt is not None:
                    pending.add(ex.submit(run_task, nxt, fmu_dir))
    except BaseException:
        for f in pending:
            f.cancel()
        raise
    finally:
        pool.close()


#: seconds for each of: the TCP connection to a Dask scheduler, its handshake, the client's registration
DASK_TIMEOUT_S = 10.0
DASK_DEFAULT_PORT = 8786
_HANDSHAKE_MAX = 1 << 20      # bytes: a scheduler's handshake is a few hundred


def check_dask_address(address: str) -> tuple[str, int] | None:
    """Check the form of ``--dask``: ``local:N``, ``tcp://HOST[:PORT]`` or ``HOST[:PORT]`` (port 8786 by
    default). Returns (host, port) of a scheduler address, None for ``local:N``; SweepError otherwise."""
    shown = repr(address) if not address.strip() else address
    if not isinstance(address, str) or not address.strip():
        raise SweepError(f"--dask {shown}: give a scheduler address (tcp://HOST:PORT) or local:N")
    if address.startswith("local:"):
        n = address.split(":", 1)[1]
        if not n.isdigit() or int(n) < 1:
            raise SweepError(f"--dask {address}: expected local:N with N >= 1 worker processes")
        return None
    rest = address
    if "://" in address:
        scheme, rest = address.split("://", 1)
        if scheme != "tcp":
            hint = " (tls:// needs certificates, which --dask does not take)" if scheme == "tls" else ""
            raise SweepError(f"--dask {address}: the {scheme}:// protocol is not supported{hint}; give "
                             f"tcp://HOST:PORT or local:N")
    if rest.startswith("["):                         # [IPv6]:port
        host, _, port = rest[1:].partition("]")
        port = port[1:] if port.startswith(":") else (None if not port else "bad")
    else:
        host, sep, port = rest.rpartition(":")
        if not sep:
            host, port = rest, None
    if not host or "/" in host or any(c.isspace() for c in host):
        raise SweepError(f"--dask {address}: expected tcp://HOST:PORT, local:N or HOST:PORT")
    if port is None:
        return host, DASK_DEFAULT_PORT
    if not port.isdigit() or not 0 < int(port) < 65536:
        raise SweepError(f"--dask {address}: port {port!r} is not a number in 1..65535")
    return host, int(port)


def _probe_scheduler(address: str, host: str, port: int) -> None:
    """Connect to ``host:port`` and read the handshake that a Dask scheduler sends on every new
    connection (distributed's TCP framing: an 8-byte length, then the frames), each within
    DASK_TIMEOUT_S: a port that accepts and never answers, or answers something else (an HTTP server,
    garbage), is a SweepError here instead of a hang or distributed's traceback."""
    import socket
    import struct

    def fail(why):
        return SweepError(f"--dask {address}: {why}")
    try:
        from distributed.protocol import loads
        from distributed.protocol.utils import unpack_frames
    except ImportError:
        raise SweepError("--dask needs the optional extra: pip install 'subcontact[dask]'") from None

    deadline = time.monotonic() + DASK_TIMEOUT_S
    try:
        sock = socket.create_connection((host, port), timeout=DASK_TIMEOUT_S)
    except socket.timeout:
        raise fail(f"cannot connect to the Dask scheduler: no connection within {DASK_TIMEOUT_S:g} s") from None
    except OSError as exc:
        raise fail(f"cannot connect to the Dask scheduler: {exc.strerror or exc}") from None
    try:
        def read(n):
            buf = b""
            while len(buf) < n:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise socket.timeout
                sock.settimeout(left)
                chunk = sock.recv(n - len(buf))
                if not chunk:
                    raise fail("not a Dask scheduler: it closed the connection without a handshake"
                               + (f" (after {buf[:40]!r})" if buf else ""))
                buf += chunk
            return buf
        try:
            head = read(8)
            (n,) = struct.unpack("Q", head)
            if not 16 <= n <= _HANDSHAKE_MAX:
                raise fail(f"not a Dask scheduler: it answered {head!r}, not a Dask handshake")
            body = read(n)
        except socket.timeout:
            raise fail(f"not a Dask scheduler: it accepted the connection but sent no handshake within "
                       f"{DASK_TIMEOUT_S:g} s") from None
        except OSError as exc:
            raise fail(f"cannot read from it: {exc.strerror or exc}") from None
        try:
            frames, missing = unpack_frames(body, partial=True)
            msg = loads(frames) if not missing else None
        except Exception:  # noqa: BLE001 - the protocol raises many types for bytes that are not its own
            msg = None
        if not (isinstance(msg, dict) and "pickle-protocol" in msg):
            raise fail(f"not a Dask scheduler: its reply {head + body[:24]!r}... is not a Dask handshake")
    finally:
        sock.close()


def _connect_dask(address: str, client_class):
    """A distributed Client of the scheduler at ``address`` (checked and probed first), or SweepError."""
    host, port = check_dask_address(address)
    _probe_scheduler(address, host, port)
    url = f"tcp://[{host}]:{port}" if ":" in host else f"tcp://{host}:{port}"
    try:
        return client_class(url, timeout=f"{DASK_TIMEOUT_S}s")
    except Exception as exc:  # noqa: BLE001 - distributed raises OSError, TimeoutError, AssertionError, ...
        why = " ".join(str(exc).split())[:300] or type(exc).__name__
        raise SweepError(f"--dask {address}: cannot connect to the Dask scheduler: {why}") from None


def _run_dask(tasks, fmu_dir: Path, address: str):
    """Yield rows from a Dask cluster: ``local:N`` starts a LocalCluster of N worker processes (one
    thread each), anything else is a scheduler address. The FMUs are scattered to every worker as bytes."""
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise SweepError("--dask needs the optional extra: pip install 'subcontact[dask]'") from None
    cluster = None
    if address.startswith("local:"):
        n = address.split(":", 1)[1]
        if not n.isdigit() or int(n) < 1:
            raise SweepError(f"--dask {address}: expected local:N with N >= 1 worker processes")
        cluster = LocalCluster(n_workers=int(n), threads_per_worker=1, processes=True, dashboard_address=None)
        client = Client(cluster)
    else:
        client = _connect_dask(address, Client)
    try:
        # our FMUs and the users' FMUs of the systems go to every worker as bytes (a remote worker has
        # neither the client's build directory nor its files)
        # only the FMUs the swept systems use; hashed once here (a worker used to hash all the bytes again
        # for every task: ~0.1 s per task for seven 6 MB FMUs, as long as a 0.5 s run at the compiled
        # loop's speed); not sent at all when every worker already holds them from an earlier sweep
        # (broadcasting 42 MB took 0.7 s per sweep on a LocalCluster of 2)
        try:
            blobs = {"builtin": {p.name: p.read_bytes() for p in sorted(Path(fmu_dir).glob("*.fmu"))
                                 if p.stem in _builtin_fmus(tasks)},
                     "user": {f: Path(f).read_bytes() for f in _user_fmus(tasks)}}
        except OSError as exc:
            raise SweepError(f"cannot read an FMU to send to the Dask workers: {exc}") from None
        blobs["key"] = _blobs_key(blobs)
        held = client.run(_holds_fmus, blobs["key"])
        if held and all(held.values()):
            blobs = {"key": blobs["key"]}
        [fut_blobs] = client.scatter([blobs], broadcast=True)
        futures = [client.submit(run_task, t, None, fut_blobs, pure=False) for t in tasks]
        try:
            for f in as_completed(futures):
                yield f.result()
        except BaseException:
            client.cancel(futures)
            raise
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


# ------------------------------------------------------------------------------------------------
# the table

def _column_kinds(sweep: Sweep) -> dict:
    """{column: its TOML kind} for the varied keys of a sweep (what a journal line's values must be)."""
    kinds = {k: _kind(v[0]) for k, v in sweep.grid}
    kinds.update({k: "number" for k, _ in sweep.montecarlo})
    return kinds


_TEXT_COLUMNS = ("run", "hash", "status", "message")


def _row_problem(row, kinds: dict) -> str | None:
    """Why a journal line's value is not a row of this sweep (None: it is one)."""
    if not isinstance(row, dict):
        return f"a JSON {type(row).__name__}, not an object"
    h = row.get("hash")
    if not (isinstance(h, str) and len(h) == 16 and all(c in "0123456789abcdef" for c in h)):
        return f"hash {h!r} is not 16 hex digits"
    if not (isinstance(row.get("point"), int) and not isinstance(row["point"], bool) and row["point"] >= 0):
        return f"point {row.get('point')!r} is not an integer >= 0"
    for c in _TEXT_COLUMNS:
        if not isinstance(row.get(c), str):
            return f"{c} {row.get(c)!r} is not a string"
    for c, v in row.items():
        kind = kinds.get(c)
        if kind is None and c not in _TEXT_COLUMNS and c != "point":
            kind = "metric"           # a metric, or thrust_max.<i>
        if kind in ("metric", "number"):
            if v is not None and not isinstance(v, (int, float)):
                return f"{c} {v!r} is not a number"
        elif kind is not None and c in kinds and _kind(v) != kind:
            return f"{c} {v!r} is not a {kind}"
    return None


def _read_table(out: Path, kinds: dict | None = None, warn=None):
    """The rows of a previous invocation: the table, plus the journal's rows recorded after its last
    checkpoint (a sweep killed without a chance to write its table); None if there are none. A journal
    line that is not a row (cut short by a kill, or damaged: ``kinds`` are the varied keys' types) is
    skipped, with a ``warn`` naming it: that point simply runs again."""
    import pandas as pd
    p = out / f"{TABLE}.parquet"
    df = None
    if p.is_file():
        try:
            df = pd.read_parquet(p)
        except Exception as exc:  # noqa: BLE001 - pyarrow raises several types for a damaged file
            raise SweepError(f"{p}: cannot read the existing table to resume ({exc}); move it away to start over") from None
    extra = []
    j = out / _JOURNAL
    if j.is_file():
        have = set(df["hash"]) if df is not None and "hash" in df else set()
        bad = []
        lines = j.read_text(errors="replace").splitlines()
        for i, line in enumerate(lines, 1):
            if not line.strip():
                continue
            try:
                row = json.loads(line)
            except (ValueError, RecursionError):
                row, problem = None, "not JSON"
            else:
                problem = _row_problem(row, kinds or {})
            if problem is not None:
                if not (i == len(lines) and problem == "not JSON"):   # the last line cut short by a kill: silent
                    bad.append(f"line {i}: {problem}")
                continue
            if row["hash"] not in have:
                have.add(row["hash"])
                extra.append(row)
        if bad and warn is not None:
            more = f" (and {len(bad) - 3} more)" if len(bad) > 3 else ""
            warn(f"{j}: skipped {len(bad)} damaged line(s), those points run again: {'; '.join(bad[:3])}{more}")
    if extra:
        df = pd.concat([df, pd.DataFrame(extra)], ignore_index=True) if df is not None else pd.DataFrame(extra)
    return df


class _Journal:
    """Append-only record of each row as it arrives (one JSON line, flushed to the OS: ~0.1 ms, so a
    killed sweep loses no finished run), emptied at every checkpoint of the table."""

    def __init__(self, out: Path):
        self.path = out / _JOURNAL
        self.fh = open(self.path, "a", encoding="utf-8")

    def add(self, row: dict):
        self.fh.write(json.dumps(row, default=_jsonable) + "\n")
        self.fh.flush()

    def checkpointed(self):
        self.fh.truncate(0)
        self.fh.seek(0)

    def close(self, remove: bool):
        self.fh.close()
        if remove:
            self.path.unlink(missing_ok=True)


def _write_table(out: Path, rows: list[dict], varied: list[str]):
    """table.parquet and table.csv, each written to a temporary file and renamed into place."""
    import pandas as pd
    df = pd.DataFrame(rows)
    if len(df):
        first = ["point", "run", *[k for k in varied if k in df.columns], "status", "diverged_at", "message"]
        df = df[first + [c for c in df.columns if c not in first]].sort_values(["point", "run"], kind="stable")
    for suffix, write in (("parquet", lambda f: df.to_parquet(f, index=False)),
                          ("csv", lambda f: df.to_csv(f, index=False))):
        p = out / f"{TABLE}.{suffix}"
        tmp = out / f".{TABLE}.{suffix}.{os.getpid()}.tmp"
        try:
            write(tmp)
            os.replace(tmp, p)
        finally:
            tmp.unlink(missing_ok=True)
    return df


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
              checkpoint_s: float = 5.0, reuse: bool = True, warn=None) -> dict:
    """Run every point of the sweep not already in ``out``'s table; returns a report dict
    (points, rows, executed, skipped, by status, wall time, files).

    Each row is appended to a journal (rows.jsonl) as it arrives; the table is rewritten atomically
    every ``checkpoint_s`` seconds (longer for a table that takes more than 5 % of that to write), and
    at the end (then the journal goes),
    so an interrupted or killed sweep resumes with every row it finished. ``reuse``: each worker keeps its FMU instances and
    fmi2Reset's them between runs (default); False instantiates them for every run.

    ``out`` is locked for the whole invocation (the lock of ``subcontact run``, results.ResultsTarget: a
    second sweep or run into it is refused, naming the first one's pid), and a resumed sweep must have
    the identity of the one that wrote the table (:func:`sweep_identity`; SweepError naming the
    difference otherwise). ``warn``: called with each warning (a damaged journal line; default: printed
    to stderr)."""
    from .results import ResultsDirError, ResultsTarget
    out = Path(out)
    if dask is not None:
        hp = check_dask_address(dask)
        if hp is not None:            # a scheduler's address: is it one? (before anything is written)
            _probe_scheduler(dask, *hp)
    if out.exists() and not out.is_dir():
        raise SweepError(f"--out {out}: exists and is not a directory")
    try:
        with ResultsTarget(out).locked(marker=False):
            return _run_sweep_locked(sweep, out, workers=workers, dask=dask, fmu_dir=fmu_dir, progress=progress,
                                     plots=plots, checkpoint_s=checkpoint_s, reuse=reuse,
                                     warn=warn or _warn_stderr)
    except ResultsDirError as exc:
        raise SweepError(str(exc)) from None


def _warn_stderr(msg: str) -> None:
    print(f"subcontact: warning: {msg}", file=sys.stderr)


def _run_sweep_locked(sweep: Sweep, out: Path, workers: int | None = None, dask: str | None = None,
                      fmu_dir: Path | None = None, progress: bool = True, plots: bool = True,
                      checkpoint_s: float = 5.0, reuse: bool = True, warn=_warn_stderr) -> dict:
    """run_sweep's work, with ``out`` locked."""
    t_enter = time.perf_counter()
    import pandas as pd
    from tqdm import tqdm

    from .runner import ensure_fmus, write_json_atomic
    state_p = out / _STATE
    prev = None
    if out.is_dir() and any(n.name != ".subcontact-lock" for n in out.iterdir()):   # (the lock, when it is inside)
        try:
            prev = json.loads(state_p.read_text())
        except (OSError, ValueError):
            prev = None
        if not isinstance(prev, dict) or prev.get("kind") != "subcontact sweep":
            raise SweepError(f"--out {out}: exists and is not a sweep's output directory (no {_STATE}); "
                             "choose another directory")
        if prev.get("name") != sweep.name:
            raise SweepError(f"--out {out}: holds sweep {prev.get('name')!r}, not {sweep.name!r}; choose another directory")
    fmu_dir = ensure_fmus(fmu_dir)
    identity = sweep_identity(sweep, fmu_dir)
    old = _read_table(out, kinds=_column_kinds(sweep), warn=warn)
    if old is not None and len(old):
        before = prev.get("identity") if isinstance(prev, dict) else None
        if before != identity:
            raise SweepError(f"--out {out}: holds {len(old)} rows of sweep {sweep.name!r} with other settings "
                             f"({_identity_difference(before, identity)}); resuming would mix them in one table: "
                             f"give the same settings, or another --out")
    out.mkdir(parents=True, exist_ok=True)
    points = expand(sweep)
    rows = old.to_dict("records") if old is not None else []
    done = set(old["hash"]) if old is not None and "hash" in old else set()
    ts_dir = None
    if sweep.timeseries:
        ts_dir = out / "timeseries"
        ts_dir.mkdir(exist_ok=True)
    total = len(points) * len(sweep.selected_runs())
    workers = workers or default_workers()
    early = None
    try:
        tasks, n_invalid, seen, valid = [], 0, set(done), []
        for pt in points:
            try:
                scen = load_scenario(sweep.scenario, overrides=pt.overrides)
            except ScenarioError as exc:
                # a sampled value the scenario refuses (e.g. a negative mass from a normal distribution): a row
                for run in sweep.selected_runs():
                    h = hashlib.sha256(json.dumps([list(pt.overrides), run]).encode()).hexdigest()[:16]
                    if h in seen:
                        continue
                    seen.add(h)
                    rows.append({"point": pt.index, "run": run, "hash": h, **pt.values, "status": "failed",
                                 "diverged_at": math.nan, "message": f"invalid scenario: {exc}"})
                    n_invalid += 1
                continue
            valid.append(scen)
            for run in sweep.selected_runs():
                h = scenario_hash(scen, run)
                if h in seen:
                    continue
                seen.add(h)
                tasks.append({"point": pt.index, "run": run, "hash": h, "values": pt.values, "scenario": scen,
                              "force_tolerance": sweep.force_tolerance, "reuse": reuse,
                              "timeseries_dir": str(ts_dir) if ts_dir else None})
        if not dask and old is None and min(workers, len(tasks)) > 1:
            # a fresh sweep: its workers start now and each loads the FMUs into its instance pool (not with
            # reuse=False, which instantiates for every run) while this process writes the sweep's state.
            # After the points' resolution, not during it: on 2 cores the three processes contended and one
            # worker started 15-20 ms behind the other (T2 of 16 runs of 0.5 s: 0.562 -> 0.550 s with the
            # deferred first checkpoint below, medians of 15 interleaved, benchmarks/README.md)
            early = _LocalWorkers(min(workers, len(tasks)), fmu_dir,
                                  [{"scenario": sweep.base, "run": r} for r in sweep.selected_runs()] if reuse else [])
        if ts_dir is not None:
            interval = shared_interval(sweep, valid or [sweep.base])
            prev_dt = prev.get("timeseries_interval") if isinstance(prev, dict) else None
            if prev_dt is not None and prev_dt != interval:
                interval = prev_dt          # resumed: keep the grid of the series already written
            for t in tasks:
                t["timeseries_interval"] = interval
        executor = f"dask {dask}" if dask else f"local processes x {workers}"
        state = {"kind": "subcontact sweep", "name": sweep.name, "description": sweep.description,
                 "sweep_file": str(sweep.path), "scenario_file": str(sweep.scenario), "fixed": list(sweep.fixed),
                 "varied": list(sweep.varied), "points": len(points), "rows_expected": total, "seed": sweep.seed,
                 "executor": executor, "base_values": sweep.base_values, "identity": identity,
                 "transient": min(sweep.base.transient, 0.5 * (sweep.base.stop - sweep.base.start))}
        if ts_dir is not None:
            state["timeseries_interval"] = interval
        write_json_atomic(state_p, state)
    except BaseException:
        if early is not None:
            early.close()
        raise
    t0 = time.perf_counter()
    executed = 0
    bar = tqdm(total=total, initial=total - len(tasks), desc=f"sweep {sweep.name}",
               unit="run", disable=not progress, file=sys.stderr, dynamic_ncols=True, mininterval=0.5)
    journal = _Journal(out)
    if old is not None and (out / _JOURNAL).stat().st_size:   # fold the previous journal into the table
        _write_table(out, rows, list(sweep.varied))
        journal.checkpointed()
    # the first checkpoint after checkpoint_s, like every later one: until then the journal holds every
    # finished row (a resumed sweep reads it), and a table write (13-16 ms of pandas and pyarrow) would take
    # a core from a worker just as the runs begin
    last, every = time.perf_counter(), checkpoint_s
    try:
        it = ((_run_dask(tasks, fmu_dir, dask) if dask else _run_local(tasks, fmu_dir, workers, early))
              if tasks else iter(()))
        for row in it:
            rows.append(row)
            journal.add(row)
            executed += 1
            bar.update(1)
            now = time.perf_counter()
            if now - last > every:
                _write_table(out, rows, list(sweep.varied))
                journal.checkpointed()
                last = time.perf_counter()
                # a large table takes long to write: at most 5 % of the time goes to checkpoints (the
                # journal keeps every row meanwhile)
                every = max(checkpoint_s, 20.0 * (last - now))
    finally:
        if early is not None:
            early.close()
        bar.close()
        df = _write_table(out, rows, list(sweep.varied))
        journal.close(remove=True)
    wall = time.perf_counter() - t0
    counts = df["status"].value_counts().to_dict() if len(df) else {}
    report = {"points": len(points), "rows": len(df), "executed": executed, "skipped": total - executed - n_invalid,
              "invalid": n_invalid, "status": {k: int(v) for k, v in counts.items()}, "wall_time_s": wall,
              "prepare_time_s": t0 - t_enter,
              "executor": executor, "table": str(out / f"{TABLE}.parquet")}
    state["last_invocation"] = report
    write_json_atomic(state_p, state)
    if plots and sweep.plots and len(df):
        from .sweep_plots import draw_plots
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
