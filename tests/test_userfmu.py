"""Users' own FMUs built with `subcontact build-fmu` and run by our master:

* the FMU carries our FMI layer (not pythonfmu's stock binary): an exception in the user's doStep is an
  fmi2Error of that call and a failed row, never a crash of the sweep;
* `--out` at a file, or a script that exits at import: one line, exit 2, no FMU, no temporary files left;
* an FMU that refuses fmi2Reset runs every sweep row on a fresh instance (noted in the row);
* the controller template's M_hat.<dof> parameters arrive (read back from the instance), and
  `describe --values` lists what each component took and what no component took;
* a plain pythonfmu plant (examples/plant_template) is refused as an algebraic loop with a message that
  names the fix, and runs after `build-fmu --role plant`.
"""

from __future__ import annotations

import csv
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from test_plugin import _scenario_without_runs, pdpi_fmu  # noqa: F401
from test_plugin_c import c_fmu  # noqa: F401

REPO = Path(__file__).resolve().parent.parent
TEMPLATE = REPO / "examples" / "controller_template" / "pdpi_controller.py"
PLANT_TEMPLATE = REPO / "examples" / "plant_template" / "simple_plant.py"
EXE = Path(sys.executable).parent / "subcontact"
PYTHONFMU = Path(sys.executable).parent / "pythonfmu"


def _cli(args, cwd, tmpdir: Path, timeout=600):
    """The installed CLI in a child process with its own TMPDIR (to see what it leaves there)."""
    tmpdir.mkdir(exist_ok=True)
    env = dict(os.environ, TMPDIR=str(tmpdir))
    return subprocess.run([str(EXE), *map(str, args)], cwd=cwd, capture_output=True, text=True, env=env,
                          timeout=timeout)


def _rows(table: Path) -> list[dict]:
    with open(table, newline="") as f:
        return list(csv.DictReader(f))


def _raising_script(path: Path) -> Path:
    """The controller template, renamed, raising in do_step from t > 0.01 s."""
    src = TEMPLATE.read_text().replace("class PDPIController(", "class RaisingController(")
    src = src.replace("    def do_step(self, current_time, step_size):\n",
                      "    def do_step(self, current_time, step_size):\n"
                      "        if current_time > 0.01:\n"
                      "            raise RuntimeError(\"boom in do_step\")\n")
    assert "boom in do_step" in src
    path.write_text(src)
    return path


def _sweep_files(d: Path, controller: str, values=(0.3, 0.5, 0.7), stop=0.05):
    (d / "s.toml").write_text(_scenario_without_runs() + f"""
[[runs]]
name = "r"
controller = {{ fmu = "{controller}" }}
""")
    (d / "sw.toml").write_text(f"""[sweep]
name = "user"
scenario = "s.toml"
set = ["experiment.stop={stop}"]
runs = ["r"]

[grid]
"runs.0.controller.parameters.k_f" = {list(values)}
""")
    return d / "sw.toml"


@pytest.mark.slow   # builds a user's FMU (build-fmu) and sweeps it
def test_built_fmu_has_our_layer_and_a_raising_do_step_is_a_failed_row(tmp_path, fmus):  # noqa: F811
    """A sweep of 3 points in one worker with a controller that raises in doStep: 3 failed rows naming
    fmi2DoStep at t = 0.01005 s (the first step after 0.01 s), exit 0, nothing left in TMPDIR.
    (pythonfmu's binary: rc 139 at exit, the table missing or written, its temp dirs left.)"""
    from subcontact.build import fmi_layer
    script = _raising_script(tmp_path / "raising.py")
    r = _cli(["build-fmu", script, "--role", "controller", "--out", tmp_path], tmp_path, tmp_path / "tmp_build")
    assert r.returncode == 0, r.stderr
    fmu = tmp_path / "RaisingController.fmu"
    assert fmi_layer(fmu) == "subcontact"
    with zipfile.ZipFile(fmu) as z:
        cfg = z.read("resources/subcontact_fmi2c.txt").decode()
    assert "module=raising\n" in cfg and "class=RaisingController\n" in cfg
    sweep = _sweep_files(tmp_path, "RaisingController.fmu")
    r = _cli(["sweep", sweep, "--out", tmp_path / "o", "--fmus", fmus.dir, "--workers", "1", "--quiet"], tmp_path,
             tmp_path / "tmp_sweep")
    assert r.returncode == 0, (r.returncode, r.stderr[-2000:])
    rows = _rows(tmp_path / "o" / "table.csv")
    assert [row["status"] for row in rows] == ["failed"] * 3
    for row in rows:
        assert "fmi2DoStep at t = 0.01005 s returned Error" in row["message"], row["message"]
        assert row["message"].endswith("| RuntimeError: boom in do_step"), row["message"]
    assert os.listdir(tmp_path / "tmp_sweep") == []
    assert os.listdir(tmp_path / "tmp_build") == []


def test_build_fmu_out_at_a_file(tmp_path):
    script = tmp_path / "pdpi_controller.py"
    shutil.copyfile(TEMPLATE, script)
    (tmp_path / "afile").write_text("mine")
    for out in ("afile", "afile/sub"):
        r = _cli(["build-fmu", script, "--out", out], tmp_path, tmp_path / "tmp")
        assert r.returncode == 2, (r.returncode, r.stderr)
        assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr, r.stderr
        assert "error: afile: --out" in r.stderr and "is a file, not a directory" in r.stderr, r.stderr
    assert (tmp_path / "afile").read_text() == "mine"
    assert os.listdir(tmp_path / "tmp") == []


@pytest.mark.parametrize("call", ["os._exit(0)", "os._exit(3)", "os.kill(os.getpid(), 9)"])
def test_build_fmu_script_that_exits_at_import(tmp_path, call):
    script = tmp_path / "pdpi_controller.py"
    script.write_text("import os\n" + call + "\n" + TEMPLATE.read_text())
    r = _cli(["build-fmu", script, "--out", tmp_path / "out"], tmp_path, tmp_path / "tmp")
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr, r.stderr
    assert f"{script}: the build process " in r.stderr and "os._exit" in r.stderr, r.stderr
    assert not (tmp_path / "out").exists()
    assert os.listdir(tmp_path / "tmp") == []


@pytest.mark.parametrize("workers", [1, pytest.param(2, marks=pytest.mark.slow)])   # 2: worker processes
def test_reset_refused_runs_each_row_on_a_fresh_instance(tmp_path, c_fmu, fmus, workers):  # noqa: F811
    """The C controller's fmi2Reset returns fmi2Error: every row completes (before: every row, or every
    row after the first, failed), a row that ran on a fresh instance says so, and its numbers equal
    those of a freshly instantiated one."""
    shutil.copyfile(c_fmu, tmp_path / "CForceController.fmu")
    sweep = _sweep_files(tmp_path, "CForceController.fmu", values=(0.2, 0.5, 0.8, 0.3), stop=0.2)
    r = _cli(["sweep", sweep, "--out", tmp_path / "o", "--fmus", fmus.dir, "--workers", str(workers), "--quiet"],
             tmp_path, tmp_path / "tmp")
    assert r.returncode == 0, r.stderr[-2000:]
    rows = sorted(_rows(tmp_path / "o" / "table.csv"), key=lambda row: int(row["point"]))
    assert [row["status"] for row in rows] == ["completed"] * 4, [(x["status"], x["message"]) for x in rows]
    fresh = [row for row in rows if row["message"]]
    # one worker (this process) instantiates for the first row and resets from the second on; two
    # worker processes load the FMUs when they warm up, so every row of theirs begins with a reset (at
    # the least each worker's second row does)
    if workers == 1:
        assert len(fresh) == 3, [x["message"] for x in rows]
    else:
        assert len(fresh) >= 2, [x["message"] for x in rows]
    for row in fresh:
        # the run, the instance and its FMU file (the master names all three)
        assert row["message"].endswith(": run 'r': instance 'controller' "
                                       f"({tmp_path / 'CForceController.fmu'}): fmi2Reset returned Error; "
                                       "ran on a fresh instance instead"), row["message"]
    metric = next(k for k in rows[0] if k.startswith("lambda") and rows[0][k] not in ("", "nan"))
    got = [float(row[metric]) for row in rows]
    assert len(set(got)) == 4, got          # the sweep's k_f reached the controller: the rows differ
    # the last row (a fresh instance after a refused reset) equals a one-point sweep's only row (an
    # instance just instantiated) bit for bit
    (tmp_path / "one").mkdir()
    shutil.copyfile(c_fmu, tmp_path / "one" / "CForceController.fmu")
    one = _sweep_files(tmp_path / "one", "CForceController.fmu",
                       values=(float(rows[-1]["runs.0.controller.parameters.k_f"]),), stop=0.2)
    r = _cli(["sweep", one, "--out", tmp_path / "one" / "o", "--fmus", fmus.dir, "--workers", "1", "--quiet"],
             tmp_path / "one", tmp_path / "tmp")
    assert r.returncode == 0, r.stderr[-2000:]
    single = _rows(tmp_path / "one" / "o" / "table.csv")[0]
    assert single["message"] == "" and float(single[metric]) == got[-1]


def test_template_controller_gets_m_hat_and_describe_lists_values(tmp_path, pdpi_fmu, fmus, capsys):  # noqa: F811
    """The runner's M_hat.<surge..yaw> (the diagonal of the vehicle's M_v) reach the template's
    instance: read back after initialization they equal scen.vehicle.M_hat(); `describe --values`
    lists them and the controller values the template has no variable for."""
    from fmpy import extract
    from fmpy.fmi2 import FMU2Slave

    from subcontact import cli
    from subcontact.core.vehicle import DOF_NAMES
    from subcontact.cosim.system import model_info
    from subcontact.runner import run_system
    from subcontact.scenario import load_scenario

    shutil.copyfile(pdpi_fmu, tmp_path / "PDPI.fmu")
    (tmp_path / "s.toml").write_text(_scenario_without_runs() + """
[[runs]]
name = "pdpi"
controller = { fmu = "PDPI.fmu", parameters = { k_f = 0.5 } }
""")
    scen = load_scenario(tmp_path / "s.toml")
    expected = [float(m) for m in scen.vehicle.M_hat()]
    assert min(expected) > 0 and expected[0] != 1000.0      # not the template's own start values
    rs = run_system(scen, scen.runs[0], fmus.dir)
    inst = next(i for i in rs.instances if i.name == rs.roles["controller"])
    md = model_info(inst.fmu).md
    vr = {v.name: v.valueReference for v in md.modelVariables}
    slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(inst.fmu), unzipdir=tmp_path / "x"),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="readback")
    slave.instantiate()
    try:
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        for k, v in inst.start_values.items():
            slave.setReal([vr[k]], [float(v)])
        slave.exitInitializationMode()
        got = slave.getReal([vr[f"M_hat.{d}"] for d in DOF_NAMES])
    finally:
        slave.terminate()
        slave.freeInstance()
    assert got == expected, (got, expected)
    rc = cli.main(["describe", str(tmp_path / "s.toml"), "--fmus", str(fmus.dir), "--values"])
    out = capsys.readouterr().out
    assert rc == 0
    assert f"      M_hat.surge = {expected[0]!r}" in out, out
    assert "(10 values set)" in out       # 6 M_hat, 3 wall normal, k_f
    line = next(ln for ln in out.splitlines() if ln.startswith("  not taken by controller"))
    assert line.split(": ", 1)[1].split(", ") == ["wall.d", "wall.r_c.x", "wall.r_c.y", "wall.r_c.z",
                                                  "expected_step", "expected_algorithm"], line


def test_docs_contract_tables_are_generated_from_contracts():
    """docs/interfaces.md's role tables are contracts.markdown() verbatim (python -m subcontact.contracts)."""
    from subcontact.contracts import rewrite_docs
    text = (REPO / "docs" / "interfaces.md").read_text()
    assert rewrite_docs(text) == text
    assert "| `M_hat.<surge..yaw>` |" in text and "M_hat.<x..psi>" not in text


def _plant_scenario(d: Path, plant: str) -> Path:
    (d / "p.toml").write_text(_scenario_without_runs() + f"""
[[runs]]
name = "simple"
controller = "sliding_pd"
plant = {{ fmu = "{plant}" }}
""")
    return d / "p.toml"


@pytest.mark.slow   # two builds of the plant template (pythonfmu, build-fmu) and a run
def test_plain_pythonfmu_plant_refused_with_the_fix_then_runs_after_build_fmu(tmp_path, fmus, capsys):  # noqa: F811
    """pythonfmu alone: the run is refused as an algebraic loop, the message names the plant's missing
    dependencies and the fix. `build-fmu --role plant`: q, v declared with no dependencies, lambda on
    u.*; the paper's set-point runs under the sliding PD: the force settles at lambda_d = 170 N, the
    compliant wall is compressed by lambda / k_wall (Hooke), the depth moves 1 -> 1.5 m."""
    from fmpy import read_model_description

    from subcontact import cli
    script = tmp_path / "simple_plant.py"
    shutil.copyfile(PLANT_TEMPLATE, script)
    plain = tmp_path / "plain"
    plain.mkdir()
    r = subprocess.run([str(PYTHONFMU), "build", "-f", str(script), "-d", str(plain)], capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    scen = _plant_scenario(tmp_path, "plain/SimplePlant.fmu")
    rc = cli.main(["run", str(scen), "--stop", "0.01", "--out", str(tmp_path / "o0"), "--fmus", str(fmus.dir),
                   "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2 and len(err.strip().splitlines()) == 1, err
    assert "algebraic loop" in err and "plant declares no output dependencies" in err, err
    assert "subcontact build-fmu SCRIPT.py --role plant" in err and "dependencies = {" in err, err

    with pytest.raises(SystemExit):
        cli.main(["build-fmu", "--help"])
    helptext = " ".join(capsys.readouterr().out.split())
    assert "dependencies = {" in helptext and "plant: q, v, q_dot, varphi on no input, lambda on u.*" in helptext
    rc = cli.main(["build-fmu", str(script), "--role", "plant", "--out", str(tmp_path)])
    text = capsys.readouterr().out
    assert rc == 0 and "valid (fmpy: 0 problems, role plant)" in text, text
    md = read_model_description(str(tmp_path / "SimplePlant.fmu"))
    deps = {u.variable.name: sorted(d.name for d in u.dependencies) for u in md.outputs}
    assert deps["q.x"] == [] and deps["v.r"] == [] and deps["varphi"] == []
    assert deps["lambda"] == sorted(f"u.{n}" for n in "XYZKMN")
    scen = _plant_scenario(tmp_path, "SimplePlant.fmu")
    rc = cli.main(["run", str(scen), "--stop", "3.0", "--out", str(tmp_path / "o"), "--fmus", str(fmus.dir),
                   "--quiet", "--no-figures"])
    assert rc == 0, capsys.readouterr().err
    data = np.genfromtxt(tmp_path / "o" / "simple.csv", delimiter=",", names=True)
    late = data["time"] >= 2.5
    assert np.max(np.abs(data["lambda"][late] - 170.0)) < 5.0, np.max(np.abs(data["lambda"][late] - 170.0))
    # Hooke: the wall (d = 2 m, n = +x, k_wall = 1e6 N/m) holds the vehicle at x = d - lambda / k_wall
    assert np.max(np.abs(data["qx"][late] - (2.0 - data["lambda"][late] / 1.0e6))) < 2e-5
    assert data["qz"][0] == 1.0 and abs(data["qz"][-1] - 1.5) < 0.05, data["qz"][-1]
