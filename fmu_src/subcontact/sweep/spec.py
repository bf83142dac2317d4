"""What a sweep is: the sweep's dataclasses (its distributions, plots, points), the expansion of a
sweep into points, and what identifies a row and a sweep (hashes of the resolved scenario)."""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..reader import InputError, toml_value
from ..scenario import Scenario

__all__ = ["SweepError", "Dist", "Plot", "Sweep", "Point", "DISTRIBUTIONS", "METRICS", "TABLE", "STATE", "JOURNAL",
           "MAX_ROWS", "MAX_SERIES_SAMPLES", "DIST_KEYS", "lookup", "base_value", "sweep_pins", "expand",
           "scenario_hash", "sweep_identity", "identity_difference", "jsonable"]

DISTRIBUTIONS = ("uniform", "normal", "loguniform", "relative")
#: columns of a row besides the varied keys (definitions: docs/metrics.md)
METRICS = ("lambda_rms_error", "lambda_max_error", "lambda_final_error", "lambda_ok",
           "x_rms_error", "x_max_error", "x_final_error", "z_rms_error", "z_max_error", "z_final_error",
           "theta_rms_error", "theta_max_error", "theta_final_error",
           "settling_lambda", "settling_z", "settling_theta", "posture_ok",
           "saturation_fraction", "saturation_fraction_after_transient", "saturated_thrusters_max",
           "diverged_at", "step", "h_bound", "force_loop_rho", "steps", "sim_time_s", "task_time_s")
TABLE = "table"          # <out>/table.parquet, <out>/table.csv
STATE = "sweep.json"
JOURNAL = "rows.jsonl"  # the rows since the last checkpoint of the table, one JSON line each


class SweepError(InputError):
    """Invalid sweep file or options: one line per problem, each naming the file, key and problem."""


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
        if base is None:
            raise SweepError(f"dist = \"relative\" needs the key's base value (pct = {self.pct})")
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
    base: Scenario = field(compare=False)     # the base scenario file, loaded with the fixed overrides
    plots: tuple[Plot, ...] = ()
    timeseries_interval: float | None = None   # the shared time grid's spacing (None: the coarsest run's)
    base_values: dict = field(default_factory=dict, compare=False)

    @property
    def varied(self) -> tuple[str, ...]:
        return tuple(k for k, _ in self.grid) + tuple(k for k, _ in self.montecarlo)

    def size(self) -> int:
        n = math.prod(len(v) for _, v in self.grid) if self.grid else 1
        return n * (self.samples if self.montecarlo else 1) * len(self.selected_runs())

    def selected_runs(self) -> tuple[str, ...]:
        return self.runs or tuple(r.name for r in self.base.runs)


def lookup(data, key: str):
    """data[part][part]... of a dotted key (list items by index), or None."""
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
    v = lookup(scen.raw, key)
    if v is None and key.startswith("vehicle.overrides."):
        v = scen.vehicle.to_flat().get(key[len("vehicle.overrides."):])
    if v is None and key.startswith("runs."):
        parts = key.split(".")
        if len(parts) == 4 and parts[1].isdigit() and parts[2] == "gains" and int(parts[1]) < len(scen.runs):
            v = getattr(scen.runs[int(parts[1])].gains, parts[3], None)
    if v is None:
        v = lookup(scen.resolved(), key)
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return None
    return float(v)


#: at most this many rows (points x runs) per sweep: its points are resolved and held before the first run
#: (1-15 ms and ~14 kB per point: sweeps/model_uncertainty.toml's, measured on the loaded 2-core machine), so the
#: limit already means up to ~25 min of preparation and ~1.4 GB; a larger study is several sweeps
MAX_ROWS = 100_000
#: at most this many instants on the shared time grid of one run's series ([outputs] timeseries_interval)
MAX_SERIES_SAMPLES = 10_000_000
#: the parameters of each Monte Carlo distribution
DIST_KEYS = {"uniform": ("low", "high"), "normal": ("mean", "std"), "loguniform": ("low", "high"),
             "relative": ("pct",)}


def sweep_pins(sweep: Sweep) -> list[str]:
    """Overrides that keep each run's M_hat at the base (nominal) vehicle's, when the vehicle varies."""
    if not sweep.pin_controller_model or not any(k.startswith("vehicle") for k in sweep.varied):
        return []
    return [f"runs.{i}.gains.M_hat={toml_value(list(r.gains.M_hat))}" for i, r in enumerate(sweep.base.runs)
            if r.gains is not None]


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
    points: list[Point] = []
    for combo in combos:
        for j in range(n_mc):
            vals = dict(zip(keys, combo))
            vals.update({k: float(v[j]) for k, v in mc.items()})
            ov = tuple(pins) + tuple(sweep.fixed) + tuple(f"{k}={toml_value(v)}" for k, v in vals.items())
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
    r["experiment"].pop("timeout", None)      # a limit on the wall clock, not part of what the run computes
    text = json.dumps({"scenario": r, "run": run, "stop": stop}, sort_keys=True, default=jsonable)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def sweep_identity(sweep: Sweep, fmu_dir: Path) -> dict:
    """What determines a sweep's rows besides the varied values, as JSON (what sweep.json keeps): the
    resolved base scenario (with the sweep's ``set`` and ``--set`` overrides, without its file name, name and
    description), the selected runs, the varied keys, the controller model, the Monte Carlo distributions
    and seed, the force tolerance, the time-series settings, the SHA-256 of every FMU file the selected
    runs' systems use, and subcontact's version. A resumed sweep must have the same identity; the grid's
    values and the number of samples may change (rows are keyed by their point, so only new points run)."""
    from .. import __version__
    from ..assembly import fmu_path
    from ..cosim.system import file_digest
    from ..results import no_nan
    r = sweep.base.resolved()
    for k in ("file", "overrides", "name", "description"):
        r.pop(k, None)
    r["experiment"].pop("timeout", None)      # a limit on the wall clock, not part of what the rows compute
    fmus: dict[str, str | None] = {}
    for run in sweep.base.runs:
        if run.name in sweep.selected_runs():
            for c in sweep.base.system_of(run).components:
                p = fmu_path(c, fmu_dir)
                try:
                    fmus[c.fmu if c.builtin else str(p)] = file_digest(p)
                except OSError:
                    fmus[c.fmu if c.builtin else str(p)] = None     # the run reports the missing file, as a row
    ident = {"scenario": r, "runs": list(sweep.selected_runs()), "varied": sorted(sweep.varied),
             "controller_model": "nominal" if sweep.pin_controller_model else "actual",
             "montecarlo": {k: {f: getattr(d, f) for f in ("kind", *DIST_KEYS[d.kind])} for k, d in sweep.montecarlo},
             "seed": sweep.seed if sweep.montecarlo else None, "force_tolerance": sweep.force_tolerance,
             "timeseries": sweep.timeseries, "timeseries_interval": sweep.timeseries_interval,
             "fmus": fmus, "subcontact": __version__}
    return json.loads(json.dumps(no_nan(ident), default=jsonable, sort_keys=True))


def identity_difference(before, now: dict) -> str:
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


def jsonable(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, (tuple, set)):
        return list(o)
    return str(o)


