"""`subcontact score`: a user's controller written with plain pythonfmu outside the project (the controller
template with changed gains, built in a tmp dir) scored on three short tasks against the baselines.

* score.json holds every metric for every (task, controller, variant) with the units and the status;
* the baselines' numbers are those of `subcontact run` on the same scenarios (summary.json), and the
  score's own metrics equal an independent computation from that run's CSV;
* bad controller FMUs (a missing role variable, a wrong unit, a doStep that fails, outputs that are NaN)
  give rows with status failed and the reason, never a lost scorecard; the CLI refuses an FMU that does
  not meet the role (exit 2, naming what is missing) before any run;
* the report is one self-contained HTML page: it opens in headless Chromium without console errors and
  its screenshot is not blank.
"""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.slow   # scores a user controller on a battery of closed-loop runs (and starts chromium)
REPO = Path(__file__).resolve().parent.parent
TEMPLATE = REPO / "examples" / "controller_template" / "pdpi_controller.py"
PYTHONFMU = Path(sys.executable).parent / "pythonfmu"
EXE = Path(sys.executable).parent / "subcontact"


def _build(script_src: str, name: str, out: Path) -> Path:
    """A controller FMU built by plain pythonfmu from ``script_src`` (class ``name``) in ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    script = out / f"{name.lower()}.py"
    script.write_text(script_src)
    r = subprocess.run([str(PYTHONFMU), "build", "-f", str(script), "-d", str(out)], capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    return out / f"{name}.fmu"


def _template(name: str, **edits) -> str:
    src = TEMPLATE.read_text().replace("class PDPIController(", f"class {name}(")
    for old, new in edits.items():
        assert old in src, old
        src = src.replace(old, new)
    assert not [ln for ln in src.splitlines() if ln.startswith(("import subcontact", "from subcontact"))]
    return src


@pytest.fixture(scope="module")
def user_fmu(tmp_path_factory) -> Path:
    """The controller template with other gains (k_p 100 -> 80, k_f 0.5 -> 0.4), built outside the project."""
    src = _template("MyPDPI", **{'"k_p": 100.0': '"k_p": 80.0', '"k_f": 0.5': '"k_f": 0.4'})
    return _build(src, "MyPDPI", tmp_path_factory.mktemp("user"))


SHORT = {
    "setpoint": ('scenario = "paper_setpoint"\nset = ["experiment.stop=0.6"]\nrank_by = "lambda_rms_error"\n'
                 '[thresholds]\nlambda_max_error = { max = 1.7 }\n'),
    "realistic": ('scenario = "realistic_setpoint"\nset = ["experiment.stop=0.6", "outputs.transient=0.2"]\n'
                  'seeds = [2]\nseed_keys = ["system.components.3.parameters.seed"]\n'),
    "current": ('scenario = "paper_setpoint_unilateral"\nset = ["experiment.stop=0.6"]\n'
                '[[variants]]\nname = "onto"\nset = ["current.velocity=[-0.5, 0.0, 0.0]"]\n'),
}


def _tasks(d: Path, which=tuple(SHORT)) -> list[str]:
    d.mkdir(parents=True, exist_ok=True)
    out = []
    for name in which:
        p = d / f"short_{name}.toml"
        p.write_text(f'[task]\nname = "short_{name}"\ndescription = "a short {name} task"\n' + SHORT[name])
        out.append(str(p))
    return out


@pytest.fixture(scope="module")
def scored(tmp_path_factory, user_fmu, fmus):
    """The CLI: subcontact score MyPDPI.fmu --tasks (three short task files) --workers 2 --out DIR."""
    d = tmp_path_factory.mktemp("score")
    tasks = _tasks(d / "tasks")
    out = d / "card"
    r = subprocess.run([str(EXE), "score", str(user_fmu), "--tasks", ",".join(tasks), "--workers", "2",
                        "--out", str(out), "--fmus", str(fmus), "--quiet"], capture_output=True, text=True,
                       timeout=1200, cwd=d)
    assert r.returncode == 0, r.stderr
    return {"dir": d, "out": out, "stdout": r.stdout, "card": json.loads((out / "score.json").read_text())}


def test_score_json_has_every_metric_for_the_user_and_the_baselines(scored):
    from subcontact.score import BASELINE_NAMES, METRICS
    card = scored["card"]
    assert card["kind"] == "subcontact score" and card["controller"]["model"] == "MyPDPI"
    assert card["controller"]["meets_role"] is True
    assert set(card["units"]) == set(METRICS) and card["units"]["lambda_rms_error"] == "N"
    assert [t["name"] for t in card["tasks"]] == ["short_setpoint", "short_realistic", "short_current"]
    for t in card["tasks"]:
        ctrls = {r["controller"] for r in t["rows"]}
        assert ctrls == {"user", *BASELINE_NAMES}, (t["name"], ctrls)
        assert len(t["rows"]) == 4 * len(t["variants"])
        for r in t["rows"]:
            assert set(r["metrics"]) == set(METRICS)
            assert r["status"] in ("completed", "unstable", "diverged", "failed")
            if r["status"] == "completed":
                for m in ("lambda_rms_error", "lambda_max_error", "position_rms_error", "effort_force",
                          "chattering_force", "contact_losses"):
                    assert isinstance(r["metrics"][m], (int, float)), (t["name"], r["controller"], m)
        assert t["ranking"] and set(t["ranking"]) == ctrls
    user = [r for r in card["tasks"][0]["rows"] if r["controller"] == "user"][0]
    assert user["status"] == "completed"
    real = card["tasks"][1]
    for r in real["rows"]:       # with thrusters: the saturation is a number, the seed is recorded
        assert r["seed"] == 2 and r["variant"] == "seed2"
        if r["status"] == "completed":
            assert isinstance(r["metrics"]["saturation_fraction"], float)
            assert isinstance(r["metrics"]["thrust_tv"], float) and r["metrics"]["thrust_tv"] > 0
    # without thrusters they are undefined (null), not zero
    assert all(r["metrics"]["saturation_fraction"] is None and r["metrics"]["thrust_tv"] is None
               for r in card["tasks"][0]["rows"])
    # the terminal table names every task and the report was written beside score.json
    for t in card["tasks"]:
        assert t["name"] in scored["stdout"]
    assert "beats" in scored["stdout"]
    assert (scored["out"] / "report.html").is_file()


def _csv(path: Path) -> dict:
    import csv
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    head, data = rows[0], np.array(rows[1:], dtype=float)
    return {h: data[:, i] for i, h in enumerate(head)}


@pytest.mark.parametrize("task,scenario,runs,sets", [
    ("short_setpoint", "paper_setpoint", {"sliding_pd_paper": "sliding_pd", "pd": "pd"},
     ["experiment.stop=0.6"]),
    ("short_realistic", "realistic_setpoint", {"sliding_pd_paper": "sliding_pd", "sliding_pd_retuned":
                                               "sliding_pd_retuned", "pd": "pd"},
     ["experiment.stop=0.6", "outputs.transient=0.2", "system.components.3.parameters.seed=2"]),
])
def test_baselines_equal_subcontact_run(scored, fmus, task, scenario, runs, sets, tmp_path):
    """`subcontact run SCENARIO --set ...` on the shipped scenario: the baselines' rows equal its
    summary.json bit for bit (max |lambda - lambda_d| after the transient, final error, settling), and the
    score's own metrics equal an independent computation from its CSV (numpy here, not metrics.py)."""
    out = tmp_path / "run"
    args = [str(EXE), "run", scenario, "--out", str(out), "--fmus", str(fmus), "--quiet"]
    for s in sets + ["outputs.figures=false"]:
        args += ["--set", s]
    r = subprocess.run(args, capture_output=True, text=True, timeout=900)
    assert r.returncode in (0, 1), r.stderr
    summary = json.loads((out / "summary.json").read_text())
    t = next(x for x in scored["card"]["tasks"] if x["name"] == task)
    for ours, theirs in runs.items():
        row = next(x for x in t["rows"] if x["controller"] == ours)
        s = summary[theirs]
        assert row["status"] == s["status"].split(":")[0].split(" ")[0], (ours, row["status"], s["status"])
        if row["status"] != "completed":
            continue
        m = row["metrics"]
        assert m["lambda_max_error"] == s["max_abs_lambda_error_after_transient"]
        assert m["lambda_final_error"] == s["final_error"]["lambda"]
        st = s["settling_time_2pct"].get("lambda")
        assert m["settling_lambda"] == st
        if "thrusters" in s:     # the five-FMU system: saturation and chattering of the thrusters as summary.json's
            assert m["saturation_fraction"] == s["thrusters"]["saturation_fraction"]
            assert m["thrust_tv"] == s["thrusters"]["thrust_tv"]
        col = _csv(out / f"{theirs}.csv")
        tt = col["time"]
        after = tt >= tt[0] + s["transient"]
        el = col["lambda"] - col["lambda_d"]
        assert m["lambda_rms_error"] == pytest.approx(math.sqrt(float(np.mean(el[after] ** 2))), rel=1e-12)
        pe = np.stack([col[f"q.{n}"] - col[f"q_d.{n}"] for n in ("x", "y", "z")])[:, after]
        assert m["position_rms_error"] == pytest.approx(math.sqrt(float(np.mean((pe ** 2).sum(axis=0)))), rel=1e-9)
        U = np.stack([col[f"u.{n}"] for n in ("X", "Y", "Z")])
        T = tt[-1] - tt[0]
        tv = float(np.sum(np.sqrt((np.diff(U, axis=1) ** 2).sum(axis=0)))) / T
        assert m["chattering_force"] == pytest.approx(tv, rel=1e-9)
        eff = float(np.sum(np.sqrt((U[:, :-1] ** 2).sum(axis=0)) * np.diff(tt))) / T
        assert m["effort_force"] == pytest.approx(eff, rel=1e-9)
        losses = int(np.count_nonzero((col["lambda"][:-1] > 0) & ~(col["lambda"][1:] > 0)
                                      & (np.cumsum(col["lambda"] > 0)[:-1] > 0)))
        assert m["contact_losses"] == losses


def test_verdicts_follow_the_thresholds(scored):
    t = scored["card"]["tasks"][0]
    for r in t["rows"]:
        ok = r["status"] == "completed" and r["metrics"]["lambda_max_error"] is not None \
            and r["metrics"]["lambda_max_error"] <= 1.7
        assert r["passed"] == ok, r
        assert r["failed_thresholds"] == ([] if ok or r["status"] != "completed" else ["lambda_max_error <= 1.7 N"])
    # the ranking: passing controllers first, then by the mean of the ranking metric
    res = t["results"]
    keys = [(not res[c]["passed"], res[c]["failed_runs"], res[c]["mean"]["lambda_rms_error"]) for c in t["ranking"]]
    assert keys == sorted(keys)
    pos = t["ranking"].index("user")
    assert t["user_beats"] == [c for c in t["ranking"][pos + 1:]]


BAD = {
    # a missing role variable: no u.N output
    "NoYaw": {'for name in (f"u.{n}" for n in U):': 'for name in (f"u.{n}" for n in U[:5]):',
              'for name, val in zip(U, ub + ua):': 'for name, val in zip(U[:5], ub + ua[:2]):'},
    # a doStep that fails from t > 0.02 s
    "Failing": {"    def do_step(self, current_time, step_size):\n":
                "    def do_step(self, current_time, step_size):\n        if current_time > 0.02:\n"
                "            return False\n"},
    # outputs that are NaN
    "NaNOut": {"            x[f\"u.{name}\"] = val\n": "            x[f\"u.{name}\"] = float('nan')\n"},
}


def _unit_of_q_x(xml: bytes, unit: str) -> bytes:
    """modelDescription.xml with q.x declared in ``unit`` (defined in UnitDefinitions, which follows the
    CoSimulation element as the FMI 2.0 schema orders it)."""
    from lxml import etree
    root = etree.fromstring(xml)
    defs = root.find("UnitDefinitions")
    if defs is None:
        defs = etree.Element("UnitDefinitions")
        root.insert(list(root).index(root.find("CoSimulation")) + 1, defs)
    u = etree.SubElement(defs, "Unit", name=unit)
    etree.SubElement(u, "BaseUnit", kg="1", m="1", s="-2")
    var = next(v for v in root.find("ModelVariables") if v.get("name") == "q.x")
    var.find("Real").set("unit", unit)
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8")


@pytest.fixture(scope="module")
def bad_fmus(tmp_path_factory, user_fmu):
    d = tmp_path_factory.mktemp("bad")
    out = {name: _build(_template(name, **edits), name, d / name) for name, edits in BAD.items()}
    # a wrong unit: the good FMU with q.x declared in N (a unit defined in its UnitDefinitions)
    wrong = d / "WrongUnit.fmu"
    with zipfile.ZipFile(user_fmu) as zin, zipfile.ZipFile(wrong, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                data = _unit_of_q_x(data, "N")
            zout.writestr(item, data)
    out["WrongUnit"] = wrong
    return out


def test_bad_controllers_give_failed_rows_with_the_reason(tmp_path, bad_fmus, fmus):
    """Each bad FMU scored on a 0.1 s task: its rows say failed and why, the baselines' rows are there."""
    from subcontact.score import publish, score
    p = tmp_path / "tiny.toml"
    p.write_text('[task]\nname = "tiny"\nscenario = "paper_setpoint"\nset = ["experiment.stop=0.1"]\n')
    expect = {"NoYaw": r"u\.N: missing \(role controller requires an output in N\.m\)",
              "WrongUnit": r"q\.x: unit 'N', the controller role expects 'm'",
              "Failing": r"fmi2DoStep",
              "NaNOut": r"(?i)nan|not finite|non-finite"}
    import re
    for name, fmu in bad_fmus.items():
        card = score(fmu, [str(p)], workers=1, fmu_dir=fmus)
        rows = card.rows("tiny")
        mine = [r for r in rows if r["controller"] == "user"]
        assert len(mine) == 1 and mine[0]["status"] == "failed", (name, mine)
        assert re.search(expect[name], mine[0]["reason"]), (name, mine[0]["reason"])
        assert not mine[0]["passed"]
        assert {r["controller"] for r in rows if r["status"] == "completed"} == {
            "sliding_pd_paper", "sliding_pd_retuned", "pd"}, name
        files = publish(card, tmp_path / f"out_{name}")          # the scorecard is written all the same
        assert json.loads(files["score"].read_text())["tasks"][0]["rows"]


def test_cli_refuses_a_controller_that_misses_the_role(tmp_path, bad_fmus, fmus):
    r = subprocess.run([str(EXE), "score", str(bad_fmus["NoYaw"]), "--tasks", "paper_setpoint", "--out",
                        str(tmp_path / "o"), "--fmus", str(fmus)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 2
    assert "NoYaw.fmu does not meet the controller role" in r.stderr and "u.N: missing" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr and not (tmp_path / "o").exists()
    r = subprocess.run([str(EXE), "score", str(tmp_path / "none.fmu")], capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and "none.fmu: no such file" in r.stderr, r.stderr
    r = subprocess.run([str(EXE), "score", str(bad_fmus["Failing"]), "--tasks", "no_such_task"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and "no_such_task: no such task file" in r.stderr, r.stderr


def test_skipped_task_is_a_row_with_its_reason(tmp_path, user_fmu, fmus):
    """A task whose scenario is not installed (a plant feature it `requires`) gives rows with status
    skipped and the reason, for every controller, and the rest of the scorecard is scored."""
    from subcontact.score import score, summary_table
    p = tmp_path / "future.toml"
    p.write_text('[task]\nname = "future"\nscenario = "no_such_surface_task"\n'
                 'requires = "a plant surface this installation lacks"\n')
    q = tmp_path / "tiny.toml"
    q.write_text('[task]\nname = "tiny"\nscenario = "paper_setpoint"\nset = ["experiment.stop=0.1"]\n')
    card = score(user_fmu, [str(p), str(q)], workers=1, fmu_dir=fmus)
    t = card.task("future")
    assert "needs a plant surface this installation lacks" in t["skipped"] and "no_such_surface_task" in t["skipped"]
    assert {r["status"] for r in t["rows"]} == {"skipped"} and len(t["rows"]) == 4
    assert {r["status"] for r in card.rows("tiny")} == {"completed"}
    assert "skipped" in summary_table(card)


def _chromium():
    for name in ("chromium", "chromium-browser"):
        p = shutil.which(name)
        if p:
            return p
    return None


def test_report_opens_in_headless_chromium(scored, tmp_path):
    """No network, no script: every image is a data: URI; Chromium logs no console error and its
    screenshot has content (not one flat colour)."""
    html = (scored["out"] / "report.html").read_text()
    assert "<script" not in html.lower() and "http://" not in html and "https://" not in html
    assert html.count("src='data:image/png;base64,") >= 3
    exe = _chromium()
    if exe is None:
        pytest.skip("Debian's chromium package is not installed (make test-setup installs it)")
    shot = tmp_path / "shot.png"
    r = subprocess.run([exe, "--headless", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                        "--enable-logging=stderr", "--v=0", f"--user-data-dir={tmp_path / 'profile'}",
                        "--window-size=1200,1600", f"--screenshot={shot}", (scored["out"] / "report.html").as_uri()],
                       capture_output=True, text=True, timeout=180)
    assert shot.is_file(), r.stderr[-2000:]
    console = [ln for ln in r.stderr.splitlines() if "CONSOLE" in ln or "Uncaught" in ln]
    assert not console, console
    import matplotlib.image as mpimg
    img = mpimg.imread(str(shot))[..., :3]
    assert img.shape[0] >= 1000 and img.shape[1] >= 1000
    white = np.all(img > 0.97, axis=2).mean()
    assert white < 0.98 and img.std() > 0.05, (white, img.std())


def test_dask_rows_equal_local_rows(tmp_path, user_fmu, fmus):
    """--dask local:1 (the FMUs, the user's included, shipped to the worker as bytes) gives the rows of
    one local worker, bit for bit."""
    pytest.importorskip("distributed")
    from subcontact.score import score
    p = tmp_path / "tiny.toml"
    p.write_text('[task]\nname = "tiny"\nscenario = "paper_setpoint"\nset = ["experiment.stop=0.1"]\n')
    a = score(user_fmu, [str(p)], dask="local:1", fmu_dir=fmus)
    b = score(user_fmu, [str(p)], workers=1, fmu_dir=fmus)
    assert a.data["run"]["executor"] == "dask local:1"
    ra = {r["controller"]: (r["status"], r["metrics"]) for r in a.rows()}
    rb = {r["controller"]: (r["status"], r["metrics"]) for r in b.rows()}
    assert ra == rb and {s for s, _ in ra.values()} == {"completed"}
