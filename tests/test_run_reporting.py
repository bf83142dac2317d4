"""Honest results and clean exits: the last sample always recorded,
unstable and diverged runs flagged in the table, summary.json and the exit status, the other
subcommands' bad outputs, temporary files removed on SIGTERM, and the real cause of an OSError.
"""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys
import threading
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from subcontact import cli, pipeline, provenance, runner
from subcontact.scenario import load_scenario
from cli_helpers import one_line, run_cli

REPO = Path(__file__).resolve().parents[1]
PY = sys.executable
SETPOINT = REPO / "scenarios" / "paper_setpoint.toml"
BASE = SETPOINT.read_text()


def scenario(tmp_path, text, name="s.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def csv(p: Path) -> dict:
    with open(p) as fh:
        header = fh.readline().strip().split(",")
    data = np.loadtxt(p, delimiter=",", skiprows=1, ndmin=2)
    return {c: data[:, i] for i, c in enumerate(header)}


# -- 8: the last sample is always recorded -------------------------------------------------------------

@pytest.mark.parametrize("decimation, stop, times", [
    ("decimation = 1000000000000", "0.01", [0.0, 0.01]),                 # one row, the initial one, before
    ("decimation = 60", "0.0103", [0.0, 0.003, 0.006, 0.009, 0.0103]),  # 206 steps, 60 does not divide them
    ("record_interval = 0.004", "0.01", [0.0, 0.004, 0.008, 0.01]),      # decimation in time
])
def test_the_final_sample_is_recorded_and_summarized(tmp_path, capsys, fmus, decimation, stop, times):
    p = scenario(tmp_path, BASE.replace("decimation = 20 ", decimation + " "))
    out = tmp_path / "out"
    rc, _, err = run_cli(capsys, ["run", str(p), "--stop", stop, "--out", str(out), "--quiet", "--no-figures",
                                  "--fmus", str(fmus)])
    assert rc == 0, err
    summary = json.loads((out / "summary.json").read_text())
    for run in ("sliding_pd", "pd"):
        c = csv(out / f"{run}.csv")
        assert c["time"].tolist() == pytest.approx(times, abs=1e-12)
        # "final" is at stop, not at the last multiple of the decimation
        assert summary[run]["final_error"]["lambda"] == c["lambda"][-1] - c["lambda_d"][-1]
        assert summary[run]["final_error"]["q.z"] == c["q.z"][-1] - c["q_d.z"][-1]
        assert summary[run]["samples"] == len(times)


def test_the_last_row_equals_the_undecimated_runs_last_row(tmp_path, capsys, fmus):
    """Independent check: the last row of a decimated run is the last row of the run with decimation 1."""
    rows = {}
    for dec in (1, 7):
        p = scenario(tmp_path, BASE.replace("decimation = 20 ", f"decimation = {dec} "), f"d{dec}.toml")
        out = tmp_path / f"out{dec}"
        rc, _, err = run_cli(capsys, ["run", str(p), "--stop", "0.005", "--out", str(out), "--quiet", "--no-figures",
                                      "--fmus", str(fmus)])
        assert rc == 0, err
        rows[dec] = np.loadtxt(out / "sliding_pd.csv", delimiter=",", skiprows=1)
    assert len(rows[1]) == 101 and len(rows[7]) == 100 // 7 + 2
    assert rows[7][-1].tolist() == rows[1][-1].tolist()
    assert rows[7][:-1].tolist() == rows[1][::7].tolist()


@pytest.mark.parametrize("text, words", [
    ("record_interval = 0.00012", "whole multiple"),
    ("record_interval = 0.001\ndecimation = 20", "not both"),
    ("record_interval = -1.0", "must be > 0"),
])
def test_bad_record_interval(tmp_path, capsys, text, words):
    p = scenario(tmp_path, BASE.replace("decimation = 20 ", text + " "))
    rc, _, err = run_cli(capsys, ["run", str(p)])
    line = one_line(err)
    assert rc == 2 and "experiment.record_interval" in line and words in line


def test_record_interval_equals_its_decimation(tmp_path):
    a = load_scenario(scenario(tmp_path, BASE.replace("decimation = 20 ", "record_interval = 1e-3 ")))
    assert a.decimation == 20


# -- 10: unstable and diverged runs are flagged ------------------------------------------------------------

def _over_the_bound(tmp_path, allow: bool) -> Path:
    """h = 1.52e-4 s, just over the sliding PD's bound 1.51e-4 s: unstable, still finite at 0.304 s (it
    diverges at 0.437 s)."""
    text = BASE.replace("stop = 5.0", "stop = 0.304").replace("step = 5e-5 ", "step = 1.52e-4 ")
    text = text.replace("decimation = 20 ", f"decimation = 1\nallow_unstable_step = {str(allow).lower()} ")
    text = text.replace("transient = 0.5", "transient = 0.1").replace("figures = true", "figures = false")
    return scenario(tmp_path, text, "over.toml")


def test_an_unstable_finite_run_is_flagged(tmp_path, capsys, fmus):
    out = tmp_path / "over"
    rc, stdout, err = run_cli(capsys, ["run", str(_over_the_bound(tmp_path, True)), "--out", str(out), "--fmus",
                                       str(fmus)])
    assert rc == 0, err                       # the scenario asked for it
    summary = json.loads((out / "summary.json").read_text())
    st = summary["sliding_pd"]["status"]
    assert st.startswith("unstable: step 0.000152 s >= the force-loop bound"), st
    assert summary["pd"]["status"] == "completed"
    c = csv(out / "sliding_pd.csv")
    assert np.all(np.isfinite(c["lambda"]))
    assert "UNSTABLE" in stdout and "sliding_pd!" in stdout and "! sliding_pd: unstable" in stdout


def test_a_blown_up_force_is_unstable_whatever_the_bound_says(tmp_path):
    """assess() on a record whose lambda reaches -1.02e58 N (the issue's table) with an allowed step."""
    s = load_scenario(SETPOINT)
    cols = ["time", "lambda", "lambda_d"]
    t = np.linspace(0.0, 1.0, 101)
    lam = np.full_like(t, 170.0)
    lam[-1] = -1.02e58
    data = np.column_stack([t, lam, np.full_like(t, 170.0)])
    why = runner.assess(s, s.runs[0], {"transient": 0.5}, cols, data)
    assert why is not None and why.startswith("unstable: |lambda| reaches -1.02e+58".replace("-", "")) or "1.02e+58" in why
    lam[-1] = 300.0
    assert runner.assess(s, s.runs[0], {"transient": 0.5}, cols, np.column_stack([t, lam, np.full_like(t, 170.0)])) is None


def test_an_unstable_run_that_was_not_asked_for_exits_1_with_its_results(tmp_path, capsys, fmus, monkeypatch):
    monkeypatch.setattr(pipeline, "instability", lambda scen, run, *a: "injected" if run.name == "pd" else None)
    out = tmp_path / "res"
    rc, stdout, err = run_cli(capsys, ["run", str(SETPOINT), "--stop", "0.01", "--out", str(out), "--fmus", str(fmus),
                                       "--no-figures"])
    assert rc == 1 and "pd: unstable: injected" in one_line(err)
    assert json.loads((out / "summary.json").read_text())["pd"]["status"] == "unstable: injected"
    assert "pd!" in stdout and "UNSTABLE" in stdout


def test_format_summary_marks_a_diverged_run_and_shows_no_nan():
    ok = {"final_error": {"lambda": 0.1, "q.z": 0.01, "q.theta": 0.0}, "max_abs_lambda_error_after_transient": 1.0,
          "settling_time_2pct": {}, "rms_error": {"q.z": 0.1}, "status": "completed",
          "performance": {"us_per_step": 30.0}}
    bad = {**ok, "status": "diverged at t = 0.25 s: non-finite values", "final_error":
           {"lambda": -1.02e58, "q.z": float("nan"), "q.theta": float("nan")}, "performance": {"us_per_step": None}}
    table = runner.format_summary({"a": ok, "b": bad})
    lines = table.splitlines()
    assert "status" in lines[0]
    assert lines[2].split()[:2] == ["b!", "DIVERGED"] and "-1.02e+58" in lines[2] and "nan" not in lines[2]
    # the reason was printed when the FMU logged it (and summary.json keeps it): the table names the time only
    assert lines[-1] == "! b: diverged at t = 0.25 s (reason: the FMU's message above; summary.json)"


# -- 13: other subcommands' outputs -----------------------------------------------------------------------

def test_export_ssp_to_an_existing_directory(tmp_path, capsys, fmus):
    d = tmp_path / "x.ssp"
    d.mkdir()
    rc, _, err = run_cli(capsys, ["export-ssp", str(SETPOINT), str(d), "--fmus", str(fmus)])
    assert rc == 2 and "is a directory" in one_line(err)
    assert list(tmp_path.iterdir()) == [d] and list(d.iterdir()) == []


def test_export_ssp_failure_leaves_no_part_file(tmp_path, capsys, fmus, monkeypatch):
    from subcontact import ssp
    import subcontact.ssp.export  # noqa: F401  (the module that writes the archive)

    def fail(*a, **kw):
        raise OSError(errno.ENOSPC, "No space left on device (injected)")

    monkeypatch.setattr(ssp.export, "_write_archive", fail)
    rc, _, err = run_cli(capsys, ["export-ssp", str(SETPOINT), str(tmp_path / "a.ssp"), "--fmus", str(fmus)])
    assert rc == 2 and "injected" in one_line(err)
    assert list(tmp_path.iterdir()) == []


def test_crosscheck_out_that_is_a_directory_is_refused_before_running(tmp_path, capsys):
    rc, _, err = run_cli(capsys, ["crosscheck", str(SETPOINT), "--out", str(tmp_path), "--stop", "0.001"])
    assert rc == 2 and str(tmp_path) in one_line(err) and "is a directory" in err


def test_crosscheck_export_into_a_file(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("mine")
    rc, _, err = run_cli(capsys, ["crosscheck-export", str(f)])
    assert rc == 2 and str(f) in one_line(err) and f.read_text() == "mine"


def test_build_out_an_existing_file(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("mine")
    rc, _, err = run_cli(capsys, ["build", "--out", str(f)])
    assert rc == 2 and str(f) in one_line(err) and f.read_text() == "mine"


@pytest.fixture(scope="module")
def good_results(fmus, tmp_path_factory):
    out = tmp_path_factory.mktemp("good") / "res"
    rc = cli.main(["run", str(SETPOINT), "--stop", "0.01", "--out", str(out), "--quiet", "--no-figures",
                   "--fmus", str(fmus)])
    assert rc == 0
    return out


def _damage_meta(d: Path, f):
    meta = json.loads((d / "metadata.json").read_text())
    f(meta)
    (d / "metadata.json").write_text(json.dumps(meta))


@pytest.mark.parametrize("damage", ["truncated_csv", "text_csv", "no_csv", "runs_not_list", "label_not_text",
                                    "missing_column", "nested", "csv_is_dir", "meta_is_fifo"])
def test_plot_on_damaged_results(tmp_path, capsys, good_results, damage):
    import shutil
    d = Path(shutil.copytree(good_results, tmp_path / "res"))
    if damage == "truncated_csv":
        b = (d / "pd.csv").read_bytes()
        (d / "pd.csv").write_bytes(b[: len(b) // 2])
    elif damage == "text_csv":
        (d / "pd.csv").write_text("time,lambda\nabc,def\n")
    elif damage == "no_csv":
        (d / "pd.csv").unlink()
    elif damage == "runs_not_list":
        _damage_meta(d, lambda m: m["scenario"].__setitem__("runs", 5))
    elif damage == "label_not_text":
        _damage_meta(d, lambda m: m["scenario"]["runs"][0].__setitem__("label", {"a": [1]}))
    elif damage == "missing_column":
        c = (d / "pd.csv").read_text().replace("q.theta,", "q.tilt,", 1)
        (d / "pd.csv").write_text(c)
    elif damage == "nested":
        (d / "metadata.json").write_text("[" * 100000 + "]" * 100000)
    elif damage == "csv_is_dir":
        (d / "pd.csv").unlink()
        (d / "pd.csv").mkdir()
    else:
        (d / "metadata.json").unlink()
        os.mkfifo(d / "metadata.json")
    rc, _, err = run_cli(capsys, ["plot", str(d)])
    assert rc == 2 and str(d) in one_line(err)


# -- 14: SIGTERM leaves nothing behind ---------------------------------------------------------------------

@pytest.mark.parametrize("loop", ["compiled", "python"])
def test_sigterm_removes_the_stage_and_the_extracted_fmus(tmp_path, fmus, loop):
    """With the compiled step loop (the default) and with the Python loop (SUBCONTACT_COMPILED_LOOP=0)."""
    tmpdir = tmp_path / "tmpdir"
    tmpdir.mkdir()
    out = tmp_path / "res"
    env = {k: v for k, v in os.environ.items() if k not in ("SUBCONTACT_COMPILED_LOOP", "SUBCONTACT_PYTHON_LOOP")}
    if loop == "python":
        env["SUBCONTACT_COMPILED_LOOP"] = "0"
    p = subprocess.Popen([PY, "-m", "subcontact", "run", str(SETPOINT), "--out", str(out), "--fmus", str(fmus)],
                         cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env={**env, "TMPDIR": str(tmpdir)})
    err = bytearray()
    th = threading.Thread(target=lambda: [err.extend(c) for c in iter(lambda: p.stderr.read1(4096), b"")], daemon=True)
    th.start()
    t0 = time.monotonic()
    while b"step/s" not in err and p.poll() is None and time.monotonic() - t0 < 60:   # stepping
        time.sleep(0.05)
    assert p.poll() is None, err.decode(errors="replace")
    assert list(tmpdir.iterdir()), "the run extracted no FMU into TMPDIR; the test is void"
    assert [q for q in tmp_path.iterdir() if ".partial-" in q.name], "no stage seen; the test is void"
    p.send_signal(signal.SIGTERM)
    p.wait(timeout=60)
    th.join(timeout=10)
    text = err.decode(errors="replace")
    assert p.returncode == 143, text[-800:]
    assert "Traceback" not in text and "terminated (SIGTERM)" in text
    assert not list(tmpdir.iterdir()), sorted(q.name for q in tmpdir.iterdir())
    assert not [q.name for q in tmp_path.iterdir() if ".partial-" in q.name]
    assert not out.exists()


# -- 15: the real cause ---------------------------------------------------------------------------------------

def test_an_oserror_during_a_run_names_its_file(tmp_path, capsys, fmus, monkeypatch):
    """An OSError unrelated to --out (here: reading an FMU for its hash) was reported as 'cannot write
    the results to OUT'."""
    def broken(path):
        raise OSError(errno.EIO, "Input/output error", str(path))

    monkeypatch.setattr(provenance, "sha256_of", broken)
    rc, _, err = run_cli(capsys, ["run", str(SETPOINT), "--stop", "0.001", "--out", str(tmp_path / "o"), "--quiet",
                                  "--no-figures", "--fmus", str(fmus)])
    line = one_line(err)
    assert rc == 2 and ".fmu: Input/output error" in line and "cannot write the results" not in line


def test_fmu_path_that_is_a_directory_is_named(tmp_path, capsys, fmus):
    import shutil
    d = Path(shutil.copytree(fmus, tmp_path / "f"))
    (d / "SubmarinePlant.fmu").unlink()
    (d / "SubmarinePlant.fmu").mkdir()
    rc, _, err = run_cli(capsys, ["run", str(SETPOINT), "--stop", "0.001", "--out", str(tmp_path / "o"), "--fmus", str(d)])
    assert rc == 2 and "SubmarinePlant.fmu: is a directory" in one_line(err)


def test_a_writable_out_whose_parent_is_not_writable(tmp_path, capsys, fmus, monkeypatch):
    """The results go in (file by file, see subcontact.results) instead of being refused."""
    from subcontact import results
    out = tmp_path / "res"
    out.mkdir()
    real_access = os.access
    monkeypatch.setattr(results.os, "access", lambda p, m: False if Path(p) == tmp_path else real_access(p, m))
    rc, _, err = run_cli(capsys, ["run", str(SETPOINT), "--stop", "0.001", "--out", str(out), "--quiet",
                                  "--no-figures", "--fmus", str(fmus)])
    assert rc == 0, err
    assert {"pd.csv", "sliding_pd.csv", "summary.json", "metadata.json"} <= {p.name for p in out.iterdir()}
    assert not [p for p in tmp_path.iterdir() if p.name != "res"]      # nothing written beside it
