"""Reading a sweep file: a validated :class:`~subcontact.sweep.spec.Sweep`, or a SweepError listing every
problem (file, key, problem; one line each), read with the one input reader (:mod:`subcontact.reader`).

Each table (``[sweep]``, each ``[grid]`` and ``[montecarlo]`` key, ``[outputs]``, each ``[[plots]]``)
is a section of the reader: a problem in one does not hide the others'. What needs the base scenario
(the runs, relative distributions, the probes of every varied key) is checked once it loaded.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from ..core.textfile import InputFileError, clip, load_toml
from ..reader import Reader, toml_kind, toml_value
from ..scenario import Scenario, ScenarioError, load_scenario
from .spec import (
    DIST_KEYS,
    DISTRIBUTIONS,
    MAX_ROWS,
    MAX_SERIES_SAMPLES,
    METRICS,
    Dist,
    Plot,
    Sweep,
    SweepError,
    base_value,
    lookup,
    sweep_pins,
)

__all__ = ["load_sweep", "describe_sweep", "base_scenario_path", "PLOT_KINDS"]

PLOT_KINDS = ("line", "heatmap", "ecdf", "histogram", "sensitivity")
#: what the scenario's messages say for a value of the wrong type (a Monte Carlo key must take real numbers)
_NOT_REAL = ("must be an integer", "must be a string", "must be true or false")
_TOP = {"sweep", "grid", "montecarlo", "outputs", "plots"}
_HEADER = {"name", "description", "scenario", "set", "runs", "samples", "seed", "controller_model"}


def base_scenario_path(sweep_path: Path, name: str) -> Path:
    """``[sweep] scenario``: a file relative to the sweep file (or absolute), else a shipped scenario by
    name (``paper_setpoint``), as ``subcontact run`` resolves them."""
    from ..resources import scenario_path
    p = Path(name)
    if not p.is_absolute():
        rel = sweep_path.parent / p
        if os.path.exists(rel) or len(p.parts) > 1:
            return rel
    return scenario_path(name)


def _read(path: Path) -> dict:
    """The parsed sweep file (bounded like every input file: core/textfile.py)."""
    try:
        return load_toml(path)
    except InputFileError as exc:
        what = "sweep file not found" if str(exc) == "file not found" else str(exc)
        raise SweepError(f"{clip(path, 300)}: {what}") from None


def load_sweep(path, overrides=()) -> Sweep:
    """Read and validate a sweep file; raise SweepError listing every problem (file, key, problem).

    The base scenario is loaded with the fixed overrides, and each varied key is checked once by
    loading the scenario with that key set (to its first grid value or a sample), so an unknown key or
    a value of the wrong type is reported here, not in the middle of the sweep."""
    path = Path(path)
    data = _read(path)
    rd = Reader(path, error=SweepError)
    rd.section(rd.no_unknown, data, "", _TOP)
    head = rd.section(_header, rd, data, path, overrides)
    base = rd.section(_base, rd, path, head) if head else None
    grid_t = rd.section(rd.table, data, "grid", None) or {}
    grid = [rd.section(_grid_key, rd, key, vals) for key, vals in grid_t.items()]
    mc_t = rd.section(rd.table, data, "montecarlo", None) or {}
    mc = [rd.section(_dist, rd, key, t) for key, t in mc_t.items()]
    sw = rd.section(rd.table, data, "sweep", None) or {}
    counts = rd.section(_counts, rd, sw, grid_t, mc_t)
    outputs = rd.section(_outputs, rd, data, base, grid)
    plots = _plots(rd, data)
    grid_ok = [g for g in grid if g is not None]
    mc_ok = [d for d in mc if d is not None]
    base_values = None
    if head is not None and base is not None and counts is not None and len(grid_ok) == len(grid) \
            and len(mc_ok) == len(mc):
        base_values = rd.section(_base_values, rd, base, mc_ok, head["scenario"])
        if base_values is not None:
            rd.section(_size, rd, grid_ok, mc_ok, counts[0], len(head["runs"]) or len(base.runs))
    rd.done()
    # a section returns None only when it recorded a problem, and done() raised then
    assert (head is not None and base is not None and counts is not None and outputs is not None
            and base_values is not None)
    sweep = Sweep(path=path, name=head["name"], description=head["description"], scenario=head["scenario"],
                  fixed=tuple(head["fixed"]), grid=tuple(grid_ok), montecarlo=tuple(mc_ok), samples=int(counts[0]),
                  seed=int(counts[1]), runs=tuple(head["runs"]), pin_controller_model=(head["cm"] == "nominal"),
                  timeseries=outputs[0], force_tolerance=outputs[2], plots=tuple(plots),
                  timeseries_interval=outputs[1], base=base, base_values=base_values)
    _probe(rd, sweep, set(grid_t))
    for i, p in enumerate(plots):
        rd.section(_plot_columns, rd, sweep, i, p)
    rd.done()
    return sweep


def _header(rd: Reader, data: dict, path: Path, overrides) -> dict[str, Any]:
    """The [sweep] table's keys (but samples and seed: :func:`_counts`)."""
    sw = rd.table(data, "sweep", _HEADER)
    if "scenario" not in sw:
        raise rd.err("sweep.scenario", 'missing key: the base scenario file, e.g. scenario = '
                                       '"../scenarios/paper_setpoint.toml"')
    if not isinstance(sw["scenario"], str):
        raise rd.err("sweep.scenario", f"must be a file name, got {clip(repr(sw['scenario']))}")
    name = sw.get("name", path.stem)
    if not isinstance(name, str) or not name or not name.replace("_", "").replace("-", "").isalnum():
        raise rd.err("sweep.name", f"must be letters, digits, '_' or '-' (it names the output directory), "
                                   f"got {clip(repr(name))}")
    desc = rd.string(sw, "description", "sweep", default="")
    fixed = rd.strings(sw, "set", "sweep", '"KEY=VALUE" strings like --set, e.g. ["experiment.stop=2.0"]')
    runs = rd.strings(sw, "runs", "sweep", 'run names of the scenario, e.g. ["sliding_pd"]')
    cm = sw.get("controller_model", "nominal")
    if cm not in ("nominal", "actual"):
        raise rd.err("sweep.controller_model", f'must be "nominal" (M_hat of the base vehicle, the default) or '
                                               f'"actual" (M_hat of each varied vehicle), got {clip(repr(cm))}')
    return {"scenario": base_scenario_path(path, sw["scenario"]), "name": name, "description": desc,
            "fixed": fixed + list(overrides), "runs": runs, "cm": cm}


def _base(rd: Reader, path: Path, head: dict) -> Scenario:
    """The base scenario (with the fixed overrides), its runs checked against ``[sweep] runs``."""
    try:
        base = load_scenario(head["scenario"], overrides=head["fixed"])
    except ScenarioError as exc:
        raise SweepError([f"{path}: sweep.scenario / sweep.set: {p}" for p in exc.problems]) from None
    names = [r.name for r in base.runs]
    for r in head["runs"]:
        if r not in names:
            raise rd.err("sweep.runs", f"no run {clip(repr(r))} in {head['scenario']}; runs: {', '.join(names)}")
    return base


def _grid_key(rd: Reader, key: str, vals) -> tuple[str, tuple]:
    if not isinstance(vals, list) or not vals:
        raise rd.err(f"grid.{key}", f"must be a non-empty list of values, got {clip(repr(vals))}")
    kinds = {toml_kind(v) for v in vals}
    mixed = next((v for v in vals if "mixed array" in toml_kind(v)), None)
    if mixed is not None:
        raise rd.err(f"grid.{key}", f"value {clip(repr(mixed))} mixes types in an array")
    if len(kinds) > 1:
        first = toml_kind(vals[0])
        odd = next(v for v in vals if toml_kind(v) != first)
        raise rd.err(f"grid.{key}", f"mixes value types ({first} {clip(repr(vals[0]))} and {toml_kind(odd)} "
                                    f"{clip(repr(odd))}): the values of one key are one column of the table; "
                                    f"give one type")
    for v in vals:
        if toml_kind(v) == "number" and not (_fits(v) and math.isfinite(float(v))):
            raise rd.err(f"grid.{key}", f"value {clip(repr(v))} is not a finite number")
    if len({toml_value(v) for v in vals}) < len(vals):
        raise rd.err(f"grid.{key}", f"has repeated values: {clip(repr(vals))}")
    return key, tuple(vals)


def _fits(v) -> bool:
    """A number converts to a float (an integer of hundreds of digits does not)."""
    try:
        float(v)
    except (OverflowError, TypeError, ValueError):
        return False
    return True


def _dist(rd: Reader, key: str, t) -> tuple[str, Dist]:
    where = f"montecarlo.{key}"
    if not isinstance(t, dict):
        raise rd.err(where, 'must be a table like { dist = "relative", pct = 50 }')
    kind = t.get("dist")
    if kind not in DISTRIBUTIONS:
        raise rd.err(f"{where}.dist", f"must be one of {', '.join(DISTRIBUTIONS)}, got {clip(repr(kind))}")
    need = DIST_KEYS[kind]
    bad = sorted(set(t) - set(need) - {"dist"})
    if bad:
        raise rd.err(f"{where}.{bad[0]}", f"unknown key for dist = {kind!r}; give {', '.join(need)}")
    kw = {k: rd.number(t, k, where) for k in need}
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
    return key, Dist(kind, **kw)


def _counts(rd: Reader, sw: dict, grid_t: dict, mc_t: dict) -> tuple[int, int]:
    """(samples, seed) of [sweep], and what varies: a key one way, something at all."""
    dup = set(grid_t) & set(mc_t)
    if dup:
        raise rd.err(f"montecarlo.{sorted(dup)[0]}", "is also in [grid]; vary a key one way")
    samples = rd.number(sw, "samples", "sweep", default=0, integer=True)
    if mc_t and samples < 1:
        raise rd.err("sweep.samples", "[montecarlo] needs samples = N (an integer >= 1)")
    if samples and not mc_t:
        raise rd.err("sweep.samples", "given without a [montecarlo] table")
    seed = rd.number(sw, "seed", "sweep", default=0, integer=True)
    if seed < 0:
        raise rd.err("sweep.seed", f"must be an integer >= 0 (numpy's default_rng takes no negative seed), got {seed}")
    if not grid_t and not mc_t:
        raise rd.err("grid", "nothing varies: give a [grid] and/or a [montecarlo] table")
    return samples, seed


def _size(rd: Reader, grid: list, mc: list, samples: int, n_runs: int) -> None:
    n_points = math.prod(len(v) for _, v in grid) * (samples if mc else 1)
    if n_points * n_runs > MAX_ROWS:
        where = "sweep.samples" if mc and samples * n_runs > MAX_ROWS else "grid"
        sizes = " x ".join([str(len(v)) for _, v in grid] + ([f"{samples} samples"] if mc else []))
        raise rd.err(where, f"{sizes} x {n_runs} run(s) = {n_points * n_runs:.4g} rows, more than a sweep may have "
                            f"({MAX_ROWS}); split it into several sweeps")


def _base_values(rd: Reader, base, mc: list, scen_path: Path) -> dict:
    """The base values of the relative distributions."""
    out: dict[str, float] = {}
    for key, d in mc:
        if d.kind == "relative":
            b = base_value(base, key)
            if b is None:
                raise rd.err(f"montecarlo.{key}", f"dist = \"relative\" needs a numeric base value, and {scen_path} "
                                                  f"has none for {key!r}; give dist = \"uniform\" with low, high")
            out[key] = b
    return out


def _outputs(rd: Reader, data: dict, base, grid: list) -> tuple[bool, float | None, float]:
    """(timeseries, timeseries_interval, force_tolerance) of [outputs]."""
    ot = rd.table(data, "outputs", {"timeseries", "force_tolerance", "timeseries_interval"})
    ts = rd.boolean(ot, "timeseries", "outputs")
    ts_dt = rd.number(ot, "timeseries_interval", "outputs", positive=True) if "timeseries_interval" in ot else None
    if ts_dt is not None and not ts:
        raise rd.err("outputs.timeseries_interval", "given without timeseries = true")
    if ts_dt is not None and base is not None:
        if not ts_dt < base.stop - base.start:
            raise rd.err("outputs.timeseries_interval", f"must be shorter than the run ({base.stop - base.start} s), "
                                                        f"got {ts_dt}")
        stops = [v for g in grid if g is not None and g[0] == "experiment.stop" for v in g[1]
                 if toml_kind(v) == "number" and _fits(v)]
        span = max([base.stop, *stops]) - base.start
        if span / ts_dt > MAX_SERIES_SAMPLES:
            raise rd.err("outputs.timeseries_interval", f"{ts_dt} s gives {span / ts_dt:.3g} samples per run over "
                                                        f"{span} s, more than {MAX_SERIES_SAMPLES}; give at least "
                                                        f"{span / MAX_SERIES_SAMPLES:.3g} s")
    tol = rd.number(ot, "force_tolerance", "outputs", default=0.01, positive=True)
    return ts, ts_dt, tol


def _plots(rd: Reader, data: dict) -> list[Plot]:
    """The [[plots]] as written (each a section); what they name is checked by :func:`_plot_columns`."""
    pl = data.get("plots", [])
    if not isinstance(pl, list):
        rd.add(rd.err("plots", "must be an array of tables: [[plots]]"))
        return []
    return [p for p in (rd.section(_plot, rd, i, p) for i, p in enumerate(pl)) if p is not None]


def _plot(rd: Reader, i: int, p) -> Plot:
    where = f"plots[{i}]"
    if not isinstance(p, dict):
        raise rd.err(where, "must be a table")
    bad = sorted(set(p) - set(Plot.__dataclass_fields__))
    if bad:
        raise rd.err(f"{where}.{bad[0]}", f"unknown key; allowed: {', '.join(Plot.__dataclass_fields__)}")
    if p.get("kind") not in PLOT_KINDS:
        raise rd.err(f"{where}.kind", f"must be one of {', '.join(PLOT_KINDS)}, got {clip(repr(p.get('kind')))}")
    for k, v in p.items():
        if k == "threshold":
            rd.number(p, k, where)
            continue
        want = bool if k in ("logx", "logy", "bound") else str
        if not isinstance(v, want):
            raise rd.err(f"{where}.{k}", f"must be {'true or false' if want is bool else 'a string'}, "
                                         f"got {clip(repr(v))}")
    if "title" in p:
        from .plots import mathtext_problem
        problem = mathtext_problem(p["title"])
        if problem:
            raise rd.err(f"{where}.title", f"matplotlib cannot draw {clip(repr(p['title']))}: {problem} "
                                           f"(a literal $ is \\$)")
    try:
        kw: dict[str, Any] = {k: (float(v) if k == "threshold" else v) for k, v in p.items()}
        return Plot(**kw)
    except (TypeError, ValueError) as exc:
        raise rd.err(where, str(exc)) from None


def _probe(rd: Reader, sweep: Sweep, grid_keys: set) -> None:
    """Each varied key once, at a representative value (its first grid value, a sample): an unknown key
    or a value of the wrong type is a problem of the sweep file, not of its rows."""
    probe = {k: v[0] for k, v in sweep.grid}
    rng = np.random.default_rng(sweep.seed)
    probe.update({k: float(d.sample(rng, 1, sweep.base_values.get(k))[0]) for k, d in sweep.montecarlo})
    fixed = list(sweep.fixed)
    reported = set()
    for key, val in probe.items():
        try:
            load_scenario(sweep.scenario, overrides=list(sweep_pins(sweep)) + fixed + [f"{key}={toml_value(val)}"])
        except ScenarioError as exc:
            where = "grid" if key in grid_keys else "montecarlo"
            reported.add(key)
            if "unknown" in str(exc) or "is a value, not a table" in str(exc) or "index" in str(exc):
                rd.add(SweepError(f"{sweep.path}: {where}.{key}: not a scenario key: {exc.problems[0]}"))
            elif where == "grid":
                rd.add(SweepError(f"{sweep.path}: grid.{key}: value {clip(repr(val))}: {exc.problems[0]}"))
            elif any(w in str(exc) for w in _NOT_REAL):
                rd.add(SweepError(f"{sweep.path}: montecarlo.{key}: a distribution draws real numbers, and this "
                                  f"key takes none: {exc.problems[0]}; vary it with [grid]"))
    for key, _ in sweep.montecarlo:
        v = lookup(sweep.base.resolved(), key)
        if isinstance(v, (bool, str)) and key not in reported:
            what = "true or false" if isinstance(v, bool) else "a string"
            rd.add(rd.err(f"montecarlo.{key}", f"a distribution draws real numbers, and this key is {what} "
                                               f"({clip(repr(v))} in {sweep.scenario}); vary it with [grid]"))


def _plot_columns(rd: Reader, sweep: Sweep, i: int, p: Plot) -> None:
    """What a plot names: varied keys for its axes, a metric (or a numeric varied key) for its values."""
    known = set(sweep.varied)
    numeric = {k for k, v in sweep.grid if toml_kind(v[0]) == "number"} | {k for k, _ in sweep.montecarlo}
    if p.kind in ("line", "heatmap") and p.x not in known:
        raise rd.err(f"plots[{i}].x", f"must be one of the varied keys ({', '.join(sorted(known))}), got {p.x!r}")
    if p.kind == "heatmap" and p.y not in known:
        raise rd.err(f"plots[{i}].y", f"must be one of the varied keys ({', '.join(sorted(known))}), got {p.y!r}")
    if p.kind == "heatmap":
        for attr in ("x", "y"):
            if getattr(p, attr) not in numeric:
                raise rd.err(f"plots[{i}].{attr}", f"a heat map's axes are numeric keys; "
                                                   f"{getattr(p, attr)!r} varies over non-numbers")
    what = {"heatmap": "z", "line": "y"}.get(p.kind, "metric")
    if p.column.startswith("thrust_max."):
        thrusters = _thruster_count(sweep)
        idx = p.column[len("thrust_max."):]
        if thrusters == 0:
            raise rd.err(f"plots[{i}].{what}", f"{p.column!r}: the swept runs' systems have no thrusters")
        if not idx.isdigit() or (thrusters is not None and int(idx) >= thrusters):
            has = f"; the system has {thrusters} (thrust_max.0 .. thrust_max.{thrusters - 1})" if thrusters else ""
            raise rd.err(f"plots[{i}].{what}", f"{p.column!r}: no such thruster{has}")
    elif p.column not in METRICS and p.column not in numeric:
        raise rd.err(f"plots[{i}].{what}", f"must be a metric ({', '.join(METRICS)}), thrust_max.<i> or a "
                                           f"numeric varied key, got {p.column!r}")
    if p.by not in ("", "run") and p.by not in known:
        raise rd.err(f"plots[{i}].by", f"must be \"run\", \"\" or a varied key ({', '.join(sorted(known))}), "
                                       f"got {p.by!r}")


def _thruster_count(sweep: Sweep) -> int | None:
    """The thruster slots (``f_cmd.<i>`` outputs) of our Thrusters FMU in the selected runs' systems of the
    base scenario: 0 without one; None when a user's FMU is in a system (its outputs are known only when
    it runs)."""
    from ..fmu_glue.specs import THRUSTER_SLOTS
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
        data = load_toml(path)
        sw = data.get("sweep", {})
        grid = data.get("grid", {})
        n = math.prod(len(v) for v in grid.values()) * (int(sw.get("samples", 1)) if data.get("montecarlo") else 1)
        return f"{sw.get('description', '')} ({n} points)"
    except (InputFileError, AttributeError, TypeError, ValueError) as exc:
        raise SweepError(f"{path}: {exc}") from None
