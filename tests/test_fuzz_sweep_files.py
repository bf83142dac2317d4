"""Fuzz suite over sweep files: for every input, ``subcontact sweep`` exits 0, or exits 2 with one line on
stderr naming the file (and, for the cases found so far, the key) and no traceback, in seconds.

First the cases a fuzz search found to end in a traceback or a MemoryError (sizes too large to hold,
seed -1, a uniform range that overflows, a time grid of 1e-300 s, plots of columns that do not exist or
with a title matplotlib cannot lay out, a grid mixing numbers and strings, Monte Carlo over a string or
an integer key); then a seeded generator (reproducible: the case number and seed are in every failure)
that mutates the shipped sweeps with the hostile values of tests/test_fuzz_inputs.py. A case that
loads and has at most 4 runs is run (20 ms runs, one process); larger valid cases are only loaded.
"""

from __future__ import annotations

import copy
import os
import random
import tomllib
from pathlib import Path

import pytest
from test_fuzz_inputs import check, hostile_value, leaves, set_at, to_toml

from subcontact import cli
from subcontact import sweep as sw

REPO = Path(__file__).resolve().parents[1]
SETPOINT = (REPO / "scenarios" / "paper_setpoint.toml").as_posix()
SEED = int(os.environ.get("SUBCONTACT_FUZZ_SEED", "20261223"))
N_CASES = int(os.environ.get("SUBCONTACT_FUZZ_CASES", "60"))

HEAD = f"""[sweep]
name = "f"
scenario = "{SETPOINT}"
set = ["experiment.stop=0.02"]
runs = ["sliding_pd"]
"""
GRID = '\n[grid]\n"wall.P" = [9e6]\n'


def _mc(line: str, samples: int = 4, extra: str = "") -> str:
    return HEAD + extra + f"samples = {samples}\n\n[montecarlo]\n{line}\n"


_KEYS6 = ["runs.0.gains.k_d", "runs.0.gains.alpha", "runs.0.gains.eta", "wall.P", "wall.D", "experiment.stop"]
GRID_100_6 = HEAD + "\n[grid]\n" + "".join(
    f'"{k}" = [{", ".join(repr(1.0 + i) for i in range(100))}]\n' for k in _KEYS6)

#: (sweep file text, the key the message must name)
FOUND = [
    (_mc('"wall.P" = { dist = "relative", pct = 10 }', samples=10 ** 12), "sweep.samples"),
    (_mc('"wall.P" = { dist = "relative", pct = 10 }', samples=2 ** 63 - 1), "sweep.samples"),
    (_mc('"wall.P" = { dist = "relative", pct = 10 }', samples=10 ** 7), "sweep.samples"),
    (GRID_100_6, "grid"),
    (_mc('"wall.P" = { dist = "relative", pct = 10 }', extra="seed = -1\n"), "sweep.seed"),
    (_mc('"wall.P" = { dist = "uniform", low = -1.7e308, high = 1.7e308 }'), "montecarlo.wall.P"),
    (HEAD + GRID + "\n[outputs]\ntimeseries = true\ntimeseries_interval = 1e-300\n", "outputs.timeseries_interval"),
    (HEAD + GRID + '\n[[plots]]\nkind = "ecdf"\nmetric = "thrust_max.zz"\n', "plots[0].metric"),
    (HEAD + GRID + '\n[[plots]]\nkind = "line"\nx = "wall.P"\ny = "thrust_max.3"\n', "plots[0].y"),
    (HEAD + GRID + '\n[[plots]]\nkind = "ecdf"\nmetric = "lambda_rms_error"\ntitle = "$\\\\frac{1$"\n',
     "plots[0].title"),
    (HEAD + GRID + '\n[[plots]]\nkind = "ecdf"\nmetric = "lambda_rms_error"\ntitle = 5\n', "plots[0].title"),
    (HEAD + GRID + '\n[[plots]]\nkind = "line"\nx = "wall.P"\ny = "lambda_rms_error"\nby = "colour"\n',
     "plots[0].by"),
    (HEAD + '\n[grid]\n"runs.0.gains.k_d" = [150.0, "b"]\n', "grid.runs.0.gains.k_d"),
    (HEAD + '\n[grid]\n"initial.position" = [[2.0, 0.0, 1.0], [2.0, 0.0, "b"]]\n', "grid.initial.position"),
    (_mc('"experiment.algorithm" = { dist = "uniform", low = 0.0, high = 1.0 }'), "montecarlo.experiment.algorithm"),
    (_mc('"experiment.decimation" = { dist = "uniform", low = 1.0, high = 20.0 }'),
     "montecarlo.experiment.decimation"),
    (_mc('"wall.mode" = { dist = "normal", mean = 1.0, std = 0.1 }'), "montecarlo.wall.mode"),
]


@pytest.mark.parametrize("body, key", FOUND, ids=[f"{i}-{k}" for i, (_, k) in enumerate(FOUND)])
def test_found_cases_are_one_line_naming_file_and_key(tmp_path, capsys, fmus, body, key):
    p = tmp_path / "s.toml"
    p.write_text(body)
    out = tmp_path / "o"
    rc = cli.main(["sweep", str(p), "--out", str(out), "--quiet", "--workers", "1", "--fmus", str(fmus)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2, err
    assert len(err) == 1 and str(p) in err[0] and f": {key}" in err[0], err
    assert not out.exists()                     # refused before anything is written


def test_a_numeric_monte_carlo_key_and_a_good_title_still_load(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(_mc('"wall.P" = { dist = "uniform", low = 1e6, high = 1e7 }') +
                 '\n[[plots]]\nkind = "ecdf"\nmetric = "lambda_rms_error"\ntitle = "$|\\\\lambda - \\\\lambda_d|$ [N]"\n')
    s = sw.load_sweep(p)
    assert s.size() == 4 and s.plots[0].title == "$|\\lambda - \\lambda_d|$ [N]"


def test_the_size_limit_is_rows_not_points(tmp_path):
    """MAX_ROWS counts points x runs: the limit itself loads, one more row is refused."""
    p = tmp_path / "s.toml"
    p.write_text(_mc('"wall.P" = { dist = "relative", pct = 10 }', samples=sw.MAX_ROWS))
    assert sw.load_sweep(p).size() == sw.MAX_ROWS
    p.write_text(_mc('"wall.P" = { dist = "relative", pct = 10 }', samples=sw.MAX_ROWS // 2 + 1).replace(
        'runs = ["sliding_pd"]', 'runs = ["sliding_pd", "pd"]'))
    with pytest.raises(sw.SweepError, match="sweep.samples"):
        sw.load_sweep(p)


# ------------------------------------------------------------------------------------------------
# the generator

def _bases():
    out = []
    for name in ("example", "model_uncertainty", "step_size"):
        d = tomllib.loads((REPO / "sweeps" / f"{name}.toml").read_text())
        d["sweep"]["scenario"] = SETPOINT
        d["sweep"]["set"] = [s for s in d["sweep"].get("set", []) if not s.startswith("experiment.stop")] + \
            ["experiment.stop=0.02"]
        d["sweep"]["runs"] = ["sliding_pd"]
        d["grid"] = {k: v[:2] for k, v in d.get("grid", {}).items()}       # small enough to run
        if "samples" in d["sweep"]:
            d["sweep"]["samples"] = 2
        out.append(d)
    return out


_GRID_KEYS = ["runs.0.gains.k_d", "wall.P", "experiment.step", "experiment.algorithm", "experiment.decimation",
              "vehicle.overrides.mass", "initial.position", "bogus.key", "runs.0.gains.M_hat"]
_PLOT_FIELDS = ["kind", "x", "y", "z", "metric", "by", "title", "threshold", "logx", "bound"]


def sweep_case(rng: random.Random, base: dict) -> dict:
    data = copy.deepcopy(base)
    for _ in range(rng.choice((1, 1, 2, 3))):
        op = rng.randrange(10)
        if op >= 8:               # a plausible value: the generator must also produce sweeps that run
            key = rng.choice(["runs.0.gains.k_d", "wall.P", "runs.0.gains.eta"])
            vals = {"runs.0.gains.k_d": [50.0, 400.0], "wall.P": [1e6, 2.7e7], "runs.0.gains.eta": [100.0, 5000.0]}[key]
            if rng.random() < 0.5:
                data["grid"] = {key: [rng.uniform(*vals)]}
            else:
                data["grid"] = {}
                data["montecarlo"] = {key: {"dist": "uniform", "low": vals[0], "high": vals[1]}}
                data["sweep"]["samples"] = rng.choice((1, 2))
            data["plots"] = [{"kind": rng.choice(("ecdf", "histogram", "sensitivity")),
                              "metric": rng.choice(("lambda_rms_error", "settling_z", "saturation_fraction"))}]
        elif op < 3:
            paths = list(leaves(data))
            set_at(data, rng.choice(paths), hostile_value(rng))
        elif op == 3:
            data.setdefault("grid", {})[rng.choice(_GRID_KEYS)] = rng.choice(
                [[hostile_value(rng)], [hostile_value(rng), hostile_value(rng)], hostile_value(rng)])
        elif op == 4:
            data.setdefault("montecarlo", {})[rng.choice(_GRID_KEYS)] = {
                "dist": rng.choice(("uniform", "normal", "loguniform", "relative", "gamma")),
                rng.choice(("low", "mean", "pct")): hostile_value(rng),
                rng.choice(("high", "std", "pct")): hostile_value(rng)}
            data["sweep"]["samples"] = rng.choice((1, 2, 3, hostile_value(rng)))
        elif op == 5:
            plots = data.setdefault("plots", [{"kind": "ecdf", "metric": "lambda_rms_error"}])
            if isinstance(plots, list) and plots and isinstance(plots[0], dict):
                plots[0][rng.choice(_PLOT_FIELDS)] = hostile_value(rng)
        elif op == 6:
            data.setdefault("outputs", {})[rng.choice(("timeseries", "timeseries_interval", "force_tolerance"))] = \
                hostile_value(rng)
        else:
            data["sweep"][rng.choice(("seed", "samples", "name", "controller_model", "runs", "set"))] = \
                hostile_value(rng)
    return data


def test_fuzz_sweep_files(tmp_path, capsys, fmus):
    rng = random.Random(SEED)
    bases = _bases()
    codes = []
    for i in range(N_CASES):
        p = tmp_path / f"case{i}.toml"
        try:
            p.write_text(to_toml(sweep_case(rng, rng.choice(bases))))
        except (TypeError, UnicodeEncodeError, ValueError):
            continue                              # not representable as TOML text
        case = f"sweep case {i} (seed {SEED}): {p}"
        try:
            size = sw.load_sweep(p).size()
        except sw.SweepError:
            size = 0
        except RecursionError:
            size = 0
        if size > 4:
            codes.append("loaded")
            continue
        argv = ["sweep", str(p), "--out", str(tmp_path / f"out{i}"), "--quiet", "--workers", "1",
                "--fmus", str(fmus)]
        codes.append(check(capsys, argv, case))
    print(f"sweep cases: {codes.count(0)} ran, {codes.count('loaded')} loaded only, {codes.count(2)} refused")
    assert 2 in codes and (0 in codes or "loaded" in codes), codes


def test_a_figure_of_a_metric_no_row_has_says_so(tmp_path):
    """A metric no row has (a tracking metric of a system without the plant role, known only once it ran) is
    a figure saying so, not a KeyError after the whole sweep."""
    import matplotlib
    matplotlib.use("Agg")
    import pandas as pd

    from subcontact.sweep.plots import figure
    p = tmp_path / "s.toml"
    p.write_text(HEAD + GRID + '[[plots]]\nkind = "line"\nx = "wall.P"\ny = "lambda_rms_error"\n')
    s = sw.load_sweep(p)
    df = pd.DataFrame({"point": [0], "run": ["sliding_pd"], "wall.P": [9e6], "status": ["completed"]})
    fig = figure(s, df, s.plots[0])
    fig.canvas.draw()
    assert fig.axes[0].texts[0].get_text() == "lambda_rms_error: no row of the table has this column"
