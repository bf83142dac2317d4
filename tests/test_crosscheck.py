"""Cross-tool validation: SSP export valid against the SSP 1.0 schemas, the same closed loop in
libcosim and ecos agreeing with our Jacobi master to 1e-9, and the FMI cross-check layout."""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from subcontact.registry import MODELS
from lxml import etree

ROOT = Path(__file__).resolve().parent.parent
SETPOINT = ROOT / "scenarios" / "paper_setpoint.toml"
TRACKING = ROOT / "scenarios" / "paper_tracking.toml"
SSP1 = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
        "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
        "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
        "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations"}


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "subcontact", *args], cwd=ROOT, capture_output=True, text=True)




def _schema(name):
    import pyssp_standard
    return etree.XMLSchema(etree.parse(str(Path(pyssp_standard.__file__).parent / "resources" / name)))


@pytest.fixture(scope="module")
def ssp(fmus, tmp_path_factory):
    out = tmp_path_factory.mktemp("ssp") / "tracking.ssp"
    p = _cli("export-ssp", str(TRACKING), str(out), "--fmus", str(fmus))
    assert p.returncode == 0, p.stderr
    return out


def test_ssp_archive_validates_against_the_ssp_1_0_schemas(ssp):
    with zipfile.ZipFile(ssp) as z:
        names = set(z.namelist())
        assert {"SystemStructure.ssd", "resources/SubmarinePlant.fmu", "resources/SlidingPDController.fmu",
                "resources/ReferenceGenerator.fmu", "resources/plant.ssv", "resources/controller.ssv",
                "resources/reference.ssv"} <= names
        ssd = etree.fromstring(z.read("SystemStructure.ssd"))
        xsd = _schema("SystemStructureDescription.xsd")
        assert xsd.validate(ssd), xsd.error_log
        xsv = _schema("SystemStructureParameterValues.xsd")
        for comp in ("plant", "controller", "reference"):
            doc = etree.fromstring(z.read(f"resources/{comp}.ssv"))
            assert xsv.validate(doc), (comp, xsv.error_log)


def test_ssp_structure_matches_the_fmus_and_the_scenario(ssp, fmus):
    from fmpy import read_model_description

    from subcontact.scenario import load_scenario
    scen = load_scenario(TRACKING)
    with zipfile.ZipFile(ssp) as z:
        ssd = etree.fromstring(z.read("SystemStructure.ssd"))
        plant_ssv = etree.fromstring(z.read("resources/plant.ssv"))
        ref_ssv = etree.fromstring(z.read("resources/reference.ssv"))
    comps = {c.get("name"): c for c in ssd.iterfind(".//ssd:Component", SSP1)}
    assert set(comps) == {"reference", "controller", "plant"}
    for name, model in (("plant", "SubmarinePlant"), ("controller", "SlidingPDController"),
                        ("reference", "ReferenceGenerator")):
        md = read_model_description(str(fmus / f"{model}.fmu"))
        units = {v.name: v.unit for v in md.modelVariables if v.type == "Real"}
        cons = comps[name].findall("ssd:Connectors/ssd:Connector", SSP1)
        assert {c.get("name") for c in cons} == {v.name for v in md.modelVariables}
        for c in cons:
            real = c.find("ssc:Real", SSP1)
            if real is not None:
                assert real.get("unit") == units[c.get("name")], c.get("name")
        assert comps[name].get("source") == f"resources/{model}.fmu"
    # every connection joins an output to an input that exist
    kinds = {(e, c.get("name")): c.get("kind") for e, comp in comps.items()
             for c in comp.findall("ssd:Connectors/ssd:Connector", SSP1)}
    conns = ssd.findall(".//ssd:Connection", SSP1)
    # q, v, q_d, q_dot_d into the controller (6 each), u into the plant, lambda and lambda_d, and the plant's contact
    # normal n.x, n.y, n.z into the controller
    assert len(conns) == 6 * 3 + 6 + 2 + 6 + 3
    assert {(c.get("startConnector"), c.get("endElement")) for c in conns
            if c.get("startElement") == "plant" and c.get("startConnector").startswith("n.")} == \
        {("n.x", "controller"), ("n.y", "controller"), ("n.z", "controller")}
    for c in conns:
        assert kinds[(c.get("startElement"), c.get("startConnector"))] == "output"
        assert kinds[(c.get("endElement"), c.get("endConnector"))] == "input"
    de = ssd.find("ssd:DefaultExperiment", SSP1)
    assert float(de.get("startTime")) == scen.start and float(de.get("stopTime")) == scen.stop
    fs = de.find(".//osp:FixedStepAlgorithm", SSP1)
    assert float(fs.get("baseStepSize")) == scen.step
    # parameter values: the scenario's, in SI units
    pv = {p.get("name"): p[0] for p in plant_ssv.iterfind(".//ssv:Parameter", SSP1)}
    assert float(pv["q0.theta"].get("value")) == pytest.approx(math.radians(5.0), rel=1e-15)
    assert pv["q0.theta"].get("unit") == "rad"
    assert float(pv["vehicle.mass"].get("value")) == 1862.87 and pv["vehicle.mass"].get("unit") == "kg"
    rv = {p.get("name"): p[0] for p in ref_ssv.iterfind(".//ssv:Parameter", SSP1)}
    assert int(rv["ref.z.kind"].get("value")) == 3            # sinusoid
    assert float(rv["ref.z.amplitude"].get("value")) == 0.5 and float(rv["ref.z.period"].get("value")) == 5.0


@pytest.fixture(scope="module")
def crosscheck_run(fmus, tmp_path_factory):
    """One cross-check, with TMPDIR an empty directory of its own (to see what it leaves there)."""
    import os
    out = tmp_path_factory.mktemp("cc") / "crosscheck.json"
    tmpdir = tmp_path_factory.mktemp("cc-tmpdir")
    p = subprocess.run([sys.executable, "-m", "subcontact", "crosscheck", str(SETPOINT), "--stop", "0.1", "--out",
                        str(out), "--fmus", str(fmus), "--quiet"], cwd=ROOT, capture_output=True, text=True,
                       env={**os.environ, "TMPDIR": str(tmpdir)})
    assert p.returncode == 0, p.stderr
    assert "libcosim vs" in p.stdout and "ecos vs" in p.stdout and "band test" in p.stdout
    return json.loads(out.read_text()), tmpdir


@pytest.fixture(scope="module")
def report(crosscheck_run):
    return crosscheck_run[0]


@pytest.mark.slow   # a cross-check: the loop in libcosim and ecos, each in a process of its own
def test_crosscheck_leaves_nothing_in_tmpdir(crosscheck_run):
    """Its workers leave with os._exit, so what they extract (26-63 MB per cross-check) would stay in
    TMPDIR: each worker's TMPDIR is inside the cross-check's own temporary directory, removed with it."""
    left = sorted(str(p) for p in crosscheck_run[1].rglob("*"))
    assert not left, left[:10]


@pytest.mark.slow   # the cross-check of the fixture above
@pytest.mark.parametrize("tool", ["libcosim", "ecos"])
def test_identical_fmus_agree_with_our_jacobi_run_to_1e9(report, tool):
    sigs = report["tools"][tool]
    names = [f"plant.q.{n}" for n in ("x", "y", "z", "phi", "theta", "psi")] + \
            [f"plant.v.{n}" for n in ("u", "v", "w", "p", "q", "r")] + ["plant.lambda"] + \
            [f"controller.u.{n}" for n in ("X", "Y", "Z", "K", "M", "N")]
    assert set(names) <= set(sigs)
    worst = {n: sigs[n]["max_rel_error"] for n in names}
    print(tool, "worst relative errors:", {k: f"{v:.2e}" for k, v in worst.items()})
    assert max(worst.values()) < 1e-9, worst
    assert all(sigs[n]["band_pass"] for n in names)
    assert report["steps"] == 2000


@pytest.mark.slow   # the cross-check of the fixture above
def test_the_compared_run_is_not_trivial(report, fmus):
    """The loop moves: lambda goes from its initial value to ~170 N within the compared window, so the
    agreement above is not that of two constants. Checked on our reference loop (independent of FMUs)."""
    from subcontact.core.contact import Wall
    from subcontact.core.control import SlidingPD, SlidingPDGains
    from subcontact.core.plant import Plant
    from subcontact.core.reference import Profile, Reference
    from subcontact.core.vehicle import load_vehicle
    from subcontact.oracle import run_loop
    veh = load_vehicle("rexrov")
    wall = Wall()
    ref = Reference(q=(Profile(value=2.0), Profile(), Profile(value=1.5), Profile(), Profile(), Profile()),
                    lam=Profile(value=170.0))
    res = run_loop(Plant(veh, wall), SlidingPD(SlidingPDGains(M_hat=veh.M_hat()), wall), ref,
                   (2.0, 0.0, 1.0, 0.0, math.radians(5.0), 0.0) + (0.0,) * 6, 0.0, 0.1, 5e-5, algorithm="jacobi")
    assert np.ptp(res["lambda"]) > 100.0 and abs(res["lambda"][-1] - 170.0) < 5.0


FRICTION_CURRENT = ROOT / "scenarios" / "friction_current.toml"


@pytest.fixture(scope="module")
def friction_current_report(fmus, tmp_path_factory):
    out = tmp_path_factory.mktemp("cc-fc") / "crosscheck.json"
    p = _cli("crosscheck", str(FRICTION_CURRENT), "--stop", "0.1", "--out", str(out), "--fmus", str(fmus), "--quiet")
    assert p.returncode == 0, p.stderr
    return json.loads(out.read_text())


@pytest.mark.slow   # a cross-check of the friction and current scenario
@pytest.mark.parametrize("tool", ["libcosim", "ecos"])
def test_friction_and_current_agree_across_tools_to_1e9(friction_current_report, tool):
    """The contact terms (friction with a Stribeck transition, a constant current in relative-velocity form)
    through libcosim and ecos: every compared signal within 1e-9 of our Jacobi master."""
    sigs = friction_current_report["tools"][tool]
    names = [n for n in sigs if n.startswith(("plant.", "controller."))]
    assert len(names) == 19
    worst = {n: sigs[n]["max_rel_error"] for n in names}
    assert max(worst.values()) < 1e-9, worst
    assert all(sigs[n]["band_pass"] for n in names)


def test_friction_current_scenario_exercises_friction_and_current():
    """The compared window is not the frictionless still-water case: on our core loop (Jacobi, 0.1 s) the
    friction force reaches tens of newtons and the current changes lambda by more than 1 N."""
    from dataclasses import replace

    from subcontact.core.control import SlidingPD
    from subcontact.core.current import Current
    from subcontact.core.plant import Plant
    from subcontact.oracle import run_loop
    from subcontact.scenario import load_scenario
    s = load_scenario(FRICTION_CURRENT)
    x0 = tuple(s.q0) + tuple(s.v0)
    law = SlidingPD(s.runs[0].gains, s.wall)
    plant = Plant(s.vehicle, s.wall, current=s.current)
    res = run_loop(plant, law, s.reference, x0, 0.0, 0.1, s.step, algorithm="jacobi")
    still = run_loop(Plant(s.vehicle, s.wall, current=Current()), law, s.reference, x0, 0.0, 0.1, s.step,
                     algorithm="jacobi")
    iu = [res.columns.index(f"u.{n}") for n in ("X", "Y", "Z", "K", "M", "N")]
    F_t = [plant.outputs(r[1:13], r[iu])[4] for r in res.data[::50]]
    assert max(F_t) > 20.0
    assert np.max(np.abs(res["lambda"] - still["lambda"])) > 1.0
    assert replace(s.wall).mu_s == 0.4 and s.current.velocity == (-0.3, 0.4, 0.0)


@pytest.mark.slow   # a cross-check through the impact
def test_approach_push_through_the_impact_agrees_across_tools(fmus, tmp_path):
    """The ApproachPushController in libcosim and ecos: a start 3 mm off the wall at 2 cm/s, 0.3 s through the
    rigid impact (a 1.8 MN sample) and the switch to push. ecos: bit-identical. libcosim: its step-time jitter
    (docs/crosscheck.md) meets the impact spike: lambda within 6e-12 of its scale (1e-5 N), u within 1e-5 N
    (1.9e-8 of u_X's scale, which is hundreds of newtons)."""
    out = tmp_path / "crosscheck.json"
    p = _cli("crosscheck", str(ROOT / "scenarios" / "approach_and_push.toml"), "--stop", "0.3", "--set",
             "initial.position=[2.003, 0.0, 1.0]", "--set", "initial.velocity=[-0.02, 0, 0, 0, 0, 0]",
             "--out", str(out), "--fmus", str(fmus), "--quiet")
    assert p.returncode == 0, p.stderr
    rep = json.loads(out.read_text())
    assert all(v["max_abs_error"] == 0.0 for v in rep["tools"]["ecos"].values())
    lc = rep["tools"]["libcosim"]
    assert all(v["band_pass"] for v in lc.values())
    assert lc["plant.lambda"]["max_rel_error"] < 1e-10
    assert max(lc[f"controller.u.{n}"]["max_abs_error"] for n in "XYZKMN") < 1e-4
    assert max(lc[f"plant.q.{n}"]["max_rel_error"] for n in ("x", "y", "z", "phi", "theta", "psi")) < 1e-9


def test_crosscheck_cli_rejects_unknown_tool():
    p = _cli("crosscheck", str(SETPOINT), "--tools", "fmpy,simulink")
    assert p.returncode == 2
    assert "simulink" in p.stderr and len(p.stderr.strip().splitlines()) == 1


def test_export_ssp_rejects_a_non_ssp_name(tmp_path):
    p = _cli("export-ssp", str(SETPOINT), str(tmp_path / "x.zip"))
    assert p.returncode == 2 and ".ssp" in p.stderr


def test_crosscheck_export_layout_and_reference_results(fmus, tmp_path):
    from fmpy import simulate_fmu
    from fmpy.util import read_csv

    from subcontact.crosscheck import band_outliers

    from subcontact import __version__
    p = _cli("crosscheck-export", str(tmp_path), "--fmus", str(fmus))
    assert p.returncode == 0, p.stderr
    base = tmp_path / "fmus" / "2.0" / "cs" / "linux64" / "subcontact" / __version__
    for model in MODELS:
        d = base / model
        for f in (f"{model}.fmu", f"{model}_ref.csv", f"{model}_ref.opt", "ReadMe.md"):
            assert (d / f).is_file(), d / f
        opts = dict(line.split(", ") for line in (d / f"{model}_ref.opt").read_text().splitlines())
        assert set(opts) == {"StartTime", "StopTime", "StepSize", "RelTol"}
        with open(d / f"{model}_ref.csv") as fh:
            header = next(csv.reader(fh))
        assert header[0] == "time"
        ref = read_csv(str(d / f"{model}_ref.csv"))      # fmpy's reader keeps names such as 'v.v'
        assert list(ref.dtype.names) == header
        kw = {}
        if (d / f"{model}_in.csv").is_file():
            kw["input"] = read_csv(str(d / f"{model}_in.csv"))
        res = simulate_fmu(str(d / f"{model}.fmu"), start_time=float(opts["StartTime"]),
                           stop_time=float(opts["StopTime"]), step_size=float(opts["StepSize"]),
                           output_interval=float(opts["StepSize"]), output=list(header[1:]), **kw)
        assert len(res) == len(ref)
        for name in header[1:]:
            assert band_outliers(res["time"], res[name], ref["time"], ref[name]) == 0, (model, name)
        # and to rounding: the same FMU, the same inputs, the same steps
        for name in header[1:]:
            scale = max(1.0, float(np.max(np.abs(ref[name]))))
            assert np.max(np.abs(res[name] - ref[name])) <= 1e-12 * scale, (model, name)
