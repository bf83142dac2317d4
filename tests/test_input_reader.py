"""The one reader of our declarative inputs (subcontact/reader.py): every problem of a scenario or sweep
file is reported at once, one line each naming the file and the key (exit 2 on the command line), with
the same bounds guards for every input; reading a scenario imports no matplotlib."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from subcontact import cli
from subcontact.reader import InputError, Reader
from subcontact.scenario import ScenarioError, load_scenario
from subcontact.sweep import SweepError, load_sweep

ROOT = Path(__file__).resolve().parents[1]
SETPOINT = ROOT / "scenarios" / "paper_setpoint.toml"
BIG = "1" + "0" * 400           # a TOML integer too large for a float


def _variant(tmp_path, *subs, name="s.toml") -> Path:
    text = SETPOINT.read_text()
    for pattern, repl in subs:
        text, n = re.subn(pattern, lambda m, r=repl: r, text, count=1, flags=re.M)
        assert n == 1, pattern
    p = tmp_path / name
    p.write_text(text)
    return p


def _cli_errors(capsys, argv) -> tuple[int, list[str]]:
    rc = cli.main(argv)
    err = capsys.readouterr().err
    assert "Traceback" not in err, err
    return rc, [ln for ln in err.splitlines() if ln.strip()]


THREE = ((r"^step = 5e-5", "step = -5e-5"),                        # experiment.step: must be > 0
         (r"^P = 9e6", 'P = "stiff"'),                              # wall.P: must be a number
         (r'^controller = "pd"', 'controller = "pd"\ngains = { k_zz = 1.0 }'))   # runs[1].gains.k_zz: unknown


def test_three_independent_mistakes_of_a_scenario_are_all_reported(tmp_path):
    p = _variant(tmp_path, *THREE)
    with pytest.raises(ScenarioError) as exc:
        load_scenario(p)
    problems = exc.value.problems
    assert len(problems) == 3, problems
    for line, key, what in zip(problems, ("experiment.step", "wall.P", "runs[1].gains.k_zz"),
                               ("must be > 0", "must be a number", "unknown key")):
        assert line.startswith(f"{p}: {key}: ") and what in line, line
    assert str(exc.value) == "\n".join(problems)


def test_the_command_line_prints_one_line_per_problem_and_exits_2(tmp_path, capsys):
    p = _variant(tmp_path, *THREE)
    rc, lines = _cli_errors(capsys, ["run", str(p), "--out", str(tmp_path / "never")])
    assert rc == 2 and len(lines) == 3, lines
    assert all(ln.startswith(f"subcontact: error: {p}: ") for ln in lines), lines
    assert not (tmp_path / "never").exists()


def test_a_problem_given_by_set_names_the_set_and_the_others_the_file(tmp_path):
    p = _variant(tmp_path, THREE[1])
    with pytest.raises(ScenarioError) as exc:
        load_scenario(p, overrides=["outputs.transient=-1.0"])
    assert len(exc.value.problems) == 2, exc.value.problems
    assert exc.value.problems[0].startswith(f"{p}: wall.P: must be a number")
    assert exc.value.problems[1].startswith("--set outputs.transient=-1.0: outputs.transient: must be >= 0")


def test_a_dependent_check_is_not_reported_twice(tmp_path):
    """A bad vehicle preset: the runs (whose M_hat defaults come from the vehicle) are not read, so the
    one mistake is one line."""
    p = _variant(tmp_path, (r'^preset = "rexrov"', 'preset = "no_such_vehicle"'))
    with pytest.raises(ScenarioError) as exc:
        load_scenario(p)
    assert len(exc.value.problems) == 1 and ": vehicle.preset: " in exc.value.problems[0]


def _sweep(tmp_path, body: str, name="w.toml") -> Path:
    p = tmp_path / name
    p.write_text(f'[sweep]\nscenario = "{SETPOINT.as_posix()}"\nset = ["experiment.stop=0.01"]\n' + body)
    return p


def test_three_independent_mistakes_of_a_sweep_are_all_reported(tmp_path, capsys):
    p = _sweep(tmp_path, 'name = "bad name!"\n[grid]\n"wall.P" = []\n[outputs]\nforce_tolerance = -1.0\n')
    with pytest.raises(SweepError) as exc:
        load_sweep(p)
    problems = exc.value.problems
    assert [ln.split(": ")[1] for ln in problems] == ["sweep.name", "grid.wall.P", "outputs.force_tolerance"]
    assert all(ln.startswith(f"{p}: ") for ln in problems)
    rc, lines = _cli_errors(capsys, ["sweep", str(p), "--out", str(tmp_path / "o"), "--quiet"])
    assert rc == 2 and lines == [f"subcontact: error: {ln}" for ln in problems]


@pytest.mark.parametrize("body, key", [
    (f'samples = 2\n[montecarlo]\n"wall.P" = {{ dist = "uniform", low = 1.0, high = {BIG} }}\n',
     "montecarlo.wall.P.high"),
    (f'samples = 2\n[montecarlo]\n"wall.P" = {{ dist = "normal", mean = {BIG}, std = 1.0 }}\n',
     "montecarlo.wall.P.mean"),
    (f'samples = {BIG}\n[montecarlo]\n"wall.P" = {{ dist = "relative", pct = 10 }}\n', "sweep.samples"),
    (f'seed = {BIG}\nsamples = 2\n[montecarlo]\n"wall.P" = {{ dist = "relative", pct = 10 }}\n', "sweep.seed"),
    (f'[grid]\n"wall.P" = [1e6, {BIG}]\n', "grid.wall.P"),
    (f'[grid]\n"wall.P" = [1e6]\n[outputs]\nforce_tolerance = {BIG}\n', "outputs.force_tolerance"),
    (f'[grid]\n"wall.P" = [1e6]\n[outputs]\ntimeseries = true\ntimeseries_interval = {BIG}\n',
     "outputs.timeseries_interval"),
    ('[grid]\n"wall.P" = [1e6, inf]\n', "grid.wall.P"),
], ids=["uniform-high", "normal-mean", "samples", "seed", "grid-value", "tolerance", "interval", "grid-inf"])
def test_a_sweep_file_has_the_overflow_guards_of_a_scenario_file(tmp_path, body, key):
    """An integer of 401 digits (or inf) anywhere a sweep takes a number: one SweepError naming the key
    (the sweep's reader had no overflow guard: OverflowError from math.isfinite or float())."""
    p = _sweep(tmp_path, body)
    with pytest.raises(SweepError) as exc:
        load_sweep(p)
    assert len(exc.value.problems) == 1, exc.value.problems
    assert exc.value.problems[0].startswith(f"{p}: {key}: "), exc.value.problems[0]
    assert "finite" in exc.value.problems[0] or "digits" in exc.value.problems[0]


def test_the_same_guard_in_both_readers():
    """One Reader: the scenario's and the sweep's numbers refuse the same values with the same words."""
    for error in (ScenarioError, SweepError):
        rd = Reader("f.toml", error=error)
        for value, words in ((int(BIG), "integer of 401 digits"), (float("inf"), "must be finite"),
                             (True, "must be a number"), ("1", "must be a number")):
            with pytest.raises(error, match=words):
                rd.number({"k": value}, "k", "t")
        with pytest.raises(error, match="must be > 0"):
            rd.number({"k": 0.0}, "k", "t", positive=True)
    assert issubclass(ScenarioError, InputError) and issubclass(SweepError, InputError)


def test_reading_a_scenario_with_mathtext_imports_no_matplotlib(tmp_path):
    """Validating a scenario (here with a mathtext label and description) leaves matplotlib unimported;
    the mathtext is checked by check_figure_texts, which the entry points drawing figures call."""
    p = _variant(tmp_path, (r'^controller = "pd"', "controller = \"pd\"\nlabel = '$\\lambda_d$ PD'"),
                 (r"^description = .*$", "description = 'force $\\lambda$ tracking'"))
    code = ("import sys\nfrom subcontact.scenario import load_scenario\n"
            f"s = load_scenario({str(p)!r})\nassert s.runs[1].label == '$\\\\lambda_d$ PD'\n"
            "print('matplotlib' in sys.modules, [m for m in sys.modules if m.startswith('matplotlib')][:3])\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("False"), out.stdout


def test_invalid_mathtext_is_still_refused_before_a_run(tmp_path):
    from subcontact.scenario import check_figure_texts
    p = _variant(tmp_path, (r'^controller = "pd"', "controller = \"pd\"\nlabel = '$\\frac{1$'"),
                 (r"^description = .*$", "description = 'force $\\lambda_{d$ tracking'"))
    scen = load_scenario(p)
    with pytest.raises(ScenarioError) as exc:
        check_figure_texts(scen)
    assert [ln.split(": ")[1] for ln in exc.value.problems] == ["scenario.description", "runs[1].label"]
    assert all("mathtext" in ln for ln in exc.value.problems)


SSV = """<?xml version="1.0" encoding="UTF-8"?>
<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" version="1.0" name="p">
  <ssv:Parameters>
    <ssv:Parameter name="q0.theta"><ssv:Real value="0.087" unit="rad"/></ssv:Parameter>
    <ssv:Parameter name="wall.P"><ssv:Real value="nan"/></ssv:Parameter>
    <ssv:Parameter name="wall.D"><ssv:Real value="1e400"/></ssv:Parameter>
    <ssv:Parameter name="current.seed"><ssv:Integer value="7"/></ssv:Parameter>
    <ssv:Parameter name="force.enabled"><ssv:Boolean value="maybe"/></ssv:Parameter>
  </ssv:Parameters>
</ssv:ParameterSet>
"""


def test_ssp_parameter_values_are_read_with_the_same_guards_every_problem_named():
    """An SSV parameter set read by the one reader: a NaN and an overflowing Real are refused (they were
    taken as NaN and inf), every bad parameter is listed with the archive, the member and its name."""
    from lxml import etree

    from subcontact.ssp import SspError, ssv_values
    root = etree.fromstring(SSV.encode())
    with pytest.raises(SspError) as exc:
        ssv_values(root, "resources/plant.ssv", Path("loop.ssp"))
    problems = exc.value.problems
    assert [ln.split(": ")[2] for ln in problems] == ["parameter 'wall.P'", "parameter 'wall.D'",
                                                     "parameter 'force.enabled'"], problems
    assert all(ln.startswith("loop.ssp: resources/plant.ssv: parameter '") for ln in problems)
    assert "not a finite number" in problems[0] and "not a finite number" in problems[1]
    assert "does not parse" in problems[2]
    good = etree.fromstring(SSV.replace('"nan"', '"1.5"').replace('"1e400"', '"2"').replace('"maybe"', '"true"')
                            .encode())
    assert ssv_values(good, "resources/plant.ssv", Path("loop.ssp")) == {
        "q0.theta": (0.087, "rad"), "wall.P": (1.5, None), "wall.D": (2.0, None), "current.seed": (7, None),
        "force.enabled": (True, None)}


def test_the_errors_of_the_input_packages_derive_from_subcontact_error():
    """Every exception class of the reader, scenario, sweep and SSP packages (and of core.reference, whose
    error had the name ReferenceError_) derives from SubcontactError, which the CLI maps to exit 2."""
    import importlib
    import inspect
    import pkgutil

    import subcontact.core.reference as reference
    import subcontact.scenario
    import subcontact.ssp
    import subcontact.sweep
    from subcontact.core.errors import SubcontactError
    names = ["subcontact.reader", "subcontact.core.reference"]
    for pkg in (subcontact.scenario, subcontact.sweep, subcontact.ssp):
        names += [f"{pkg.__name__}.{m.name}" for m in pkgutil.iter_modules(pkg.__path__)]
    found = []
    for name in names:
        for _, cls in inspect.getmembers(importlib.import_module(name), inspect.isclass):
            if issubclass(cls, Exception) and cls.__module__ == name:
                found.append(cls.__name__)
                assert issubclass(cls, SubcontactError), (name, cls)
    assert {"InputError", "ScenarioError", "SweepError", "SspError", "ProfileError"} <= set(found), found
    assert not hasattr(reference, "ReferenceError_")
