"""The command line's habits: a diverged run's reason once, `run --run NAME`, `run --mat` (MATLAB files read
back with scipy.io.loadmat against the CSV), help for every positional argument, messages that point at the
option that does what the user asked (`--set experiment.stop`, a dict override named as such)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from subcontact import cli
from cli_helpers import one_line, run_cli

REPO = Path(__file__).resolve().parents[1]
SETPOINT = REPO / "scenarios" / "paper_setpoint.toml"
DIVERGED = "the simulation diverged in the step"


def _csv(p: Path):
    with open(p) as fh:
        header = fh.readline().strip().split(",")
    return header, np.loadtxt(p, delimiter=",", skiprows=1, ndmin=2)


def _cellstr(cell) -> list[str]:
    """A MATLAB cell array of strings as loadmat returns it (an object array of character arrays)."""
    return [str(np.ravel(c)[0]) if np.size(c) else "" for c in np.ravel(cell)]


def test_a_diverged_runs_reason_is_printed_once(tmp_path, capsys, fmus):
    # 2e-4 s is above the sampled force-loop bound 1.51e-4 s (docs/force_loop_bound.md): the run diverges
    out = tmp_path / "div"
    rc, stdout, err = run_cli(capsys, ["run", str(SETPOINT), "--set", "experiment.step=2e-4", "--set",
                                       "experiment.allow_unstable_step=true", "--run", "sliding_pd", "--stop", "0.1",
                                       "--out", str(out), "--fmus", str(fmus), "--no-figures"])
    assert rc == 0, err
    status = json.loads((out / "summary.json").read_text())["sliding_pd"]["status"]
    assert status.startswith("diverged at t = ") and DIVERGED in status    # summary.json keeps the reason
    t = status.split("diverged at t = ")[1].split(" s")[0]
    assert (stdout + err).count(DIVERGED) == 1, stdout + err
    assert f"! sliding_pd: diverged at t = {t} s" in stdout and f"diverged at t = {t} s; keeping" in err


def test_run_one_entry_by_name(tmp_path, capsys, fmus):
    out = tmp_path / "pd_only"
    rc, stdout, err = run_cli(capsys, ["run", str(SETPOINT), "--run", "pd", "--stop", "0.01", "--out", str(out),
                                       "--fmus", str(fmus), "--no-figures", "--quiet"])
    assert rc == 0, err
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == \
        ["metadata.json", "pd.csv", "summary.json"]
    meta = json.loads((out / "metadata.json").read_text())
    assert [r["name"] for r in meta["scenario"]["runs"]] == ["pd"]
    assert meta["scenario"]["runs"][0]["controller"] == "pd" and meta["scenario"]["overrides"] == []
    # the same samples as the pd run of the whole scenario
    both = tmp_path / "both"
    assert run_cli(capsys, ["run", str(SETPOINT), "--stop", "0.01", "--out", str(both), "--fmus", str(fmus),
                            "--no-figures", "--quiet"])[0] == 0
    assert (out / "pd.csv").read_bytes() == (both / "pd.csv").read_bytes()


def test_run_an_unknown_entry_lists_the_runs(tmp_path, capsys):
    rc, _, err = run_cli(capsys, ["run", str(SETPOINT), "--run", "sliding", "--out", str(tmp_path / "x")])
    assert rc == 2
    assert "--run 'sliding': no such run" in one_line(err) and "runs: sliding_pd, pd" in err
    assert not (tmp_path / "x").exists()


def test_mat_files_hold_the_csv(tmp_path, capsys, fmus):
    from scipy.io import loadmat
    out = tmp_path / "res"
    rc, stdout, err = run_cli(capsys, ["run", str(SETPOINT), "--stop", "0.05", "--out", str(out), "--fmus",
                                       str(fmus), "--no-figures", "--quiet", "--mat"])
    assert rc == 0, err
    units = json.loads((out / "metadata.json").read_text())["units"]
    for run in ("sliding_pd", "pd"):
        header, data = _csv(out / f"{run}.csv")
        m = loadmat(out / f"{run}.mat")
        assert _cellstr(m["columns"]) == header
        names = _cellstr(m["variables"])
        assert names[:3] == ["time", "q_x", "q_y"] and "lambda" in names and "u_X" in names
        assert _cellstr(m["units"]) == [units.get(c, "") for c in header]
        for i, n in enumerate(names):
            assert m[n].shape == (len(data), 1)
            np.testing.assert_array_equal(m[n][:, 0], data[:, i])   # the CSV's 17 digits are the doubles
    marker = json.loads((out / ".subcontact-results").read_text())["files"]
    assert "sliding_pd.mat" in marker and "pd.mat" in marker
    # a later run without --mat removes our .mat files with the old set (never a stale MATLAB file)
    assert run_cli(capsys, ["run", str(SETPOINT), "--stop", "0.01", "--out", str(out), "--fmus", str(fmus),
                            "--no-figures", "--quiet"])[0] == 0
    assert not (out / "pd.mat").exists()


def test_every_positional_argument_has_help():
    import argparse
    p = cli.build_parser()
    sub = next(a for a in p._actions if isinstance(a, argparse._SubParsersAction))
    missing = [f"{name} {a.dest}" for name, sp in sub.choices.items() for a in sp._actions
               if not a.option_strings and not a.help]
    assert missing == []


def test_build_help_names_every_fmu(capsys):
    from subcontact.build import FMUS
    rc, out, _ = run_cli(capsys, ["--help"])
    line = next(ln for ln in out.splitlines() if ln.strip().startswith("build "))
    assert "four" not in line
    with pytest.raises(SystemExit):
        cli.main(["build", "--help"])
    text = capsys.readouterr().out
    assert "subcontact list" in text
    rc, out, _ = run_cli(capsys, ["list"])
    assert all(f"  {d.model} (" in out for d in FMUS) and len(FMUS) == 7


def test_stop_beyond_the_scenario_points_at_experiment_stop(capsys):
    rc, _, err = run_cli(capsys, ["run", str(SETPOINT), "--stop", "100"])
    line = one_line(err)
    assert rc == 2 and "--stop 100 must be in (0, 5]" in line and "--set experiment.stop=100" in line


def test_crosscheck_of_an_ssp_takes_the_scenario_its_message_names(tmp_path, capsys, fmus):
    """An SSP without a step: the message asks for a --scenario file, which crosscheck accepts."""
    import zipfile
    ssp = tmp_path / "loop.ssp"
    assert run_cli(capsys, ["export-ssp", str(SETPOINT), str(ssp), "--fmus", str(fmus)])[0] == 0
    nostep = tmp_path / "nostep.ssp"
    with zipfile.ZipFile(ssp) as zin, zipfile.ZipFile(nostep, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item)
            if item.filename == "SystemStructure.ssd":
                import re
                data = re.sub(rb"<ssd:DefaultExperiment.*?</ssd:DefaultExperiment>", b"", data, flags=re.S)
            zout.writestr(item, data)
    rc, _, err = run_cli(capsys, ["crosscheck", str(nostep), "--tools", "fmpy", "--fmus", str(fmus)])
    assert rc == 2 and "--scenario file" in one_line(err)
    rc, out, err = run_cli(capsys, ["crosscheck", str(nostep), "--scenario", str(SETPOINT), "--stop", "0.01",
                                    "--tools", "fmpy", "--fmus", str(fmus), "--out", str(tmp_path / "cc.json")])
    assert "unrecognized arguments" not in err and "--scenario is for running" not in err, err
    assert (rc, (tmp_path / "cc.json").is_file()) == (0, True), err


def test_api_errors_name_the_dict_entry_not_a_set_option():
    import subcontact
    from subcontact.scenario import ScenarioError
    with pytest.raises(ScenarioError) as exc:
        subcontact.load("paper_setpoint", {"experiment.stepp": 1e-4})
    msg = str(exc.value)
    assert msg.startswith("overrides['experiment.stepp'] = 0.0001: experiment.stepp: unknown key") and "--set" not in msg
    with pytest.raises(ScenarioError, match=r"^overrides\['vehicle.overrides.mass'\] = -5.0 \(scenario"):
        subcontact.load("paper_setpoint", {"vehicle.overrides.mass": -5.0})
    with pytest.raises(ScenarioError, match=r"overrides=\{'experiment.stop': 100\}"):
        subcontact.run("paper_setpoint", stop=100)
    # the command line still names its --set
    from subcontact.scenario import load_scenario
    with pytest.raises(ScenarioError, match=r"^--set experiment.stepp=1: experiment.stepp: unknown key"):
        load_scenario(SETPOINT, overrides=["experiment.stepp=1"])


def test_plot_names_every_figure_it_wrote(tmp_path, capsys, fmus):
    out = tmp_path / "res"
    assert run_cli(capsys, ["run", str(SETPOINT), "--stop", "0.01", "--out", str(out), "--fmus", str(fmus),
                            "--no-figures", "--quiet"])[0] == 0
    assert not list(out.glob("fig*.png"))
    rc, stdout, err = run_cli(capsys, ["plot", str(out)])
    assert rc == 0, err
    figs = sorted(out.glob("fig*.png"))
    assert len(figs) == 5 and stdout.split() == [str(p) for p in figs]
