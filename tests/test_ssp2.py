"""SSP 2.0 with FMI 3.0 components: `subcontact export-ssp SCENARIO OUT.ssp --ssp 2`, `subcontact run OUT.ssp`.

* the FMI 3.0 paper loop (reference, sliding PD on its input clock, plant), the mixed loop (FMI 2.0 plant
  beside the FMI 3.0 controller and reference) and the five-FMU realistic loop in FMI 3.0 (thrusters with
  f[n_slots], sensors) exported to SSP 2.0, imported and run give the scenario's CSV byte for byte;
* the archive is valid against the SSP 2.0 schemas pyssp-standard ships, and our structural checks hold:
  namespaces and version, every connector's kind and type against the FMU's variable, array dimensions
  (size, the structural parameter's sizeConnector), the clock connectors, clocked connectors, the System
  clock connector with the controller's interval, connection indices, SSV 2.0 array values;
* damaged SSP 2.0 input is refused in one line naming the archive, the element and the attribute;
* SSP 1.0 refuses FMI 3.0 components with the way to export them; fmpy's validate_fmu finds nothing in the
  FMUs the archive carries.
"""

from __future__ import annotations

import re
import zipfile
from pathlib import Path

import pytest
from lxml import etree

from fmi3_builds import paper_system
from subcontact import cli

pytestmark = pytest.mark.slow           # builds 14 FMUs, runs several loops

ROOT = Path(__file__).resolve().parent.parent
SETPOINT = ROOT / "scenarios" / "paper_setpoint.toml"
REALISTIC = ROOT / "scenarios" / "realistic_setpoint.toml"
NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues"}
FLOATS = ("Float64", "Real")

def _paper(tmp: Path, plant_fmi: int) -> Path:
    """paper_setpoint with its loop of our FMI 3.0 FMUs (the plant FMI ``plant_fmi``), 0.1 s."""
    base = SETPOINT.read_text().replace("stop = 5.0", "stop = 0.1")
    p = tmp / f"paper_fmi3_plant{plant_fmi}.toml"
    p.write_text(base.replace("[outputs]", paper_system(3, 3, plant_fmi, step="1e-4")
                              + "\n[outputs]"))
    return p


def _realistic(tmp: Path) -> Path:
    """realistic_setpoint with every component an FMI 3.0 FMU, 0.05 s."""
    s = REALISTIC.read_text().replace("stop = 5.0", "stop = 0.05")
    s = re.sub(r'(\nfmu = "(ReferenceGenerator|SlidingPDController|Thrusters|Sensors|SubmarinePlant)"[^\n]*)',
               r"\1\nfmi = 3", s)
    p = tmp / "realistic_fmi3.toml"
    p.write_text(s)
    return p


@pytest.fixture(scope="module")
def fmu_dir(tmp_path_factory):
    """Our FMI 2.0 standalone FMUs (every model: export-ssp --fmus checks them all) and beside them, in the
    directory the scenario key ``fmi = 3`` reads, the FMI 3.0 builds."""
    from subcontact.assembly import fmi3_dir
    from subcontact.build import build_all
    from subcontact.build_fmi3 import build_all3
    d = tmp_path_factory.mktemp("ssp2") / "fmus"
    build_all(d, kind="standalone", platforms=["linux64"])
    build_all3(fmi3_dir(d), platforms=("x86_64-linux",))
    return d


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    return tmp_path_factory.mktemp("ssp2-work")


def _cli(capsys, *args):
    rc = cli.main([str(a) for a in args])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def _export(capsys, scen: Path, out: Path, fmu_dir: Path) -> Path:
    if not out.exists():
        rc, _, err = _cli(capsys, "export-ssp", scen, out, "--fmus", fmu_dir, "--ssp", "2")
        assert rc == 0, err
    return out


def _run(capsys, what: Path, out: Path, fmu_dir: Path, *extra) -> Path:
    rc, _, err = _cli(capsys, "run", what, *extra, "--out", out, "--quiet", "--no-figures", "--fmus", fmu_dir)
    assert rc == 0, err
    return out


@pytest.mark.parametrize("plant_fmi", [3, 2])
def test_fmi3_paper_loop_through_ssp2_is_the_scenarios_run_bit_for_bit(capsys, fmu_dir, work, plant_fmi):
    from subcontact.ssp import ssp_scenario
    scen = _paper(work, plant_fmi)
    ssp = _export(capsys, scen, work / f"paper{plant_fmi}.ssp", fmu_dir)
    a = _run(capsys, scen, work / f"scen{plant_fmi}", fmu_dir) / "sliding_pd.csv"
    b = _run(capsys, ssp, work / f"ssp{plant_fmi}", fmu_dir, "--scenario", scen) / "sliding_pd.csv"
    assert a.read_bytes() == b.read_bytes()
    assert len(a.read_text().splitlines()) == 102            # header + 0.1 s at 1 ms rows
    # without the scenario file (no decimation): every row, and the rows the scenario kept are its rows
    c = _run(capsys, ssp, work / f"bare{plant_fmi}", fmu_dir) / "sliding_pd.csv"
    rows_a, rows_c = a.read_text().splitlines(), c.read_text().splitlines()
    assert rows_c[0] == rows_a[0] and len(rows_c) == 2002 and rows_c[1::20] == rows_a[1:]
    # the steps came back: the controller's from its clock connection, the reference's from our annotation
    imported = ssp_scenario(ssp, work / f"imp{plant_fmi}")
    steps = {c.name: c.step for c in imported.system.components}
    assert steps == {"reference": 1e-4, "controller": 1e-4, "plant": None}


def test_fmi3_realistic_loop_through_ssp2_is_the_scenarios_run_bit_for_bit(capsys, fmu_dir, work):
    scen = _realistic(work)
    ssp = _export(capsys, scen, work / "realistic.ssp", fmu_dir)
    a = _run(capsys, scen, work / "real_scen", fmu_dir) / "sliding_pd.csv"
    b = _run(capsys, ssp, work / "real_ssp", fmu_dir, "--scenario", scen) / "sliding_pd.csv"
    assert a.read_bytes() == b.read_bytes() and len(a.read_text().splitlines()) == 52


def _schema(name: str):
    import pyssp_standard
    xsd = Path(pyssp_standard.__file__).parent / "resources" / "ssp2" / name
    return etree.XMLSchema(etree.parse(str(xsd)))


def _members(ssp: Path) -> dict[str, bytes]:
    with zipfile.ZipFile(ssp) as z:
        return {n: z.read(n) for n in z.namelist()}


def test_ssp2_archives_are_valid_and_describe_the_fmus(capsys, fmu_dir, work):
    from fmpy import read_model_description
    xsd, xsv = _schema("SystemStructureDescription.xsd"), _schema("SystemStructureParameterValues.xsd")
    for ssp in (_export(capsys, _paper(work, 2), work / "paper2.ssp", fmu_dir),
                _export(capsys, _realistic(work), work / "realistic.ssp", fmu_dir)):
        m = _members(ssp)
        ssd = etree.fromstring(m["SystemStructure.ssd"])
        assert xsd.validate(ssd), xsd.error_log
        assert ssd.tag == f"{{{NS['ssd']}}}SystemStructureDescription" and ssd.get("version") == "2.0"
        for name in m:
            if name.endswith(".ssv"):
                doc = etree.fromstring(m[name])
                assert xsv.validate(doc), (name, xsv.error_log)
                assert doc.tag == f"{{{NS['ssv']}}}ParameterSet" and doc.get("version") == "2.0"
        for comp in ssd.iterfind(".//ssd:Component", NS):
            path = work / f"{ssp.stem}-{comp.get('name')}.fmu"
            path.write_bytes(m[comp.get("source")])
            _check_connectors(comp, read_model_description(str(path)))


def _check_connectors(comp, md) -> None:
    """Our structural check of one component: every input, output, (structural, calculated) parameter and
    clock is a connector of its causality, type, unit, dimensions and clocks."""
    want = {v.name: v for v in md.modelVariables
            if v.causality in ("input", "output", "parameter", "structuralParameter", "calculatedParameter")}
    cons = {c.get("name"): c for c in comp.iterfind("ssd:Connectors/ssd:Connector", NS)}
    assert set(cons) == set(want), comp.get("name")
    by_vr = {v.valueReference: v.name for v in md.modelVariables}
    for name, c in cons.items():
        v = want[name]
        assert c.get("kind") == v.causality, name
        types = [k for k in c if etree.QName(k).namespace == NS["ssc"] and etree.QName(k).localname != "Dimension"]
        assert len(types) == 1 and etree.QName(types[0]).localname == ("Real" if v.type == "Real" else v.type), name
        if v.type in FLOATS:
            assert types[0].get("unit") == v.unit, name
        if v.type == "Clock":
            assert types[0].attrib == {"intervalVariability": v.intervalVariability}, name
        dims = c.findall("ssc:Dimension", NS)
        assert len(dims) == len(v.dimensions), name
        for d, fd in zip(dims, v.dimensions):
            if fd.start is not None:
                assert d.attrib == {"size": str(fd.start)}, name
            else:
                assert d.attrib == {"sizeConnector": by_vr[fd.valueReference]}, name
                assert cons[d.get("sizeConnector")].get("kind") == "structuralParameter"
        assert [k.get("name") for k in c.findall("ssd:Clock", NS)] == [k.name for k in (v.clocks or ())], name


def test_ssp2_clocks_indices_and_array_values(capsys, fmu_dir, work):
    from subcontact.scenario import load_scenario
    scen_path = _paper(work, 2)
    m = _members(_export(capsys, scen_path, work / "paper2.ssp", fmu_dir))
    ssd = etree.fromstring(m["SystemStructure.ssd"])
    comps = {c.get("name"): c for c in ssd.iterfind(".//ssd:Component", NS)}
    ctrl = {c.get("name"): c for c in comps["controller"].iterfind("ssd:Connectors/ssd:Connector", NS)}
    assert ctrl["sample"].get("kind") == "input" and ctrl["sample"].find("ssc:Clock", NS) is not None
    assert [c.get("name") for c in ctrl["u"].findall("ssd:Clock", NS)] == ["sample"]
    assert ctrl["u"].find("ssc:Dimension", NS).get("size") == "6"
    # the System's clock connector: the controller's interval (its step), connected from its clock
    sys_con = ssd.findall("ssd:System/ssd:Connectors/ssd:Connector", NS)
    assert [(c.get("name"), c.get("kind")) for c in sys_con] == [("controller.sample", "output")]
    assert sys_con[0].find("ssc:Clock", NS).attrib == {"intervalVariability": "fixed", "intervalDecimal": "0.0001"}
    conns = ssd.findall("ssd:System/ssd:Connections/ssd:Connection", NS)
    clock = [c for c in conns if c.get("startConnector") == "sample"]
    assert [c.attrib for c in clock] == [{"startElement": "controller", "startConnector": "sample",
                                          "endConnector": "controller.sample"}]
    # the FMI 2.0 plant's scalars q.x .. q.psi into the FMI 3.0 array q, one element each, counted from 1
    q_in = [(c.get("startConnector"), c.get("endIndices")) for c in conns
            if c.get("endElement") == "controller" and c.get("endConnector") == "q"]
    assert q_in == [(f"q.{n}", str(i)) for i, n in enumerate(("x", "y", "z", "phi", "theta", "psi"), 1)]
    u_out = [(c.get("startIndices"), c.get("endConnector")) for c in conns if c.get("startConnector") == "u"]
    assert u_out == [(str(i), f"u.{n}") for i, n in enumerate("XYZKMN", 1)]
    whole = [c for c in conns if c.get("startElement") == "reference" and c.get("startConnector") == "q_d"]
    assert len(whole) == 1 and "startIndices" not in whole[0].attrib and "endIndices" not in whole[0].attrib
    # SSV 2.0: the controller's M_hat whole (6 values, the scenario's M_v diagonal), expected_step its step
    ssv = etree.fromstring(m["resources/controller.ssv"])
    pars = {p.get("name"): p for p in ssv.iterfind(".//ssv:Parameter", NS)}
    scen = load_scenario(scen_path)
    from subcontact.core.vehicle import load_vehicle
    mv = load_vehicle("rexrov").M_v()
    m_hat = pars["M_hat"].find("ssv:Float64", NS).get("value").split()
    assert [float(x) for x in m_hat] == [float(mv[i][i]) for i in range(6)]
    assert pars["M_hat"].find("ssc:Dimension", NS).get("size") == "6"
    assert float(pars["expected_step"].find("ssv:Float64", NS).get("value")) == 1e-4
    assert pars["expected_step"].find("ssv:Float64", NS).get("unit") == "s"
    assert scen.step == 5e-5


def _rewrite(src: Path, dst: Path, member: str, old: str, new: str, count: int = 1) -> Path:
    m = _members(src)
    text = m[member].decode()
    assert old in text, old
    m[member] = text.replace(old, new, count).encode()
    with zipfile.ZipFile(dst, "w") as z:
        for n, data in m.items():
            z.writestr(n, data)
    return dst


CTRL_Q = '<ssd:Connector name="q" kind="input">\n            <ssc:Float64/>\n            <ssc:Dimension size="6"/>'
BAD = [
    ("dimension", "SystemStructure.ssd", CTRL_Q, CTRL_Q.replace('size="6"', 'size="5"'),
     r"Component 'controller': Connector 'q': Dimension size '5', the FMU's q has 6 elements"),
    ("no-dimension", "SystemStructure.ssd", CTRL_Q, CTRL_Q.replace('\n            <ssc:Dimension size="6"/>', ""),
     r"Component 'controller': Connector 'q': 0 Dimension elements, the FMU's variable has 1 dimension"),
    ("clock", "SystemStructure.ssd", '<ssc:Float64 unit="N"/>\n            <ssd:Clock name="sample"/>',
     '<ssc:Float64 unit="N"/>', r"Component 'controller': Connector 'lambda': Clock none, the FMU's variable "
                                r"is clocked by sample"),
    ("kind", "SystemStructure.ssd", '<ssd:Connector name="sample" kind="input">',
     '<ssd:Connector name="sample" kind="parameter">',
     r"Component 'controller': Connector 'sample': kind 'parameter', the FMU's causality is 'input'"),
    ("type", "SystemStructure.ssd", CTRL_Q, CTRL_Q.replace("<ssc:Float64/>", "<ssc:Int32/>"),
     r"Component 'controller': Connector 'q': type Int32, the FMU's variable is Float64"),
    ("indices", "SystemStructure.ssd", 'endConnector="q" endIndices="1"', 'endConnector="q" endIndices="1 1"',
     r"Connection plant\.q\.x -> controller\.q: endIndices '1 1': give one index counted from 1"),
    ("interval", "SystemStructure.ssd", 'intervalDecimal="0.0001"', 'intervalDecimal="0.0002"',
     r"System 'paper_setpoint': Connector 'controller\.sample': intervalDecimal 0\.0002 s, but Component "
     r"'controller' has the parameter expected_step = 0\.0001 s"),
    ("no-interval", "SystemStructure.ssd", ' intervalDecimal="0.0001"', "",
     r"Connector 'controller\.sample': ssc:Clock has no intervalDecimal \(the interval of controller\.sample\)"),
    ("to-a-clock", "SystemStructure.ssd", '<ssd:Connection startElement="controller" startConnector="sample" ',
     '<ssd:Connection startElement="reference" startConnector="lambda_d" endElement="controller" '
     'endConnector="sample"/><ssd:Connection startElement="controller" startConnector="sample" ',
     r"connection reference\.lambda_d -> controller\.sample: controller\.sample is a clock; the master drives "
     r"input clocks from their intervals"),
    ("version", "SystemStructure.ssd", 'version="2.0"', 'version="3.0"',
     r"SystemStructure\.ssd: expected an SSP 1\.0 or 2\.0 SystemStructureDescription, got "
     r"SystemStructureDescription version '3\.0'"),
    ("schema", "SystemStructure.ssd", '<ssc:Dimension size="6"/>', '<ssc:Dimension size="six"/>',
     r"SystemStructure\.ssd: not valid SSP 2\.0 \(SystemStructureDescription\.xsd\), line \d+: .*size"),
    ("ssv-values", "resources/controller.ssv", 'value="2642.66 3084.87', 'value="3084.87',
     r"resources/controller\.ssv: parameter 'M_hat': Float64 value: 5 values for the Dimension size 6 "
     r"\(6 values\)"),
    ("ssv-value", "resources/controller.ssv", 'value="2642.66 ', 'value="INF ',
     r"resources/controller\.ssv: parameter 'M_hat': Real value 'INF' is not a finite number"),
    ("ssv-schema", "resources/controller.ssv", 'value="2642.66 ', 'value="lots ',
     r"resources/controller\.ssv: not valid SSP 2\.0 \(SystemStructureParameterValues\.xsd\), line \d+: Element "
     r"'\{http://ssp-standard\.org/SSP1/SystemStructureParameterValues\}Float64', attribute 'value': 'lots'"),
]


@pytest.mark.parametrize("case", BAD, ids=[c[0] for c in BAD])
def test_bad_ssp2_input_is_refused_in_one_line(capsys, fmu_dir, work, case):
    _, member, old, new, msg = case
    src = _export(capsys, _paper(work, 2), work / "paper2.ssp", fmu_dir)
    bad = _rewrite(src, work / f"bad-{case[0]}.ssp", member, old, new)
    rc, _, err = _cli(capsys, "run", bad, "--out", work / f"bad-{case[0]}", "--quiet", "--no-figures",
                      "--fmus", fmu_dir)
    assert rc == 2, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith(f"subcontact: error: {bad}: "), err
    assert re.search(msg, lines[0]), lines[0]
    assert "Traceback" not in err


def test_ssp1_refuses_fmi3_components_and_names_the_way(capsys, fmu_dir, work):
    rc, _, err = _cli(capsys, "export-ssp", _paper(work, 3), work / "one.ssp", "--fmus", fmu_dir)
    assert rc == 2 and not (work / "one.ssp").exists()
    assert ("component 'reference' is an FMI 3.0 FMU (ReferenceGenerator.fmu): SSP 1.0 has no array, clock or "
            "FMI 3.0 type connectors; export SSP 2.0 (--ssp 2)") in err


def test_fmpy_validates_the_fmus_the_ssp2_archive_carries(capsys, fmu_dir, work):
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu
    versions = []
    for ssp in (_export(capsys, _realistic(work), work / "realistic.ssp", fmu_dir),
                _export(capsys, _paper(work, 2), work / "paper2.ssp", fmu_dir)):
        m = _members(ssp)
        for n in (n for n in m if n.endswith(".fmu")):
            p = work / f"validate-{ssp.stem}-{Path(n).name}"
            p.write_bytes(m[n])
            assert validate_fmu(str(p)) == [], n
            versions.append(read_model_description(str(p)).fmiVersion)
    assert sorted(versions) == ["2.0"] + ["3.0"] * 7        # 5 FMI 3.0; the mixed loop's FMI 2.0 plant and 2


def test_check_fmu_takes_fmi3_cosimulation_fmus_and_checks_their_binary(fmu_dir, work):
    from subcontact.assembly import fmi3_dir
    from subcontact.fmucheck import FMI3_CS_FUNCTIONS
    from subcontact.fmustore import FMUError, check_fmu
    good = fmi3_dir(fmu_dir) / "SubmarinePlant.fmu"
    check_fmu(good, binaries=True)
    # the FMI 2.0 plant's binary in the FMI 3.0 plant's place: no fmi3* function
    bad = work / "SubmarinePlant3-fmi2-binary.fmu"
    with zipfile.ZipFile(good) as zin, zipfile.ZipFile(fmu_dir / "SubmarinePlant.fmu") as z2, \
            zipfile.ZipFile(bad, "w") as zout:
        for n in zin.namelist():
            data = z2.read("binaries/linux64/SubmarinePlant.so") if n.endswith(".so") else zin.read(n)
            zout.writestr(n, data)
    with pytest.raises(FMUError, match=rf"binaries/x86_64-linux/SubmarinePlant\.so: the binary does not export "
                                       rf"{len(FMI3_CS_FUNCTIONS)} of the {len(FMI3_CS_FUNCTIONS)} FMI 3\.0 "
                                       rf"functions \(fmi3GetVersion"):
        check_fmu(bad, binaries=True)


def test_random_mutations_of_an_ssp2_archive(capsys, fmu_dir, work, tmp_path):
    """test_ssp_fuzz's seeded mutations (hostile attribute values, elements removed or duplicated, bytes
    flipped) on the mixed loop's SSP 2.0 archive: each runs or is refused in one line, never a traceback."""
    import random

    from test_ssp_fuzz import SEED, random_case, run_case
    src = _export(capsys, _paper(work, 2), work / "paper2.ssp", fmu_dir)
    rng = random.Random(SEED + 2)
    codes = []
    for i in range(40):
        path = random_case(rng, src, tmp_path / f"case{i}.ssp")
        codes.append(run_case(capsys, path, tmp_path / f"out{i}", fmu_dir, f"SSP 2.0 random case {i}")[0])
    assert 2 in codes and 0 in codes, codes


def _strip_ours(src: Path, dst: Path) -> Path:
    """The archive without our org.subcontact annotations (roles, the delayed connection, steps, the run's
    name): what another tool writes."""
    m = _members(src)
    root = etree.fromstring(m["SystemStructure.ssd"])
    for ann in list(root.iter(f"{{{NS['ssc']}}}Annotation")):
        if ann.get("type") == "org.subcontact":
            anns = ann.getparent()
            anns.remove(ann)
            if len(anns) == 0:
                anns.getparent().remove(anns)
    m["SystemStructure.ssd"] = etree.tostring(root, xml_declaration=True, encoding="UTF-8")
    assert b"org.subcontact" not in m["SystemStructure.ssd"]
    with zipfile.ZipFile(dst, "w") as z:
        for n, data in m.items():
            z.writestr(n, data)
    return dst


def test_foreign_ssp2_of_our_fmi3_fmus_runs_as_the_scenario(capsys, fmu_dir, work):
    """Without our annotations the FMI 3.0 components get their roles from their identity (our FMI 3.0 build's
    instantiationToken), the loop is torn as the scenario's system tears it, and the run is the scenario's."""
    scen = _paper(work, 3)
    foreign = _strip_ours(_export(capsys, scen, work / "paper3.ssp", fmu_dir), work / "foreign3.ssp")
    a = _run(capsys, scen, work / "scen3-f", fmu_dir) / "sliding_pd.csv"
    b = next(_run(capsys, foreign, work / "ssp3-f", fmu_dir, "--scenario", scen).glob("*.csv"))
    assert a.read_bytes() == b.read_bytes()


def test_ssp2_applies_the_force_loop_bound_as_the_scenario_does(capsys, fmu_dir, work):
    """A base step of 0.2 ms with the clocked controller every 0.4 ms breaks the sampled force loop: the
    scenario path refuses it; so do our SSP 2.0 archive and a foreign one, with the same rule and numbers
    (the controller's interval from its clock connection, the gains and M_hat from its SSV 2.0 values)."""
    scen = work / "slow.toml"
    scen.write_text(_paper(work, 3).read_text().replace("step = 1e-4\n", "step = 4e-4\n"))
    args = ["--stop", "0.01", "--quiet", "--no-figures", "--fmus", fmu_dir]
    rc, _, ref = _cli(capsys, "run", scen, "--set", "experiment.step=0.0002", "--out", work / "slow", *args)
    assert rc == 2 and "the sampled force loop with the controller every 0.0004 s, base step 0.0002 s" in ref, ref
    rule = ref.strip().splitlines()[-1].split("experiment.step: ", 1)[1].split(" (scenario ")[0]
    ours = work / "slow.ssp"
    rc, _, err = _cli(capsys, "export-ssp", scen, ours, "--ssp", "2", "--fmus", fmu_dir, "--set",
                      "experiment.step=0.0002", "--set", "experiment.allow_unstable_step=true")
    assert rc == 0, err
    for ssp in (ours, _strip_ours(ours, work / "slow-foreign.ssp")):
        rc, _, err = _cli(capsys, "run", ssp, "--out", work / ssp.stem, *args)
        assert rc == 2, err
        line = err.strip().splitlines()[-1]
        assert line.startswith(f"subcontact: error: {ssp}: experiment.step: ") and line.endswith(
            rule.replace("run 'sliding_pd'", f"run '{'sliding_pd' if ssp == ours else 'paper_setpoint'}'")), line


def test_ssp1_keeps_a_multirate_system_s_steps(capsys, fmu_dir, work):
    """The FMI 2.0 multi-rate paper loop (reference and controller every 100 us, plant every 50 us) through
    SSP 1.0: the components' steps travel as our Step annotation, and the run is the scenario's bit for bit
    (read at 50 us, the controller's u would change every step; it holds for two)."""
    scen = work / "multirate2.toml"
    scen.write_text(_paper(work, 2).read_text().replace("fmi = 3\n", ""))
    ssp = work / "multirate2.ssp"
    rc, _, err = _cli(capsys, "export-ssp", scen, ssp, "--fmus", fmu_dir)
    assert rc == 0, err
    ssd = etree.fromstring(_members(ssp)["SystemStructure.ssd"])
    assert ssd.get("version") == "1.0"
    steps = {c.get("name"): [s.get("seconds") for s in c.iter("{https://subcontact.invalid/SSP/annotations/1}Step")]
             for c in ssd.iterfind(".//ssd:Component", NS)}
    assert steps == {"reference": ["0.0001"], "controller": ["0.0001"], "plant": []}
    a = _run(capsys, scen, work / "mr-scen", fmu_dir) / "sliding_pd.csv"
    b = _run(capsys, ssp, work / "mr-ssp", fmu_dir, "--scenario", scen) / "sliding_pd.csv"
    assert a.read_bytes() == b.read_bytes()
    c = _run(capsys, ssp, work / "mr-bare", fmu_dir) / "sliding_pd.csv"
    u = [float(r.split(",")[1 + a.read_text().splitlines()[0].split(",")[1:].index("u.X")])
         for r in c.read_text().splitlines()[1:]]
    assert all(u[k] == u[k + 1] for k in range(0, 200, 2)) and any(u[k] != u[k + 1] for k in range(1, 200, 2))


def test_crosscheck_refuses_fmi3_components_by_name(capsys, fmu_dir, work):
    """libcosim and ecos have no FMI 3.0 arrays (docs/crosscheck.md): the cross-check of a system with FMI 3.0
    components is refused in one line naming them (it ended in a KeyError traceback)."""
    rc, _, err = _cli(capsys, "crosscheck", _paper(work, 2), "--stop", "0.001", "--fmus", fmu_dir, "--quiet",
                      "--out", work / "cc" / "crosscheck.json")
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2 and len(lines) == 1 and "Traceback" not in err, err
    assert ("components 'reference' (ReferenceGenerator.fmu), 'controller' (SlidingPDController.fmu) are FMI 3.0 "
            "FMUs: the cross-check runs libcosim and ecos on the SSP 1.0 export") in lines[0], lines[0]
    assert "'plant'" not in lines[0]                    # the FMI 2.0 plant is not named


def test_describe_lists_an_ssp2_system_with_its_array_elements(capsys, fmu_dir, work):
    """`subcontact describe SYSTEM.ssp` on the mixed loop: one row per connection, an FMI 3.0 element with its
    array's unit (q: none, elements in m and rad; lambda_d: N), the FMI 2.0 scalar with its own."""
    rc, out, err = _cli(capsys, "describe", _export(capsys, _paper(work, 2), work / "paper2.ssp", fmu_dir),
                        "--fmus", fmu_dir)
    assert rc == 0 and "Traceback" not in err, err
    rows = {tuple(ln.split()[:2]): ln.split()[2:] for ln in out.splitlines() if ln.startswith("    ")}
    assert rows[("plant.q.x", "controller.q[1]")] == ["m"] and rows[("plant.q.phi", "controller.q[4]")] == ["rad"]
    assert rows[("controller.u[1]", "plant.u.X")] == ["-"]
    assert rows[("reference.lambda_d", "controller.lambda_d")] == ["N"]
    assert rows[("plant.lambda", "controller.lambda")] == ["N", "yes"]
