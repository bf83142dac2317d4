"""Single-run figures and summaries: the figures show the 170 N regulation at a scale
where it differs from 0 N (asserted on the axes), non-paper scenarios get no paper figure numbers, the
summary prints n/a for an undefined settling time, `subcontact compare` draws the expected lines, and
the small things a new user met (--set blamed, export-ssp's run, crosscheck.json, doubled names).

The results directories here are synthetic (written by the test from closed-form signals), so the
figure logic is checked against known numbers without running FMUs.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from subcontact import cli, plots, runner
from subcontact.oracle import COLUMNS

REPO = Path(__file__).resolve().parents[1]
SETPOINT = REPO / "scenarios" / "paper_setpoint.toml"
LAM_D = 170.0
PD_PEAK = 17.8e3     # N, the PD's impact peak in the paper set-point case


def _synthetic(d: Path, name: str = "paper_setpoint", stop: float = 2.0, lam_d=lambda t: LAM_D + 0 * t):
    """A results directory: sliding PD lambda -> lambda_d with a 216 N overshoot, PD lambda spiking to
    17.8 kN at 1 ms then decaying to 0; z 1 -> 1.5 m."""
    d.mkdir(parents=True)
    t = np.arange(0.0, stop + 1e-12, 1e-3)
    runs = []
    for rname, ctrl, label in (("sliding_pd", "sliding_pd", "sliding PD"), ("pd", "pd", "PD")):
        data = np.zeros((len(t), len(COLUMNS)))
        col = {c: i for i, c in enumerate(COLUMNS)}
        data[:, 0] = t
        data[:, col["lambda_d"]] = lam_d(t)
        if ctrl == "sliding_pd":
            lam = lam_d(t) + 46.0 * np.exp(-t / 0.004) * (t > 0)
        else:
            lam = PD_PEAK * np.exp(-((t - 1e-3) / 0.03) ** 2)
        data[:, col["lambda"]] = lam
        data[:, col["q_d.z"]] = 1.5
        data[:, col["q.z"]] = 1.5 - 0.5 * np.exp(-t / (0.2 if ctrl == "pd" else 0.4))
        data[:, col["u.Z"]] = (2.75e5 if ctrl == "pd" else 5e4) * np.exp(-t / 0.01) + 30.0
        runner.write_csv_atomic(d / f"{rname}.csv", COLUMNS, data)
        runs.append({"name": rname, "controller": ctrl, "label": label, "gains": {}})
    meta = {"scenario": {"name": name, "description": "synthetic", "overrides": [],
                         "reference": {}, "runs": runs},
            "transient_used": 0.5, "files": {r["name"]: str(d / f"{r['name']}.csv") for r in runs}}
    runner.write_json_atomic(d / "metadata.json", meta)
    return d


def _figs(d):
    meta, runs = plots.load_results(d)
    return dict(plots.make_figures(meta, runs))


def test_force_figure_shows_the_170N_regulation_apart_from_0N(tmp_path):
    figs = _figs(_synthetic(tmp_path / "r"))
    fig = figs["fig3_lambda"]
    whole = fig.axes[0]
    lo, hi = whole.get_ylim()
    assert lo <= 0.0 and hi >= LAM_D, (lo, hi)               # both levels on the panel
    assert hi - lo < 3 * LAM_D, (lo, hi)                     # ... at a scale where 170 N and 0 N are apart
    notes = " ".join(t.get_text() for t in whole.texts)
    assert "17.8 kN" in notes and "off scale" in notes, notes  # the spike is not hidden silently
    # the whole run is shown (force_tracking showed only its first second)
    assert whole.get_xlim()[1] >= 2.0 - 1e-9
    zoom = fig.axes[1]
    assert zoom.get_xlim()[1] <= 0.03 and zoom.get_ylim()[1] >= 216.0 - 1e-6 and zoom.get_ylim()[1] < 3 * LAM_D
    full = fig.axes[2]
    assert full.get_ylim()[1] >= PD_PEAK                     # full-scale panel keeps the spike
    for f in figs.values():
        f.clf()


def test_input_figure_has_a_steady_state_row_not_set_by_the_275kN_command(tmp_path):
    fig = _figs(_synthetic(tmp_path / "r"))["fig2_u"]
    top_z, bottom_z = fig.axes[1], fig.axes[4]
    assert top_z.get_ylim()[1] >= 2.75e5
    lo, hi = bottom_z.get_ylim()
    assert hi < 1000.0 and lo <= 30.0 <= hi, (lo, hi)        # the steady 30 N is readable


def test_figures_of_a_non_paper_scenario_carry_no_paper_numbers(tmp_path):
    d = _synthetic(tmp_path / "r", name="force_tracking",
                   lam_d=lambda t: LAM_D + 50 * np.sin(2 * np.pi * t / 4))
    written = plots.plot_results(d)
    names = sorted(p.name for p in written)
    assert names == sorted(f"fig_{s}.png" for s in ("q_v", "u", "lambda", "errors", "S")), names
    d2 = _synthetic(tmp_path / "p", name="paper_tracking")
    assert sorted(p.name for p in plots.plot_results(d2))[0] == "fig10_S.png"


def test_focus_keeps_everything_when_nothing_is_a_spike():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots()
    t = np.linspace(0, 2, 201)
    y = 5 * np.exp(-t)                                          # an initial condition, not a spike
    lim = plots.focus_ylim(ax, [("a", t, y)], t_from=0.5)
    assert lim[0] <= 0.0 + 1e-9 + 5 * np.exp(-2) and lim[1] >= 5.0 and not ax.texts
    plt.close(fig)


def test_summary_prints_na_for_an_undefined_settling_time():
    t = np.linspace(0, 1, 101)
    cols = list(COLUMNS)
    data = np.zeros((len(t), len(cols)))
    data[:, 0] = t
    c = {n: i for i, n in enumerate(cols)}
    data[:, c["q.z"]] = 1.0                                    # q.z = q_d.z from the start: no error to settle
    data[:, c["q_d.z"]] = 1.0
    data[:, c["q.theta"]] = 0.1 * np.cos(3 * t)                 # never inside 2 % of its 0.1 rad error
    data[:, c["lambda_d"]] = 170.0
    data[:, c["lambda"]] = 170.0 - 170.0 * np.exp(-t / 0.05)
    s = runner.summarize(cols, data, transient=0.2)
    assert "q.z" not in s["settling_time_2pct"]
    assert math.isnan(s["settling_time_2pct"]["q.theta"])
    # independent: |e| <= 2 % of 170 N first holds for good at t = -0.05 ln(0.02) = 0.1956 s -> next sample 0.2
    assert s["settling_time_2pct"]["lambda"] == pytest.approx(0.20, abs=1e-9)
    s["performance"] = {"us_per_step": 1.0}
    table = runner.format_summary({"run": s})
    header, row = table.splitlines()
    cells = row.split()
    assert "never" not in table
    assert cells[1] == "completed"                             # the status column
    assert cells[4] == "0.2" and cells[7] == "n/a", table      # t_s lambda, t_s z
    from subcontact.report import settling_text
    assert settling_text(float("nan")) == "not settled"


def test_compare_draws_one_line_per_directory_and_run(tmp_path, capsys):
    a = _synthetic(tmp_path / "a")
    b = _synthetic(tmp_path / "b")
    meta = json.loads((b / "metadata.json").read_text())
    meta["scenario"]["overrides"] = ["experiment.step=1e-4"]
    (b / "metadata.json").write_text(json.dumps(meta))
    fig, drawn = plots.compare_figure([a, b], ["lambda", "q.z"])
    assert len(fig.axes) == 2
    want = ["paper_setpoint / sliding PD", "paper_setpoint / PD",
            "paper_setpoint [experiment.step=1e-4] / sliding PD", "paper_setpoint [experiment.step=1e-4] / PD"]
    assert drawn["lambda"] == want and drawn["q.z"] == want
    ax = fig.axes[0]
    assert [ln.get_label() for ln in ax.get_lines()] == want
    y = ax.get_lines()[1].get_ydata()
    assert np.max(y) == pytest.approx(PD_PEAK, rel=1e-6)
    lo, hi = ax.get_ylim()
    assert lo <= 0 and LAM_D <= hi < 3 * LAM_D
    out = tmp_path / "cmp.png"
    assert cli.main(["compare", str(a), str(b), "--signals", "lambda,q.theta", "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "8 lines in 2 panel(s)" in capsys.readouterr().out


@pytest.mark.parametrize("args, words", [
    (["--signals", "bogus"], ["'bogus'", "no such column"]),
    (["--out", "x.txt"], ["x.txt", ".png"]),
    (["--runs", "nosuch"], ["nosuch", "no such run"]),
])
def test_compare_bad_usage_exits_2(tmp_path, capsys, args, words):
    a = _synthetic(tmp_path / "a")
    assert cli.main(["compare", str(a), *args]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and all(w in err for w in words), err


def test_compare_of_a_non_results_directory_exits_2(tmp_path, capsys):
    assert cli.main(["compare", str(tmp_path)]) == 2
    assert "metadata.json" in capsys.readouterr().err


# -- §4 small things ---------------------------------------------------------------------------------

@pytest.mark.parametrize("item, key", [
    ("experiment.step=2e-4", "experiment.step"),
    ("runs.0.gains.k_d=-1", "runs[0].gains"),
    ("vehicle.overrides.mass=-5", "vehicle.overrides"),
])
def test_an_error_from_set_names_the_set_not_the_file(capsys, item, key):
    assert cli.main(["run", str(SETPOINT), "--set", item, "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith(f"subcontact: error: --set {item}") and key in err, err


def test_an_error_in_the_file_still_names_the_file(tmp_path, capsys):
    p = tmp_path / "s.toml"
    p.write_text(SETPOINT.read_text().replace("step = 5e-5", "step = 2e-4"))
    assert cli.main(["run", str(p), "--set", "runs.0.gains.k_d=200", "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith(f"subcontact: error: {p}: experiment.step"), err


def test_export_ssp_says_it_exported_only_the_first_run(tmp_path, capsys, fmus):
    out = tmp_path / "loop.ssp"
    assert cli.main(["export-ssp", str(SETPOINT), str(out), "--fmus", str(fmus)]) == 0
    err = capsys.readouterr().err
    assert "'sliding_pd' only" in err and "--run" in err and "pd" in err
    assert cli.main(["export-ssp", str(SETPOINT), str(out), "--run", "pd", "--fmus", str(fmus)]) == 0
    assert capsys.readouterr().err == ""


def test_a_rerun_keeps_the_crosscheck_report_and_a_users_file(tmp_path, fmus):
    """The report `subcontact crosscheck` writes into the scenario's results directory compares the tools
    with each other (its own runs), not these CSVs: a later run keeps it (docs/results.md)."""
    out = tmp_path / "r"
    cmd = [sys.executable, "-m", "subcontact", "run", str(SETPOINT), "--stop", "0.01", "--out", str(out),
           "--quiet", "--no-figures", "--fmus", str(fmus)]
    # a results directory of ours (a foreign directory is refused), then a report and a user's file
    assert cli.main(cmd[3:]) == 0
    report = json.dumps({"scenario": "paper_setpoint", "tools": {}})
    (out / "crosscheck.json").write_text(report)
    (out / "notes.json").write_text("{}")
    p = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert (out / "crosscheck.json").read_text() == report
    assert (out / "notes.json").exists() and (out / "summary.json").exists()


def test_fmu_warnings_name_the_instance_once(tmp_path, fmus):
    """A step beyond the force-loop bound (allowed) makes the controller FMU warn; the master printed
    its name twice ("controller: controller: ...")."""
    cmd = [sys.executable, "-m", "subcontact", "run", str(SETPOINT), "--stop", "0.002", "--out", str(tmp_path / "o"),
           "--quiet", "--no-figures", "--fmus", str(fmus), "--set", "experiment.step=2e-4",
           "--set", "experiment.allow_unstable_step=true"]
    p = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=120)
    assert "[Warning] controller: " in p.stderr, p.stderr
    assert "controller: controller:" not in p.stderr, p.stderr


def test_make_run_does_not_rebuild_unchanged_fmus():
    """`make run` does not call `subcontact build` (20 s) itself: the run command builds only missing or
    stale FMUs (runner.ensure_fmus compares the sources' digest)."""
    text = (REPO / "Makefile").read_text()
    run_rule = text.split("\nrun:")[1].split("\n\n")[0]
    assert "subcontact build" not in run_rule and "subcontact run" in run_rule


def test_readme_names_the_command_one_way():
    import re
    text = (REPO / "README.md").read_text()
    bare = [m.group(0) for m in re.finditer(r"(?<![/\w.-])subcontact (run|build|validate|plot|compare|sweep|"
                                            r"export-ssp|crosscheck|bench)", text)]
    assert not bare, bare
