"""Plug-in: FMUs we did not make with our glue replace a component from a scenario.

* examples/controller_template/pdpi_controller.py: a controller written with plain pythonfmu (no
  import of subcontact), PD on posture + PI on force with lambda_d feed-forward, built in the test,
  run against our plant from a scenario;
* a scenario whose system leaves the paper loop's algebraic loop unbroken: exit 2 naming the path.
"""

from __future__ import annotations

import hashlib
import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parent.parent
SETPOINT = REPO / "scenarios" / "paper_setpoint.toml"
TEMPLATE = REPO / "examples" / "controller_template" / "pdpi_controller.py"
PYTHONFMU = Path(sys.executable).parent / "pythonfmu"


def _scenario_without_runs() -> str:
    """paper_setpoint.toml with its [[runs]] removed (they are added per test)."""
    text = SETPOINT.read_text()
    head, _, rest = text.partition("[[runs]]")
    return head + "[outputs]\ntransient = 0.5\nfigures = false\n"


@pytest.fixture(scope="module")
def pdpi_fmu(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("pdpi")
    script = out / "pdpi_controller.py"
    shutil.copyfile(TEMPLATE, script)
    src = script.read_text()
    assert "subcontact" not in "".join(ln for ln in src.splitlines(True) if ln.startswith(("import", "from"))), \
        "the template must not import subcontact"
    r = subprocess.run([str(PYTHONFMU), "build", "-f", str(script), "-d", str(out)], capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    return out / "PDPIController.fmu"


def _sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def test_plain_pythonfmu_controller_against_our_plant(tmp_path, pdpi_fmu, fmus):  # noqa: F811
    """The user's PD/PI controller holds the paper set-point: lambda -> lambda_d = 170 N (integral action,
    so no steady-state force error), the bilateral wall holds (x = 2 m), the depth moves 1 -> 1.5 m.
    Its FMU is only read (same SHA-256 before and after, recorded in metadata.json)."""
    from subcontact.runner import run_scenario
    from subcontact.scenario import load_scenario

    fmu = tmp_path / "user" / "PDPI.fmu"
    fmu.parent.mkdir()
    shutil.copyfile(pdpi_fmu, fmu)
    before = _sha(fmu)
    scen_file = tmp_path / "pdpi.toml"
    scen_file.write_text(_scenario_without_runs() + """
[[runs]]
name = "pdpi"
controller = { fmu = "user/PDPI.fmu", parameters = { k_f = 0.5 } }
""")
    scen = load_scenario(scen_file)
    out = tmp_path / "out"
    summaries = run_scenario(scen, out, fmu_dir=fmus.dir, quiet=True, stop=3.0)
    assert _sha(fmu) == before
    meta = json.loads((out / "metadata.json").read_text())
    used = meta["fmus"]["pdpi"]["controller"]
    assert used["sha256"] == before and used["user_fmu"] is True and Path(used["file"]) == fmu.resolve()
    data = np.genfromtxt(out / "pdpi.csv", delimiter=",", names=True)
    cols = open(out / "pdpi.csv").readline().strip().split(",")
    assert "S_qF" not in cols and "u.X" in cols      # optional diagnostics absent, the contract's u present
    assert meta["units"]["u.X"] == "" and meta["units"]["lambda"] == "N"   # plain pythonfmu declares no units
    t = data["time"]
    late = t >= 2.5
    assert np.max(np.abs(data["lambda"][late] - 170.0)) < 3.0, np.max(np.abs(data["lambda"][late] - 170.0))
    assert abs(summaries["pdpi"]["final_error"]["lambda"]) < 1.0
    assert np.max(np.abs(data["qx"] - 2.0)) < 1e-6
    assert data["qz"][0] == 1.0 and abs(data["qz"][-1] - 1.5) < 0.05, data["qz"][-1]
    # the force really came from the user's law: its feed-forward pushes into the wall (u.X < 0, NED
    # normal +x) with about lambda_d once the force error has settled
    assert np.all(data["uX"][late] < 0) and abs(np.mean(data["uX"][late]) + 170.0) < 40.0
    # and the parameter given in the scenario reached it (metadata keeps the resolved value)
    comp = meta["scenario"]["runs"][0]["system"]["components"][1]
    assert comp["role"] == "controller" and comp["parameters"] == {"k_f": 0.5}


def test_user_controller_with_a_wrong_unit_is_refused(tmp_path, pdpi_fmu, fmus, capsys):  # noqa: F811
    """A parameter the user's FMU does not have: exit 2 naming the component and the variable."""
    from subcontact import cli
    fmu = tmp_path / "PDPI.fmu"
    shutil.copyfile(pdpi_fmu, fmu)
    scen_file = tmp_path / "bad.toml"
    scen_file.write_text(_scenario_without_runs() + """
[[runs]]
name = "pdpi"
controller = { fmu = "PDPI.fmu", parameters = { k_z = 0.5 } }
""")
    rc = cli.main(["run", str(scen_file), "--stop", "0.01", "--out", str(tmp_path / "o"), "--fmus", str(fmus.dir),
                   "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert "component 'controller': parameter 'k_z': PDPIController has no such variable" in err, err
    assert not (tmp_path / "o").exists()


def test_unbroken_paper_loop_exit_2(tmp_path, fmus, capsys):  # noqa: F811
    """The paper loop with lambda not delayed is an algebraic loop under the FMUs' declared
    feedthrough: exit 2 with the path controller.u.* -> plant.u.* ~> plant.lambda -> controller.lambda."""
    from subcontact import cli
    system = (REPO / "fmu_src" / "subcontact" / "systems" / "paper_loop.toml").read_text()
    assert "delayed = true" in system
    (tmp_path / "sys.toml").write_text(system.replace("delayed = true", "delayed = false"))
    scen_file = tmp_path / "loop.toml"
    scen_file.write_text(SETPOINT.read_text() + '\n[system]\nfile = "sys.toml"\n')
    rc = cli.main(["run", str(scen_file), "--stop", "0.01", "--out", str(tmp_path / "o"), "--fmus", str(fmus.dir),
                   "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert "algebraic loop controller -> plant -> controller" in err, err
    assert "plant.lambda (depends on plant.u." in err and "-> controller.lambda" in err, err
    assert len(err.strip().splitlines()) == 1


def test_build_fmu_makes_the_template_valid_and_checks_the_role(tmp_path, pdpi_fmu, capsys):
    """pythonfmu alone gives an FMU that fmpy's validation rejects (no InitialUnknowns); build-fmu's
    post-processing makes it valid with zero problems, with the contract's units; validate --role
    reports a role mismatch; an existing output file is never overwritten."""
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    from subcontact import cli
    assert validate_fmu(str(pdpi_fmu)), "expected the plain pythonfmu FMU to have validation problems"
    script = tmp_path / "pdpi_controller.py"
    shutil.copyfile(TEMPLATE, script)
    out = tmp_path / "out"
    rc = cli.main(["build-fmu", str(script), "--role", "controller", "--out", str(out)])
    text = capsys.readouterr().out
    assert rc == 0 and "valid (fmpy: 0 problems, role controller)" in text, text
    fmu = out / "PDPIController.fmu"
    assert validate_fmu(str(fmu)) == []
    md = read_model_description(str(fmu))
    units = {v.name: v.unit for v in md.modelVariables}
    assert units["u.X"] == "N" and units["u.M"] == "N.m" and units["q.theta"] == "rad" and units["k_f"] is None
    deps = {u.variable.name: {d.name for d in u.dependencies} for u in md.outputs}
    assert "lambda" in deps["u.X"] and len(deps["u.X"]) == 26      # every input (26), declared explicitly
    before = fmu.read_bytes()
    rc = cli.main(["build-fmu", str(script), "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and "exists; not overwriting" in err and fmu.read_bytes() == before
    rc = cli.main(["validate", str(fmu), "--role", "plant"])
    text = capsys.readouterr().out
    assert rc == 1 and "role plant: u.X: is output, the plant role expects an input" in text, text
    rc = cli.main(["validate", str(fmu), "--role", "controller"])
    assert rc == 0 and ": OK" in capsys.readouterr().out
    rc = cli.main(["validate", str(tmp_path / "nope.fmu")])
    assert rc == 2 and "FMU file not found" in capsys.readouterr().err


def test_plant_replaced_from_a_scenario_and_describe(tmp_path, fmus, capsys):  # noqa: F811
    """`plant = { fmu = ... }` puts a plant FMU at a user's path in the loop (here a copy of ours, so the
    numbers must equal the built-in run bit for bit: the runner sets the plant role's values on it from
    the scenario); its own parameters win over the scenario's (a different initial pitch moves the
    result). `describe` shows the order and the delayed connection."""
    from subcontact import cli
    user = tmp_path / "vendor" / "TheirVehicle.fmu"
    user.parent.mkdir()
    shutil.copyfile(fmus.path["SubmarinePlant"], user)
    text = _scenario_without_runs()
    (tmp_path / "s.toml").write_text(text + """
[[runs]]
name = "builtin"
controller = "sliding_pd"

[[runs]]
name = "theirs"
controller = "sliding_pd"
plant = { fmu = "vendor/TheirVehicle.fmu" }

[[runs]]
name = "theirs_pitched"
controller = "sliding_pd"
plant = { fmu = "vendor/TheirVehicle.fmu", parameters = { q0 = { theta = 0.0 } } }
""")
    rc = cli.main(["run", str(tmp_path / "s.toml"), "--stop", "0.05", "--out", str(tmp_path / "o"), "--quiet",
                   "--fmus", str(fmus.dir)])
    assert rc == 0, capsys.readouterr().err
    a = (tmp_path / "o" / "builtin.csv").read_bytes()
    assert a == (tmp_path / "o" / "theirs.csv").read_bytes()
    c = np.genfromtxt(tmp_path / "o" / "theirs_pitched.csv", delimiter=",", names=True)
    assert c["qtheta"][0] == 0.0
    meta = json.loads((tmp_path / "o" / "metadata.json").read_text())
    assert meta["fmus"]["theirs"]["plant"]["user_fmu"] is True and meta["fmus"]["builtin"]["plant"]["user_fmu"] is False
    capsys.readouterr()
    rc = cli.main(["describe", str(tmp_path / "s.toml"), "--run", "theirs", "--fmus", str(fmus.dir)])
    out = capsys.readouterr().out
    assert rc == 0 and "order: reference -> controller -> plant" in out, out
    assert str(user.resolve()) in out
    line = next(ln for ln in out.splitlines() if ln.strip().startswith("plant.lambda"))
    assert line.split()[1:] == ["controller.lambda", "N", "yes"], line
