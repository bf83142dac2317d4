"""A run whose FMU fails keeps the other runs' results (published with the failed run marked in
summary.json, the table and the exit status); the default results directory of an SSP archive is named
after the archive.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sysconfig
import zipfile
from pathlib import Path

import numpy as np
import pytest

import subcontact
from cli_helpers import one_line, run_cli
from subcontact import cli
from subcontact.results import read_marker
from test_plugin import _scenario_without_runs
from test_plugin_c import SRC, _model_description

REPO = Path(__file__).resolve().parents[1]
SETPOINT = REPO / "scenarios" / "paper_setpoint.toml"
FAIL_AT = 0.004          # the C controller's doStep fails from here on


@pytest.fixture(scope="module")
def failing_fmu(tmp_path_factory) -> Path:
    """tests/data_src/c_force_controller.c built with -DFAIL_AT_TIME: fmi2DoStep returns fmi2Error from
    t = 0.004 s on (a user's FMU that fails mid-run)."""
    import fmpy
    cc = shutil.which((sysconfig.get_config_var("CC") or "cc").split()[0]) or shutil.which("cc")
    assert cc is not None, "no C compiler found (cc)"
    d = tmp_path_factory.mktemp("failing")
    so = d / "CForceController.so"
    r = subprocess.run([cc, "-shared", "-fPIC", "-O2", "-std=c99", f"-DFAIL_AT_TIME={FAIL_AT!r}",
                        f"-I{Path(fmpy.__file__).parent / 'c-code'}", str(SRC), "-o", str(so), "-lm"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    fmu = d / "CForceController.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", _model_description())
        z.write(so, "binaries/linux64/CForceController.so")
    return fmu


def _scenario(tmp_path, fmu, runs=("pd", "bad")) -> Path:
    shutil.copyfile(fmu, tmp_path / "Failing.fmu")
    text = _scenario_without_runs()
    if "pd" in runs:
        text += '\n[[runs]]\nname = "pd"\ncontroller = "pd"\n'
    if "bad" in runs:
        text += '\n[[runs]]\nname = "bad"\ncontroller = { fmu = "Failing.fmu" }\n'
    p = tmp_path / "s.toml"
    p.write_text(text)
    return p


def _rows(p: Path) -> np.ndarray:
    return np.loadtxt(p, delimiter=",", skiprows=1, ndmin=2)


def test_a_failing_users_fmu_keeps_the_other_runs_results(tmp_path, capsys, fmus, failing_fmu):
    out = tmp_path / "res"
    argv = ["run", str(_scenario(tmp_path, failing_fmu)), "--stop", "0.01", "--out", str(out), "--fmus", str(fmus)]
    rc, stdout, err = run_cli(capsys, argv)
    line = one_line(err)
    assert rc == 1 and "bad: failed at t = 0.004 s" in line and "fmi2DoStep" in line, line
    summary = json.loads((out / "summary.json").read_text())
    assert summary["pd"]["status"] == "completed"
    # the master names the run, the instance and its FMU file
    assert summary["bad"]["status"].startswith(f"failed at t = 0.004 s: {tmp_path / 's.toml'}: run 'bad': "
                                               f"instance 'controller' ("), summary["bad"]["status"]
    # the completed run is exactly the run of the scenario without the failing one
    alone = tmp_path / "alone"
    rc2, _, err2 = run_cli(capsys, ["run", str(_scenario(tmp_path, failing_fmu, runs=("pd",))), "--stop", "0.01",
                                    "--out", str(alone), "--quiet", "--fmus", str(fmus)])
    assert rc2 == 0, err2
    assert (out / "pd.csv").read_bytes() == (alone / "pd.csv").read_bytes()
    # the failed run keeps the rows recorded before its failure: one per 1 ms (decimation 20 x 50 us) up to
    # the communication point where doStep failed
    bad = _rows(out / "bad.csv")
    assert bad[:, 0].tolist() == pytest.approx([0.0, 0.001, 0.002, 0.003, 0.004], abs=1e-12)
    assert summary["bad"]["samples"] == len(bad) == 5 and np.all(np.isfinite(bad))
    assert "bad!" in stdout and "FAILED" in stdout                    # marked in the table
    assert set(read_marker(out)) >= {"pd.csv", "bad.csv", "summary.json", "metadata.json"}
    back = subcontact.load_results(out)                             # a consistent directory
    assert len(back["bad"].data) == 5 and len(back["pd"].data) == 11


def test_when_every_run_fails_the_previous_results_stay(tmp_path, capsys, fmus, failing_fmu):
    out = tmp_path / "res"
    rc, _, err = run_cli(capsys, ["run", str(SETPOINT), "--stop", "0.01", "--out", str(out), "--quiet",
                                  "--no-figures", "--fmus", str(fmus)])
    assert rc == 0, err
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    rc, _, err = run_cli(capsys, ["run", str(_scenario(tmp_path, failing_fmu, runs=("bad",))), "--stop", "0.01",
                                  "--out", str(out), "--quiet", "--fmus", str(fmus)])
    assert rc == 1 and "fmi2DoStep" in one_line(err)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_the_api_raises_with_the_results_attached(tmp_path, fmus, failing_fmu):
    with pytest.raises(subcontact.MasterError, match="bad: failed at t = 0.004 s") as info:
        subcontact.run(_scenario(tmp_path, failing_fmu), out=tmp_path / "res", fmu_dir=fmus, stop=0.01)
    res = info.value.results
    assert res["pd"].summary["status"] == "completed" and len(res["pd"].data) == 11
    assert res["bad"].summary["status"].startswith("failed") and res["bad"].data.index[-1] == pytest.approx(FAIL_AT)
    assert (tmp_path / "res" / "pd.csv").is_file()


# ------------------------------------------------------------------------------------------------
# where results go by default, and what a run keeps

def test_an_ssp_runs_default_directory_is_named_after_the_archive(tmp_path, capsys, fmus, monkeypatch):
    monkeypatch.chdir(tmp_path)
    ssp = tmp_path / "loop.ssp"
    assert cli.main(["export-ssp", str(SETPOINT), str(ssp), "--fmus", str(fmus)]) == 0
    # `make run`'s results of the scenario the archive was exported from
    rc, _, err = run_cli(capsys, ["run", str(SETPOINT), "--stop", "0.01", "--quiet", "--no-figures", "--fmus",
                                  str(fmus)])
    assert rc == 0, err
    theirs = tmp_path / "results" / "paper_setpoint"
    before = {p.name: p.read_bytes() for p in theirs.iterdir()}
    assert "pd.csv" in before
    rc, stdout, err = run_cli(capsys, ["run", str(ssp), "--scenario", str(SETPOINT), "--stop", "0.01", "--quiet",
                                       "--no-figures", "--fmus", str(fmus)])
    assert rc == 0, err
    mine = tmp_path / "results" / "ssp" / "loop"
    assert (mine / "sliding_pd.csv").is_file() and str(mine) in stdout
    assert {p.name: p.read_bytes() for p in theirs.iterdir()} == before
    # the archive's run (its first, sliding_pd) with the scenario's settings: the scenario's numbers
    assert (mine / "sliding_pd.csv").read_bytes() == (theirs / "sliding_pd.csv").read_bytes()
