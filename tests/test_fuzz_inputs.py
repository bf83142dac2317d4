"""Fuzz suite over scenario files and --set (issue 10): for every generated input, ``subcontact run``
exits 0, or exits 2 with one line on stderr and no traceback (or 1, with one line, for a valid scenario
whose run is unstable or diverges: the status item 10 asks for).

A seeded generator (no extra dependency; reproducible: the case number and seed are in every failure)
mutates the shipped set-point scenario: 1-3 values replaced by hostile ones (400-digit integers, 5e-324,
inf, nan, dates, deep nesting, long and odd strings, NUL, mathtext, wrong types), unknown keys added,
tables dropped; or the same through ``--set`` with random keys and raw TOML text (some of it invalid,
some multi-line). An input that passes validation is simulated for 10 steps. Bounded in time: a fixed
number of cases, each run at most 10 steps.
"""

from __future__ import annotations

import copy
import datetime as dt
import json
import math
import os
import random
import tomllib
from pathlib import Path

import pytest

from subcontact import cli

REPO = Path(__file__).resolve().parents[1]
SETPOINT = REPO / "scenarios" / "paper_setpoint.toml"
SEED = int(os.environ.get("SUBCONTACT_FUZZ_SEED", "20261215"))
#: cases per test (CI: these numbers; a longer local search: SUBCONTACT_FUZZ_CASES=2000)
N_FILE_CASES = int(os.environ.get("SUBCONTACT_FUZZ_CASES", "70"))
N_SET_CASES = int(os.environ.get("SUBCONTACT_FUZZ_CASES", "50"))


def _toml_key(k: str) -> str:
    return k if k and all(c.isalnum() or c in "_-" for c in k) and k.isascii() else json.dumps(k)


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)             # a JSON string is a TOML basic string
    if isinstance(v, (dt.datetime, dt.date, dt.time)):
        return v.isoformat()
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))


def to_toml(data: dict) -> str:
    """TOML text of parsed data: top-level tables as [table] with inline values, arrays of tables as [[x]]."""
    out = []
    for k, v in data.items():
        if not isinstance(v, (dict, list)) or (isinstance(v, list) and not all(isinstance(x, dict) for x in v)) \
                or (isinstance(v, list) and not v):
            out.append(f"{_toml_key(k)} = {_toml_value(v)}")
    for k, v in data.items():
        if isinstance(v, dict):
            out.append(f"\n[{_toml_key(k)}]")
            out += [f"{_toml_key(a)} = {_toml_value(b)}" for a, b in v.items()]
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            for x in v:
                out.append(f"\n[[{_toml_key(k)}]]")
                out += [f"{_toml_key(a)} = {_toml_value(b)}" for a, b in x.items()]
    return "\n".join(out) + "\n"


def hostile_value(rng: random.Random, depth: int = 0):
    kind = rng.randrange(22)
    if kind == 0:
        return int("9" * rng.choice((20, 309, 400, 1000))) * rng.choice((1, -1))
    if kind == 1:
        return rng.choice((5e-324, 1e-320, 1e308, -1e308, 1.7976931348623157e308, 0.0, -0.0))
    if kind == 2:
        return rng.choice((math.inf, -math.inf, math.nan))
    if kind == 3:
        return rng.choice((0, 1, -1, 2, 90, 360, 10 ** 6, 2 ** 63))
    if kind == 4:
        return rng.uniform(-1e3, 1e3)
    if kind == 5:
        return rng.choice((True, False))
    if kind == 6:
        return rng.choice(("", "x", "jacobi", "gauss-seidel", "sliding_pd", "pd", "rexrov", "none", "unilateral"))
    if kind == 7:
        return rng.choice(("$\\frac{1$", "$\\lambda_d$", "$", "$$", "a\x00b", "line\nbreak", "é¹²³", "../../etc",
                           "/dev/zero", "x.toml", "/", "."))
    if kind == 8:
        return "z" * rng.choice((81, 501, 5000, 200_000))
    if kind == 9:
        return dt.datetime(2026, 12, 15, 15, 0, 0)
    if kind == 10:
        return dt.date(1979, 5, 27)
    if kind == 11 and depth < 3:
        return [hostile_value(rng, depth + 1) for _ in range(rng.randrange(0, 8))]
    if kind == 12 and depth < 3:
        return {rng.choice(("value", "kind", "x", "k_d", "mass", "", "é")): hostile_value(rng, depth + 1)
                for _ in range(rng.randrange(0, 4))}
    if kind == 13:
        v = 1.0
        for _ in range(rng.choice((5, 50, 300))):
            v = [v]
        return v
    if kind == 14:
        return [rng.uniform(-10, 10) for _ in range(rng.choice((2, 3, 4, 6, 7)))]
    if kind == 15:
        return [rng.choice((1e200, 0.0, -1e200, 90.0)) for _ in range(3)]
    if kind == 16:
        return {"kind": rng.choice(("constant", "sinusoid", "step", "ramp", "smooth_step", "bogus")),
                "value": rng.uniform(-100, 100), "amplitude": rng.uniform(-100, 100),
                "period": rng.choice((0.0, -1.0, 1e-300, 1.0, 1e300)), "duration": rng.choice((0.0, 1.0, -1.0))}
    if kind == 17:
        return rng.choice((1e-4, 2e-4, 1.52e-4, 1e-5, 3e-5, 0.003, 7e-5))
    if kind == 18:
        return rng.randrange(1, 10 ** 6)
    return rng.uniform(-1e6, 1e6)


def leaves(d, prefix=()):
    if isinstance(d, dict):
        for k, v in d.items():
            yield from leaves(v, prefix + (k,))
    elif isinstance(d, list) and d and all(isinstance(x, dict) for x in d):
        for i, v in enumerate(d):
            yield from leaves(v, prefix + (i,))
    else:
        yield prefix


def set_at(d, path, value):
    node = d
    for p in path[:-1]:
        node = node[p]
    node[path[-1]] = value


def file_case(rng: random.Random, base: dict) -> dict:
    data = copy.deepcopy(base)
    for _ in range(rng.randrange(1, 4)):
        op = rng.randrange(10)
        paths = list(leaves(data))
        if op < 6 and paths:
            set_at(data, rng.choice(paths), hostile_value(rng))
        elif op == 6:
            table = rng.choice([k for k, v in data.items() if isinstance(v, dict)] or ["experiment"])
            data.setdefault(table, {})[rng.choice(("style", "color", "notes", "Step", "stop_deg", "é"))] = 1
        elif op == 7 and len(data) > 1:
            del data[rng.choice(list(data))]
        elif op == 8 and data.get("runs"):
            data["runs"][0] = {"controller": rng.choice(("sliding_pd", "pd", "mpc")),
                               "gains": {rng.choice(("k_d", "alpha", "k_p", "eta", "mu")): hostile_value(rng)}}
        else:
            data[rng.choice(("experiment", "wall", "initial"))] = hostile_value(rng)
    return data


_SET_KEYS = ["experiment.step", "experiment.stop", "experiment.start", "experiment.decimation",
             "experiment.record_interval", "experiment.algorithm", "experiment.allow_unstable_step", "wall.normal",
             "wall.offset", "wall.P", "wall.D", "wall.mode", "initial.position", "initial.attitude",
             "initial.attitude_deg", "initial.velocity", "reference.z", "reference.psi.value", "reference.lambda",
             "runs.0.gains.k_d", "runs.1.gains.k_p", "runs.0.label", "runs.0.name", "runs.5.name", "runs.x.name",
             "runs.¹.name", "vehicle.preset", "vehicle.overrides.mass", "vehicle.overrides.M_A_15",
             "scenario.name", "scenario.description", "outputs.transient", "outputs.figures", "bogus.key",
             "experiment.step.x", "", ".", "a..b", "runs"]
_RAW = ["1e-4", "5e-324", "9" * 400, "[1, 2", "\"unterminated", "1\n2", "1\nx = 2", "{ value = 1.0 }",
        "[[1]]", "nan", "-inf", "true", "\"\"\"multi\nline\"\"\"", "1979-05-27", "\"$\\\\frac{$\"", "", " ",
        "0x10", "1_000", "+1.5", "[" * 3000 + "]" * 3000, "\"\\u0000\""]


def set_case(rng: random.Random) -> list[str]:
    items = []
    for _ in range(rng.randrange(1, 4)):
        key = rng.choice(_SET_KEYS)
        raw = rng.choice(_RAW) if rng.random() < 0.6 else _toml_value(hostile_value(rng))
        items.append(f"{key}={raw}" if rng.random() < 0.95 else key)
    return items


def check(capsys, argv, case):
    try:
        rc = cli.main(argv)
    except SystemExit as exc:       # argparse
        rc = exc.code
    cap = capsys.readouterr()
    err = cap.err
    assert "Traceback" not in err, (case, err[-2000:])
    if rc == 0:
        return rc
    lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith("[")]   # FMU log lines
    # exit 1 is what item 10 asks for a run that a valid scenario makes unstable or diverge (e.g. a depth
    # set-point of 200 km): still one line, and it says so
    assert rc == 2 or (rc == 1 and ("results written" in err or "diverged" in err)), (case, rc, err[-2000:])
    if lines and lines[0].startswith("usage:"):          # argparse: a usage line, then the reason
        assert len(lines) == 2, (case, err[-2000:])
        lines = lines[1:]
    # one line per problem of the input (the reader reports every problem it finds), each a reason
    assert 1 <= len(lines) <= 51 and all(ln.startswith("subcontact: error:") for ln in lines), (case, err[-2000:])
    return rc


@pytest.fixture(scope="module")
def base():
    return tomllib.loads(SETPOINT.read_text())


def _argv(path, out, fmus, sets=()):
    argv = ["run", str(path), "--out", str(out), "--fmus", str(fmus), "--quiet", "--no-figures",
            "--stop", "0.0005"]
    for s in sets:
        argv += ["--set", s]
    return argv


def test_fuzz_scenario_files(tmp_path, capsys, fmus, base):
    rng = random.Random(SEED)
    codes = []
    for i in range(N_FILE_CASES):
        data = file_case(rng, base)
        p = tmp_path / f"case{i}.toml"
        p.write_text(to_toml(data))
        codes.append(check(capsys, _argv(p, tmp_path / f"out{i}", fmus), f"file case {i} (seed {SEED}): {p}"))
    # the generator is not trivial: it produces both valid and invalid scenarios
    print(f"file cases: {codes.count(0)} ran, {codes.count(2)} refused")
    assert 0 in codes and 2 in codes, codes


def test_fuzz_set_overrides(tmp_path, capsys, fmus):
    rng = random.Random(SEED + 1)
    codes = []
    for i in range(N_SET_CASES):
        sets = set_case(rng)
        codes.append(check(capsys, _argv(SETPOINT, tmp_path / f"out{i}", fmus, sets), f"set case {i}: {sets!r}"))
    print(f"--set cases: {codes.count(0)} ran, {codes.count(2)} refused")
    assert 2 in codes, codes


def test_the_serializer_round_trips(base):
    assert tomllib.loads(to_toml(base)) == base
