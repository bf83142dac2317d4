"""What a user's plain pythonfmu controller meets. ``validate`` runs the checks ``run`` makes, plus more:
a plain pythonfmu FMU that ``run`` accepts is not failed by ``validate`` (fmpy's missing-InitialUnknowns
finding is a warning with the build-fmu fix), and a misspelled optional input fails both, each
suggesting the name it was meant to be. A controller whose outputs turn NaN is named as the cause
(with the run and both FMU files), not the plant that refuses them."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from cli_helpers import one_line, run_cli

REPO = Path(__file__).resolve().parent.parent
TEMPLATE = REPO / "examples" / "controller_template" / "pdpi_controller.py"
PYTHONFMU = Path(sys.executable).parent / "pythonfmu"

SCENARIO = """
[scenario]
name = "user_controller"
[experiment]
stop = 1.0
step = 5e-5
[initial]
position = [2.0, 0.0, 1.0]
attitude_deg = [0.0, 5.0, 0.0]
[reference]
x = { value = 2.0 }
z = { value = 1.5 }
lambda = { value = 170.0 }
[outputs]
figures = false
[[runs]]
name = "mine"
controller = { fmu = "PDPIController.fmu", parameters = { k_f = 0.5 } }
"""


def _plain_pythonfmu(tmp_path_factory, edit=None, stem="pdpi_controller") -> Path:
    """The template built by pythonfmu alone, from a script named ``stem`` (one name per variant: pythonfmu
    imports an FMU's script by its file name, once per process)."""
    out = tmp_path_factory.mktemp("plain")
    script = out / f"{stem}.py"
    src = TEMPLATE.read_text()
    script.write_text(edit(src) if edit else src)
    r = subprocess.run([str(PYTHONFMU), "build", "-f", str(script), "-d", str(out)], capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    (out / "s.toml").write_text(SCENARIO)
    return out / "PDPIController.fmu"


def _misspell(src: str) -> str:
    """The template with its optional input `lambda` spelled `lamda` (and used under that name)."""
    assert src.count('["lambda"]') == 3
    return src.replace('["lambda"]', '["lamda"]')


@pytest.fixture(scope="module")
def plain(tmp_path_factory):
    return _plain_pythonfmu(tmp_path_factory)


@pytest.fixture(scope="module")
def lamda(tmp_path_factory):
    return _plain_pythonfmu(tmp_path_factory, _misspell, "pdpi_lamda_controller")


def test_plain_pythonfmu_fmu_run_and_validate_agree(plain, capsys, tmp_path, fmus):  # noqa: F811
    """run accepts the template as pythonfmu builds it, and so does validate --role controller: OK with the
    warning (fmpy: InitialUnknowns) and the build-fmu command, not a problem and exit 1."""
    rc, _, err = run_cli(capsys, ["run", str(plain.parent / "s.toml"), "--stop", "0.01", "--fmus", str(fmus.dir),
                                  "--out", str(tmp_path / "out"), "--quiet"])
    assert rc == 0, err
    rc, out, err = run_cli(capsys, ["validate", str(plain), "--role", "controller", "--fmus", str(fmus.dir)])
    head = out.splitlines()[0]
    assert rc == 0 and head.endswith("(role controller): OK, 3 warning(s)"), out + err
    assert "InitialUnknowns" in out and "`subcontact build-fmu SCRIPT.py --role controller`" in out, out
    rc, out, _ = run_cli(capsys, ["validate", str(plain), "--role", "controller", "--fmus", str(fmus.dir), "--strict"])
    assert rc == 1, out


def test_misspelled_optional_input_fails_both_with_did_you_mean(lamda, capsys, tmp_path, fmus):  # noqa: F811
    """`lamda` for `lambda`: validate --role controller said OK (only fmpy's finding); run refused it with
    no suggestion. Now both refuse it and suggest lambda."""
    rc, _, err = run_cli(capsys, ["run", str(lamda.parent / "s.toml"), "--stop", "0.01", "--fmus", str(fmus.dir),
                                  "--out", str(tmp_path / "out"), "--quiet"])
    line = one_line(err)
    assert rc == 2 and "controller.lamda" in line and "did you mean lambda?" in line, line
    rc, out, err = run_cli(capsys, ["validate", str(lamda), "--role", "controller", "--fmus", str(fmus.dir)])
    assert rc == 1, out + err
    problems = [ln.strip() for ln in out.splitlines()[1:] if not ln.strip().startswith("warning:")]
    assert len(problems) == 2 and all("lamda" in p and "did you mean lambda?" in p for p in problems), out
    assert any("unconnected input(s)" in p for p in problems), out      # the very message run gives


def test_did_you_mean_for_a_misspelled_parameter(plain, capsys, tmp_path, fmus):  # noqa: F811
    """A component parameter that the FMU does not have: the message suggests the close name."""
    scen = plain.parent / "s.toml"
    bad = tmp_path / "s.toml"
    shutil.copyfile(plain, tmp_path / "PDPIController.fmu")
    bad.write_text(scen.read_text().replace("k_f = 0.5", "k_ff = 0.5"))
    rc, _, err = run_cli(capsys, ["run", str(bad), "--stop", "0.01", "--fmus", str(fmus.dir),
                                  "--out", str(tmp_path / "out"), "--quiet"])
    line = one_line(err)
    assert rc == 2 and "'k_ff'" in line and "did you mean k_f?" in line, line


def _nan_after_10_ms(src: str) -> str:
    """The template with every output NaN from t = 10 ms on."""
    old = '            x[f"u.{name}"] = val'
    step = '        self.S += (self.x["lambda_d"] - self.x["lambda"]) * step_size\n'
    assert src.count(old) == 1 and src.count(step) == 1
    src = src.replace(old, '            x[f"u.{name}"] = float("nan") if getattr(self, "t_now", 0.0) > 0.01 else val')
    return src.replace(step, step + "        self.t_now = current_time + step_size\n")


@pytest.fixture(scope="module")
def nan_controller(tmp_path_factory):
    return _plain_pythonfmu(tmp_path_factory, _nan_after_10_ms, "pdpi_nan_controller")


def test_nan_outputs_name_the_controller_the_run_and_both_files(nan_controller, capsys, tmp_path, fmus):  # noqa: F811
    """Before: "run failed: instance 'plant': fmi2DoStep at t = 0.01005 s returned Error" (the plant blamed,
    no run, no file). Now the controller is named first, with its file, the run, the plant and its file."""
    out = tmp_path / "out"
    rc, _, err = run_cli(capsys, ["run", str(nan_controller.parent / "s.toml"), "--stop", "0.05", "--fmus",
                                  str(fmus.dir), "--out", str(out), "--quiet"])
    line = one_line(err)
    assert rc == 1, line
    # the recorded u.* are NaN at the first sample after the switch: the master stops there, naming the
    # instance whose outputs they are (had the plant refused them first, it would name the controller too)
    ctrl = f"u.X, u.Y, u.Z, u.K, u.M, u.N from instance 'controller' ({nan_controller.resolve()})"
    assert "run 'mine'" in line and ctrl in line, line
    assert "instance 'plant'" not in line or line.index("instance 'controller'") < line.index("instance 'plant'")
    t = float(line.split(" at t = ")[1].split(" s")[0])
    assert 0.01 < t <= 0.01 + 2 * 5e-5, t           # the first step after the controller's switch to NaN
    assert not out.exists()
