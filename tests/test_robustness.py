"""Misuse and bad input found in review: each gets a clear message and status, never a traceback, a
silent NaN or a damaged results directory."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from subcontact import cli

ROOT = Path(__file__).resolve().parent.parent
SETPOINT = ROOT / "scenarios" / "paper_setpoint.toml"


def run_cli(capsys, argv):
    rc = cli.main(argv)
    out, err = capsys.readouterr()
    return rc, out, err


def one_line(err: str) -> str:
    lines = [line for line in err.strip().splitlines() if line.startswith("subcontact: error:")]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


def scenario(tmp_path, text: str, name="s.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


BASE = SETPOINT.read_text()


# -- scenarios --------------------------------------------------------------------------------------

def test_bilateral_start_off_the_wall_is_refused(tmp_path, capsys):
    p = scenario(tmp_path, BASE.replace("position = [2.0, 0.0, 1.0]", "position = [1.0, 0.0, 1.0]"))
    rc, _, err = run_cli(capsys, ["run", str(p), "--out", str(tmp_path / "o")])
    line = one_line(err)
    assert rc == 2 and "initial.position" in line and str(p) in line and "unilateral" in line
    assert "-1" in line          # varphi(q0) = 1 - 2 = -1 m


def test_result_size_over_the_limit_is_refused_naming_stop(tmp_path, capsys):
    # 1e5 s (2e9 steps): 1e6 s is refused before the size check, double precision resolving t only to 2.3e-6
    # of a step
    p = scenario(tmp_path, BASE.replace("stop = 5.0", "stop = 1.0e5").replace("decimation = 20", "decimation = 1"))
    rc, _, err = run_cli(capsys, ["run", str(p)])
    line = one_line(err)
    assert rc == 2 and "experiment.stop" in line and "decimation" in line and "GiB" in line


@pytest.mark.parametrize("content", [b"\x00\xff\xfe binary \x89PNG", "[scenario]\nname = 'x'\n".encode("utf-16")])
def test_binary_or_non_utf8_file_is_a_scenario_error(tmp_path, capsys, content):
    p = tmp_path / "bad.toml"
    p.write_bytes(content)
    rc, _, err = run_cli(capsys, ["run", str(p)])
    line = one_line(err)
    assert rc == 2 and str(p) in line


def test_pitch_reference_at_the_singularity_is_refused(tmp_path, capsys):
    p = scenario(tmp_path, BASE.replace("theta = { kind = \"constant\", value_deg = 0.0 }",
                                        "theta = { kind = \"constant\", value_deg = 90.0 }"))
    rc, _, err = run_cli(capsys, ["run", str(p)])
    line = one_line(err)
    assert rc == 2 and "reference.theta" in line and "89" in line


@pytest.mark.parametrize("name", ["../../etc", "", ".hidden", "a/b"])
def test_scenario_name_must_be_a_plain_directory_name(tmp_path, capsys, name):
    p = scenario(tmp_path, BASE.replace('name = "paper_setpoint"', f'name = "{name}"'))
    rc, _, err = run_cli(capsys, ["run", str(p)])
    line = one_line(err)
    assert rc == 2 and "scenario.name" in line


def test_vehicle_file_is_found_beside_the_scenario(tmp_path, monkeypatch):
    from subcontact.core.vehicle import preset_path
    from subcontact.scenario import load_scenario
    d = tmp_path / "study"
    d.mkdir()
    text = preset_path("rexrov").read_text().replace("mass = 1862.87", "mass = 1900.0")
    (d / "myrov.toml").write_text(text)
    p = scenario(d, BASE.replace('preset = "rexrov"', 'preset = "myrov.toml"'))
    monkeypatch.chdir(tmp_path)           # not the scenario's directory
    scen = load_scenario(p)
    assert scen.vehicle.mass == 1900.0


def test_out_that_is_a_file_is_bad_usage(tmp_path, capsys):
    f = tmp_path / "afile"
    f.write_text("x")
    rc, _, err = run_cli(capsys, ["run", str(SETPOINT), "--out", str(f), "--stop", "0.001"])
    line = one_line(err)
    assert rc == 2 and str(f) in line


def test_plot_of_a_damaged_metadata_file_is_bad_usage(tmp_path, capsys):
    (tmp_path / "metadata.json").write_text("{ not json")
    rc, _, err = run_cli(capsys, ["plot", str(tmp_path)])
    line = one_line(err)
    assert rc == 2 and str(tmp_path) in line


def test_crosscheck_stop_must_be_a_whole_number_of_steps(capsys):
    rc, _, err = run_cli(capsys, ["crosscheck", str(SETPOINT), "--stop", "0.00007"])
    assert rc == 2 and "whole number of steps" in one_line(err)


# -- results: a failed run leaves the previous results as they were ---------------------------------

UNSTABLE = BASE.replace("step = 5e-5 ", "step = 2e-4 ").replace("algorithm = \"gauss-seidel\"",
                                                                "algorithm = \"gauss-seidel\"\nallow_unstable_step = ALLOW")


def _unstable(tmp_path, allow: bool) -> Path:
    text = UNSTABLE.replace("ALLOW", "true" if allow else "false")
    # the PD first (it completes), then the sliding PD (it diverges: 2e-4 s > 2/G = 1.51e-4 s)
    i = text.index("[[runs]]")
    runs = text[i:]
    sl, pd = runs.split("[[runs]]")[1:3]
    text = text[:i] + "[[runs]]" + pd.split("[outputs]")[0] + "[[runs]]" + sl + "\n[outputs]\ntransient = 0.02\n"
    text = text.replace("stop = 5.0", "stop = 0.5")
    return scenario(tmp_path, text, "unstable.toml")


def test_a_failed_run_is_published_with_the_completed_one_as_one_new_set(tmp_path, capsys, fmus, monkeypatch):
    """Two runs; the second fails after the first has finished: the directory holds the new set whole (the
    completed run's new CSV, the failed run marked with its reason), never a mixture with the old set."""
    from subcontact.cosim.master import Master, MasterError
    out = tmp_path / "res"
    rc, _, err = run_cli(capsys, ["run", str(SETPOINT), "--stop", "0.01", "--out", str(out), "--quiet",
                                  "--no-figures", "--fmus", str(fmus)])
    assert rc == 0, err
    old_first = np.genfromtxt(out / "sliding_pd.csv", delimiter=",", names=True)
    calls = []
    real_run = Master.run

    def failing_second(self, *a, **kw):
        calls.append(1)
        if len(calls) == 2:
            raise MasterError("instance 'plant': fmi2DoStep at t = 0.005 s returned Error (injected)")
        return real_run(self, *a, **kw)

    monkeypatch.setattr(Master, "run", failing_second)
    rc, _, err = run_cli(capsys, ["run", str(SETPOINT), "--stop", "0.02", "--out", str(out), "--quiet",
                                  "--no-figures", "--fmus", str(fmus)])
    assert rc == 1 and "injected" in one_line(err)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["sliding_pd"]["status"] == "completed"
    assert summary["pd"]["status"].startswith("failed") and "injected" in summary["pd"]["status"]
    first = np.genfromtxt(out / "sliding_pd.csv", delimiter=",", names=True)
    # the completed run is the new 0.02 s one, not the old 0.01 s CSV left beside a new summary
    assert first["time"][-1] == pytest.approx(0.02) and old_first["time"][-1] == pytest.approx(0.01)
    assert len(first) == summary["sliding_pd"]["samples"]
    assert len(np.genfromtxt(out / "pd.csv", delimiter=",", names=True, ndmin=1)) == summary["pd"]["samples"]
    assert not list(tmp_path.glob(".res.partial-*"))


def test_allow_unstable_step_keeps_the_samples_before_the_divergence(tmp_path, capsys, fmus):
    p = _unstable(tmp_path, allow=True)
    out = tmp_path / "study"
    rc, _, err = run_cli(capsys, ["run", str(p), "--out", str(out), "--quiet", "--no-figures", "--fmus", str(fmus)])
    assert rc == 0, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["pd"]["status"] == "completed"
    assert summary["sliding_pd"]["status"].startswith("diverged at t = ")
    data = np.genfromtxt(out / "sliding_pd.csv", delimiter=",", names=True)
    assert np.all(np.isfinite(data["lambda"]))
    # the instability is visible: |lambda - 170| grows by orders of magnitude before the end
    e = np.abs(data["lambda"] - 170.0)
    assert e[-1] > 1e3 * max(e[len(e) // 10], 1e-3) or e[-1] > 1e6
    assert data["time"][-1] < 0.5


# -- FMU misuse -------------------------------------------------------------------------------------

@pytest.fixture()
def plant(fmus):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    path = str(fmus / "SubmarinePlant.fmu")
    md = read_model_description(path)
    s = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="misuse")
    s.instantiate(loggingOn=False)
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    vr = {v.name: v.valueReference for v in md.modelVariables}
    yield s, vr
    s.terminate()
    s.freeInstance()


def test_parameters_are_fixed_after_initialization(plant):
    s, vr = plant
    lam0 = s.getReal([vr["lambda"]])[0]
    with pytest.raises(FMICallException) as ei:
        s.setReal([vr["vehicle.mass"]], [1e6])
    assert ei.value.status == 3                               # fmi2Error (with a log line), the value ignored
    assert s.getReal([vr["vehicle.mass"]])[0] == 1862.87
    s.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-3)
    state = s.getFMUstate()
    s.setFMUstate(state)                                      # the restored model is the same model
    lam1 = s.getReal([vr["lambda"]])[0]
    assert math.isfinite(lam1) and abs(lam1 - lam0) < 1.0


def test_bad_step_size_is_refused_and_the_instance_stays_usable(plant):
    s, vr = plant
    for h in (0.0, -1e-3, float("nan")):
        with pytest.raises(FMICallException) as ei:
            s.doStep(currentCommunicationPoint=0.0, communicationStepSize=h)
        assert ei.value.status == 3   # fmi2Error (FMI 2.0: an invalid argument)
    s.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-3)
    assert s.getReal([vr["q.x"]])[0] == pytest.approx(2.0, abs=1e-9)


def test_step_at_the_wrong_time_is_refused(plant):
    s, _ = plant
    with pytest.raises(FMICallException):
        s.doStep(currentCommunicationPoint=5.0, communicationStepSize=1e-3)
    s.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-3)
    with pytest.raises(FMICallException):
        s.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-3)    # already past t = 0


def test_a_long_step_is_substepped_not_exploded(plant):
    """One doStep of 100 s with a large heave thrust: finite and plausible (terminal heave speed)."""
    s, vr = plant
    s.setReal([vr["u.Z"]], [1e4])
    s.doStep(currentCommunicationPoint=0.0, communicationStepSize=100.0)
    w = s.getReal([vr["v.w"]])[0]
    # quadratic drag balance: 1e4 + (W - B) = |Z_w| w + |Z_w|w|| w^2 (RexROV: 728.4, 1821.01)
    from subcontact.core.vehicle import load_vehicle
    veh = load_vehicle("rexrov")
    F = 1e4 + (veh.weight - veh.buoyancy)
    a, b = 1821.01, 728.4
    w_terminal = (-b + math.sqrt(b * b + 4 * a * F)) / (2 * a)
    assert w == pytest.approx(w_terminal, rel=1e-3)


def test_divergence_is_an_error_naming_the_plant(plant):
    s, vr = plant
    s.setReal([vr["u.Z"]], [1e306])
    with pytest.raises(FMICallException) as ei:
        for k in range(50):
            s.doStep(currentCommunicationPoint=k * 1.0, communicationStepSize=1.0)
    assert ei.value.status == 3   # fmi2Error: the instance cannot go on (the log names the plant)


def test_initial_pitch_at_the_singularity_is_an_invalid_parameter(fmus):
    code = _bad_param_script(fmus, "q0.theta", math.pi / 2)
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout.strip().splitlines()[-1])
    assert out["values"] == ["nan", "nan"] and out["status"] == 3
    assert any("q0.theta" in m and "89" in m for m in out["errors"]), out


def _bad_param_script(fmus, name, value):
    path = str(fmus / "SubmarinePlant.fmu")
    return f"""
import json
from ctypes import byref
from fmpy import extract, read_model_description
from fmpy.fmi1 import calloc, free
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
from fmpy.logging import addLoggerProxy
MSGS = []
cb = fmi2CallbackFunctions()
cb.logger = fmi2CallbackLoggerTYPE(lambda env, inst, st, cat, msg: MSGS.append((int(st), msg.decode())))
cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
addLoggerProxy(byref(cb))
md = read_model_description({path!r})
vr = {{v.name: v.valueReference for v in md.modelVariables}}
s = FMU2Slave(guid=md.guid, unzipDirectory=extract({path!r}), modelIdentifier=md.coSimulation.modelIdentifier,
              instanceName="bad")
s.instantiate(callbacks=cb, loggingOn=True); s.setupExperiment(startTime=0.0); s.enterInitializationMode()
s.setReal([vr[{name!r}]], [{value!r}])
from fmpy.fmi1 import FMICallException
try:
    s.exitInitializationMode()
    status = 0
except FMICallException as exc:      # FMI 2.0: an invalid parameter is fmi2Error here
    status = exc.status
vals = [str(x) for x in s.getReal([vr["lambda"], vr["q.x"]])]
print(json.dumps({{"values": vals, "errors": [m for st, m in MSGS if st >= 3], "status": status}}))
s.freeInstance()
"""


def test_invalid_parameters_give_nan_outputs_not_zeros(fmus):
    p = subprocess.run([sys.executable, "-c", _bad_param_script(fmus, "vehicle.mass", -1.0)],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout.strip().splitlines()[-1])
    assert out["values"] == ["nan", "nan"] and out["status"] == 3
    assert any("vehicle.mass" in m for m in out["errors"]), out


# -- --set overrides --------------------------------------------------------------------------------

def test_set_overrides_a_scenario_value_and_is_recorded(tmp_path, capsys, fmus):
    out = tmp_path / "o"
    rc, _, err = run_cli(capsys, ["run", str(SETPOINT), "--set", "experiment.step=1e-4", "--set",
                                  "runs.0.gains.k_d=150", "--stop", "0.01", "--out", str(out), "--quiet",
                                  "--no-figures", "--fmus", str(fmus)])
    assert rc == 0, err
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["scenario"]["experiment"]["step"] == 1e-4
    assert meta["scenario"]["runs"][0]["gains"]["k_d"] == 150.0
    assert meta["scenario"]["overrides"] == ["experiment.step=1e-4", "runs.0.gains.k_d=150"]
    data = np.genfromtxt(out / "sliding_pd.csv", delimiter=",", names=True)
    assert np.allclose(np.diff(data["time"]), 20 * 1e-4)        # decimation 20 of the new step


@pytest.mark.parametrize("item, words", [
    ("experiment.step=2e-4", ["stability bound", "0.0002"]),        # validated like the file
    ("experiment.algorithm=jacobi", ["quotes"]),                      # not a TOML value
    ("runs.5.gains.k_d=1", ["runs.5", "0..1"]),
    ("experiment.step", ["KEY=VALUE"]),
    ("wall.colour=1", ["wall.colour", "unknown key"]),
])
def test_bad_set_is_bad_usage_with_a_reason(capsys, item, words):
    rc, _, err = run_cli(capsys, ["run", str(SETPOINT), "--set", item])
    line = one_line(err)
    assert rc == 2
    for w in words:
        assert w in line, line
