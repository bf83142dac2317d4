"""Reading results back (`subcontact.load_results`, `plot`, `compare`) and the API's errors: a truncated,
header-only or text-valued CSV, damaged metadata or summary, a run name that leaves the directory, a
damaged marker: each a ResultsReadError (or exit 2) naming the file, never a wrong table or a bare
AttributeError / KeyError / TypeError; every error of ours is a ``subcontact.SubcontactError``.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

import subcontact
from cli_helpers import one_line, run_cli
from subcontact import cli
from subcontact.results import MARKER, ResultsReadError

REPO = Path(__file__).resolve().parents[1]
SETPOINT = REPO / "scenarios" / "paper_setpoint.toml"
STOP = 0.01          # 200 steps of 5e-5 s, decimation 20: 11 rows per run


@pytest.fixture(scope="module")
def good(fmus, tmp_path_factory):
    out = tmp_path_factory.mktemp("good") / "res"
    rc = cli.main(["run", str(SETPOINT), "--stop", str(STOP), "--out", str(out), "--quiet", "--no-figures",
                   "--fmus", str(fmus)])
    assert rc == 0
    return out


@pytest.fixture
def res(good, tmp_path):
    return Path(shutil.copytree(good, tmp_path / "res"))


def _json(p: Path, f):
    obj = json.loads(p.read_text())
    obj = f(obj) or obj
    p.write_text(json.dumps(obj))


def test_the_good_directory_reads_back_exactly(good):
    back = subcontact.load_results(good)
    raw = np.loadtxt(good / "pd.csv", delimiter=",", skiprows=1)
    assert raw.shape[0] == 11 == len(back["pd"].data)                 # 0.01 s / (20 x 5e-5 s) + 1
    assert np.array_equal(back["pd"].data.to_numpy(), raw[:, 1:]) and np.array_equal(back["pd"].data.index, raw[:, 0])
    # the 17 significant digits written parse back to the same doubles (float() is correctly rounded)
    first = (good / "pd.csv").read_text().splitlines()[3].split(",")
    assert [float(x) for x in first] == [back["pd"].data.index[2]] + list(back["pd"].data.iloc[2])


def _truncate_rows(d, keep):
    lines = (d / "pd.csv").read_text().splitlines(True)
    (d / "pd.csv").write_text("".join(lines[: 1 + keep]))


DAMAGES = {
    # CSV
    "truncated to 6 of 11 rows": (lambda d: _truncate_rows(d, 6), ["pd.csv", "6 rows", "11 samples"]),
    "header only": (lambda d: _truncate_rows(d, 0), ["pd.csv", "0 rows", "11 samples"]),
    "text values": (lambda d: (d / "pd.csv").write_text((d / "pd.csv").read_text().replace("0,", "abc,", 3)),
                    ["pd.csv", "not a table of numbers"]),
    "a row cut in the middle": (lambda d: (d / "pd.csv").write_bytes((d / "pd.csv").read_bytes()[:-40]),
                                ["pd.csv"]),
    "a last row replaced by an earlier one": (
        lambda d: (d / "pd.csv").write_text("".join((d / "pd.csv").read_text().splitlines(True)[:-1]
                                                    + [(d / "pd.csv").read_text().splitlines(True)[5]])),
        ["pd.csv", "not increasing"]),
    "empty header": (lambda d: (d / "pd.csv").write_text("\n"), ["pd.csv", "header"]),
    # metadata
    "metadata a list": (lambda d: (d / "metadata.json").write_text("[1, 2]"), ["metadata.json", "JSON list"]),
    "scenario a string": (lambda d: _json(d / "metadata.json", lambda m: m.__setitem__("scenario", "x")),
                          ["metadata.json", "scenario.runs"]),
    "runs of strings": (lambda d: _json(d / "metadata.json", lambda m: m["scenario"].__setitem__("runs", ["pd"])),
                        ["metadata.json", "scenario.runs"]),
    "run name ../../x": (lambda d: _json(d / "metadata.json",
                                         lambda m: m["scenario"]["runs"][1].__setitem__("name", "../../x")),
                         ["metadata.json", "'../../x'", "not a run name"]),
    "run name a number": (lambda d: _json(d / "metadata.json",
                                          lambda m: m["scenario"]["runs"][0].__setitem__("name", 7)),
                          ["metadata.json", "not a run name"]),
    "units a list": (lambda d: _json(d / "metadata.json", lambda m: m.__setitem__("units", [1])),
                     ["metadata.json", "units"]),
    "stop_used text": (lambda d: _json(d / "metadata.json", lambda m: m.__setitem__("stop_used", "0.01")),
                       ["metadata.json", "stop_used"]),
    "metadata not JSON": (lambda d: (d / "metadata.json").write_text("{"), ["metadata.json", "not valid JSON"]),
    # summary
    "summary a number": (lambda d: (d / "summary.json").write_text("3"), ["summary.json", "JSON int"]),
    "summary without the run": (lambda d: _json(d / "summary.json", lambda s: s.pop("pd") and None),
                                ["summary.json", "'pd'"]),
    "summary entry a list": (lambda d: _json(d / "summary.json", lambda s: s.__setitem__("pd", [])),
                             ["summary.json", "'pd'"]),
    "samples text": (lambda d: _json(d / "summary.json", lambda s: s["pd"].__setitem__("samples", "11")),
                     ["summary.json", "samples"]),
    "a completed run that stops early": (lambda d: _json(d / "metadata.json", lambda m: m.__setitem__("stop_used", 0.02)),
                                         ["pd.csv", "stop_used"]),
}


@pytest.mark.parametrize("damage", list(DAMAGES))
def test_load_results_refuses_damaged_results(res, damage):
    make, words = DAMAGES[damage]
    make(res)
    with pytest.raises(ResultsReadError) as info:
        subcontact.load_results(res)
    msg = str(info.value)
    assert isinstance(info.value, subcontact.SubcontactError) and isinstance(info.value, ValueError)
    for w in words:
        assert w in msg, (damage, w, msg)


@pytest.mark.parametrize("damage", ["truncated to 6 of 11 rows", "run name ../../x", "summary entry a list"])
def test_plot_and_compare_refuse_them_too(res, tmp_path, capsys, damage):
    DAMAGES[damage][0](res)
    rc, _, err = run_cli(capsys, ["plot", str(res)])
    assert rc == 2 and str(res) in one_line(err)
    rc, _, err = run_cli(capsys, ["compare", str(res), "--out", str(tmp_path / "c.png")])
    assert rc == 2 and str(res) in one_line(err)
    assert not (tmp_path / "c.png").exists()


def test_a_run_name_outside_the_directory_is_never_read(res, tmp_path):
    """A CSV two levels up with the right shape: load_results must not return it as run '../../x'."""
    shutil.copyfile(res / "pd.csv", tmp_path.parent / "x.csv")
    try:
        _json(res / "metadata.json", lambda m: m["scenario"]["runs"][1].__setitem__("name", "../../x"))
        _json(res / "summary.json", lambda s: s.__setitem__("../../x", s["pd"]))
        with pytest.raises(ResultsReadError, match="not a run name"):
            subcontact.load_results(res)
    finally:
        (tmp_path.parent / "x.csv").unlink()


def test_a_missing_directory_is_still_a_file_not_found_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="not a results directory") as info:
        subcontact.load_results(tmp_path / "nowhere")
    assert isinstance(info.value, subcontact.SubcontactError)
    with pytest.raises(FileNotFoundError, match=r"summary\.json missing"):
        (tmp_path / "metadata.json").write_text("{}")
        subcontact.load_results(tmp_path)


@pytest.mark.parametrize("marker", ["[1, 2]", '"files"', "3", "null", '{"format": 1, "files": "pd.csv"}', "{"])
def test_a_marker_that_is_not_an_object_is_refused_by_name(res, capsys, fmus, marker):
    (res / MARKER).write_text(marker)
    before = {p.name: p.read_bytes() for p in res.iterdir()}
    rc, _, err = run_cli(capsys, ["run", str(SETPOINT), "--stop", str(STOP), "--out", str(res), "--quiet",
                                  "--no-figures", "--fmus", str(fmus)])
    line = one_line(err)
    assert rc == 2 and MARKER in line and str(res) in line, line
    assert {p.name: p.read_bytes() for p in res.iterdir()} == before
    rc, _, err = run_cli(capsys, ["plot", str(res)])
    assert rc == 2 and MARKER in one_line(err)


# ------------------------------------------------------------------------------------------------
# the API's arguments and its exception base

@pytest.mark.parametrize("stop, words", [("0.01", "must be a number"), (True, "must be a number"),
                                         ([0.01], "must be a number"), (float("nan"), "must be in"),
                                         (0.0100001, "whole number")])
def test_run_stop_is_checked(stop, words):
    with pytest.raises(subcontact.ScenarioError, match=words):
        subcontact.run("paper_setpoint", stop=stop)


def test_every_error_of_ours_is_a_subcontact_error_and_keeps_its_base():
    from subcontact.core.textfile import InputFileError
    from subcontact.runner import FMUError
    from subcontact.ssp import SspError
    from subcontact.sweep import SweepError
    from subcontact.userfmu import UserFmuError
    bases = {subcontact.ScenarioError: ValueError, subcontact.InvalidSystem: ValueError,
             subcontact.MasterError: RuntimeError, FMUError: ValueError, SweepError: ValueError,
             UserFmuError: ValueError, SspError: ValueError, InputFileError: ValueError,
             subcontact.ResultsReadError: ValueError, subcontact.ResultsDirError: Exception}
    for cls, base in bases.items():
        assert issubclass(cls, subcontact.SubcontactError) and issubclass(cls, base), cls
    assert "SubcontactError" in subcontact.__all__
    with pytest.raises(subcontact.SubcontactError):
        subcontact.load("paper_setpoint", overrides={"experiment.step": "x"})
