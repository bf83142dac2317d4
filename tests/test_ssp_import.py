"""SSP in: `subcontact run SYSTEM.ssp [--scenario FILE]`.

* our export round-trips bit-identically (export-ssp, then run, gives the scenario's CSV);
* a hand-written SSP 1.0 archive using the standard's features for fixed-step co-simulation
  (components, connections, an .ssv parameter set and inline ParameterValues bound with
  ParameterBinding, DefaultExperiment with the OSP FixedStepAlgorithm step, units) runs, and gives the
  numbers of the same loop run from a scenario;
* unsupported features are refused by name, exit 2.
"""

from __future__ import annotations

import math
import zipfile
from pathlib import Path

import numpy as np
import pytest

from subcontact import cli

REPO = Path(__file__).resolve().parent.parent
SETPOINT = REPO / "scenarios" / "paper_setpoint.toml"
Q = ("x", "y", "z", "phi", "theta", "psi")
V = ("u", "v", "w", "p", "q", "r")
U = ("X", "Y", "Z", "K", "M", "N")


def _run(capsys, *args):
    rc = cli.main(list(args))
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


@pytest.mark.parametrize("run", ["sliding_pd", "pd"])
def test_export_then_run_is_bit_identical(tmp_path, fmus, capsys, run):  # noqa: F811
    ssp = tmp_path / "loop.ssp"
    common = ["--stop", "0.1", "--quiet", "--no-figures", "--fmus", str(fmus.dir)]
    assert _run(capsys, "export-ssp", str(SETPOINT), str(ssp), "--run", run, "--fmus", str(fmus.dir))[0] == 0
    rc, _, err = _run(capsys, "run", str(ssp), "--scenario", str(SETPOINT), "--out", str(tmp_path / "a"), *common)
    assert rc == 0, err
    rc, _, err = _run(capsys, "run", str(SETPOINT), "--out", str(tmp_path / "b"), *common)
    assert rc == 0, err
    a = (tmp_path / "a" / f"{run}.csv").read_bytes()
    assert a == (tmp_path / "b" / f"{run}.csv").read_bytes()
    assert len(a.splitlines()) == 102      # header + 101 rows


def _hand_written_ssd(reference: str, controller: str, plant: str, extra_connection: str = "",
                      extra_system: str = "") -> str:
    con = []
    for n in Q:
        con += [("reference", f"q_d.{n}", "controller", f"q_d.{n}"),
                ("reference", f"q_dot_d.{n}", "controller", f"q_dot_d.{n}"),
                ("plant", f"q.{n}", "controller", f"q.{n}")]
    con += [("plant", f"v.{n}", "controller", f"v.{n}") for n in V]
    con += [("plant", "lambda", "controller", "lambda"), ("reference", "lambda_d", "controller", "lambda_d")]
    con += [("controller", f"u.{n}", "plant", f"u.{n}") for n in U]
    cons = "\n".join(f'      <ssd:Connection startElement="{a}" startConnector="{b}" endElement="{c}" '
                     f'endConnector="{d}"/>' for a, b, c, d in con)
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
    xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"
    xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations" version="1.0" name="handmade">
  <ssd:System name="handmade" description="PD set-point loop, written by hand">
    <ssd:Elements>
      <ssd:Component name="reference" source="resources/{reference}">
        <ssd:ParameterBindings>
          <ssd:ParameterBinding>
            <ssd:ParameterValues>
              <ssv:ParameterSet version="1.0" name="refs">
                <ssv:Parameters>
                  <ssv:Parameter name="ref.x.value"><ssv:Real value="2.0" unit="m"/></ssv:Parameter>
                  <ssv:Parameter name="ref.z.value"><ssv:Real value="1.5" unit="m"/></ssv:Parameter>
                  <ssv:Parameter name="ref.lambda.value"><ssv:Real value="170.0" unit="N"/></ssv:Parameter>
                  <ssv:Parameter name="ref.z.kind"><ssv:Integer value="0"/></ssv:Parameter>
                </ssv:Parameters>
              </ssv:ParameterSet>
            </ssd:ParameterValues>
          </ssd:ParameterBinding>
        </ssd:ParameterBindings>
      </ssd:Component>
      <ssd:Component name="controller" source="resources/{controller}"/>
      <ssd:Component name="plant" source="resources/{plant}" type="application/x-fmu-sharedlibrary">
        <ssd:ParameterBindings>
          <ssd:ParameterBinding source="resources/plant.ssv"/>
        </ssd:ParameterBindings>
      </ssd:Component>
      {extra_system}
    </ssd:Elements>
    <ssd:Connections>
{cons}
{extra_connection}
    </ssd:Connections>
  </ssd:System>
  <ssd:DefaultExperiment startTime="0.0" stopTime="0.1">
    <ssd:Annotations>
      <ssc:Annotation type="com.opensimulationplatform">
        <osp:Algorithm><osp:FixedStepAlgorithm baseStepSize="5e-05"/></osp:Algorithm>
      </ssc:Annotation>
    </ssd:Annotations>
  </ssd:DefaultExperiment>
</ssd:SystemStructureDescription>
"""


PLANT_SSV = f"""<?xml version="1.0" encoding="UTF-8"?>
<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" version="1.0" name="plant">
  <ssv:Parameters>
    <ssv:Parameter name="q0.theta"><ssv:Real value="{math.radians(5.0)!r}" unit="rad"/></ssv:Parameter>
  </ssv:Parameters>
</ssv:ParameterSet>
"""


def _archive(path: Path, fmus, ssd: str) -> Path:
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("SystemStructure.ssd", ssd)
        z.writestr("resources/plant.ssv", PLANT_SSV)
        for m in ("ReferenceGenerator", "PDController", "SubmarinePlant"):
            z.write(fmus.path[m], f"resources/{m}.fmu")
    return path


def _ssd(**kw) -> str:
    return _hand_written_ssd("ReferenceGenerator.fmu", "PDController.fmu", "SubmarinePlant.fmu", **kw)


def test_hand_written_ssp_runs_and_matches_the_scenario(tmp_path, fmus, capsys):  # noqa: F811
    """Jacobi (from --scenario; the SSP's own loop has no tear point): the PD loop of paper_setpoint."""
    ssp = _archive(tmp_path / "hand.ssp", fmus, _ssd())
    jac = tmp_path / "jacobi.toml"
    jac.write_text(SETPOINT.read_text().replace('algorithm = "gauss-seidel"', 'algorithm = "jacobi"'))
    rc, _, err = _run(capsys, "run", str(ssp), "--scenario", str(jac), "--out", str(tmp_path / "a"), "--quiet",
                      "--no-figures", "--fmus", str(fmus.dir))
    assert rc == 0, err
    rc, _, err = _run(capsys, "run", str(jac), "--stop", "0.1", "--out", str(tmp_path / "b"), "--quiet",
                      "--no-figures", "--fmus", str(fmus.dir))
    assert rc == 0, err
    a = np.genfromtxt(tmp_path / "a" / "handmade.csv", delimiter=",", names=True)
    b = np.genfromtxt(tmp_path / "b" / "pd.csv", delimiter=",", names=True)
    assert len(a) == len(b) == 101
    # our FMUs have their roles by identity: the paper loop's columns
    for name in ("lambda", "qz", "qtheta", "uX"):
        assert np.array_equal(a[name], b[name]), name
    assert abs(a["qtheta"][0] - math.radians(5.0)) < 1e-15 and np.ptp(a["lambda"]) > 10


def test_hand_written_ssp_loop_is_torn_by_role(tmp_path, fmus, capsys):  # noqa: F811
    """No annotation: our FMUs' roles come from their identity, and plant.lambda -> controller.lambda is torn
    as the default system tears it, so Gauss-Seidel runs it (before: refused as an algebraic loop)."""
    ssp = _archive(tmp_path / "hand.ssp", fmus, _ssd())
    rc, _, err = _run(capsys, "run", str(ssp), "--out", str(tmp_path / "o"), "--quiet", "--fmus", str(fmus.dir))
    assert rc == 0, err
    import json
    s = json.loads((tmp_path / "o" / "summary.json").read_text())["handmade"]
    assert "note" not in s and s["status"] == "completed" and np.isfinite(s["final_error"]["lambda"])


@pytest.mark.parametrize("feature, kw", [
    ("LinearTransformation", {"extra_connection": '<ssd:Connection startElement="plant" startConnector="q.x" '
                              'endElement="controller" endConnector="q_d.x"><ssc:LinearTransformation factor="2"/>'
                              '</ssd:Connection>'}),
    ("nested System 'sub'", {"extra_system": '<ssd:System name="sub"/>'}),
    ("signal dictionaries", {"extra_system": '<ssd:SignalDictionaryReference name="d" dictionary="x"/>'}),
    ("System's own connectors", {"extra_connection": '<ssd:Connection startConnector="in" endElement="plant" '
                                 'endConnector="u.X"/>'}),
])
def test_unsupported_ssp_features_are_refused_by_name(tmp_path, fmus, capsys, feature, kw):  # noqa: F811
    ssp = _archive(tmp_path / "bad.ssp", fmus, _ssd(**kw))
    rc, _, err = _run(capsys, "run", str(ssp), "--out", str(tmp_path / "o"), "--quiet", "--fmus", str(fmus.dir))
    assert rc == 2 and feature in err and "not supported" in err, err
    assert not (tmp_path / "o").exists()
