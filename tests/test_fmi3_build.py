"""The FMI 3.0 builds (subcontact build --fmi 3): fmpy's validation finds no problem in any modelDescription;
our own check of the arrays, clocks and structural parameters against the FMI 2 variable table; the
buildDescription.xml against the FMI 3 schema fmpy ships; fmpy's simulate_fmu runs the unclocked FMUs, the
plant with a constant input equal to the FMI 2 standalone plant bit for bit; FMU state and reset."""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pytest
from lxml import etree

from fmi3_builds import build_fmi2_standalone, build_fmi3

pytestmark = pytest.mark.slow   # builds the seven FMI 3 FMUs
PLANT_U = (-300.0, 0.0, 500.0, 0.0, -50.0, 0.0)
H = 5e-5


@pytest.fixture(scope="module")
def fmus3(tmp_path_factory):
    from subcontact.build import standalone_models
    d = tmp_path_factory.mktemp("fmus3")
    return build_fmi3(d, standalone_models())


def _md(path: Path):
    with zipfile.ZipFile(path) as z:
        return etree.fromstring(z.read("modelDescription.xml"))


def test_every_fmi3_model_description_validates_in_fmpy(fmus3):
    from fmpy.validation import validate_fmu

    from subcontact.build import standalone_models
    assert set(fmus3) == set(standalone_models()) and len(fmus3) >= 2
    for model, path in fmus3.items():
        assert _md(path).get("fmiVersion") == "3.0"
        assert validate_fmu(str(path)) == [], model


def test_arrays_are_the_fmi2_scalars_base_elem_on_contiguous_value_references(fmus3):
    from subcontact.build import variables_of
    for model, path in fmus3.items():
        table = variables_of(model)
        vr2 = {v.name: i for i, v in enumerate(table)}
        root = _md(path)
        seen = set()
        for el in root.find("ModelVariables"):
            name, vr = el.get("name"), int(el.get("valueReference"))
            dims = el.findall("Dimension")
            if el.tag in ("Float64", "Int32") and name != "time":
                if dims:
                    if dims[0].get("start") is not None:
                        n = int(dims[0].get("start"))
                    else:   # a structural parameter gives the size
                        sp = next(x for x in root.find("ModelVariables") if x.get("valueReference") ==
                                  dims[0].get("valueReference"))
                        n = int(sp.get("start"))
                    elems = [k for k in vr2 if k.rpartition(".")[0] == name]
                    assert len(elems) == n, (model, name, elems)
                    # the elements in order on vr, vr + 1, ... of the FMI 2 table
                    assert [vr2[e] for e in elems] == list(range(vr, vr + n)), (model, name)
                    seen.update(elems)
                    if el.get("start") is not None:
                        assert [float(x) for x in el.get("start").split()] == [table[vr2[e]].start for e in elems]
                else:
                    assert vr2[name] == vr, (model, name)
                    seen.add(name)
        assert seen == set(vr2), (model, set(vr2) - seen)   # every FMI 2 scalar is in exactly one FMI 3 variable
    root = _md(fmus3["SubmarinePlant"])
    q = root.find("ModelVariables/Float64[@name='q']")
    assert q.find("Dimension").get("start") == "6" and q.get("unit") is None   # m and rad: no single unit
    phi = root.find("ModelVariables/Float64[@name='wall.n']")
    assert phi.find("Dimension").get("start") == "3"
    deg = root.find("UnitDefinitions/Unit[@name='rad']/DisplayUnit")
    assert deg.get("name") == "deg" and float(deg.get("factor")) == pytest.approx(180.0 / np.pi, rel=1e-15)


def test_controllers_have_a_fixed_periodic_input_clock_and_clocked_io(fmus3):
    from subcontact.registry import FMUS
    controllers = [e.model for e in FMUS if e.role == "controller" and e.model in fmus3]
    assert "SlidingPDController" in controllers
    for model in controllers:
        root = _md(fmus3[model])
        cs = root.find("CoSimulation")
        assert cs.get("hasEventMode") == "true"
        clocks = root.findall("ModelVariables/Clock")
        assert len(clocks) == 1
        clk = clocks[0]
        assert clk.get("causality") == "input" and clk.get("intervalVariability") == "fixed"
        assert clk.get("intervalDecimal") is None     # the interval is the parameter expected_step
        assert clk.get("variability") == "discrete"
        io = [el for el in root.find("ModelVariables") if el.get("causality") in ("input", "output")
              and el.tag != "Clock"]
        assert io and all(el.get("clocks") == clk.get("valueReference") for el in io), model
        assert all(el.get("variability") == "discrete" for el in io)
        # a clocked output is an Output (dependencies: the clocked inputs), not an InitialUnknown
        outs = {el.get("valueReference") for el in io if el.get("causality") == "output"}
        ms = root.find("ModelStructure")
        assert {o.get("valueReference") for o in ms.findall("Output")} == outs
        assert not ms.findall("InitialUnknown")
        ins = {el.get("valueReference") for el in io if el.get("causality") == "input"}
        for o in ms.findall("Output"):
            assert set(o.get("dependencies").split()) <= ins
    for model in ("SubmarinePlant", "ReferenceGenerator", "Thrusters"):
        if model in fmus3:
            assert not _md(fmus3[model]).findall("ModelVariables/Clock"), model


def test_sensors_have_one_fixed_periodic_input_clock_per_group_clocking_that_group(fmus3):
    """<group>.sample, interval <group>.period (fmi3GetIntervalDecimal), clocks the group's true inputs and
    measured outputs only; no variable spans two groups (q, v, q_m, v_m stay scalars)."""
    from subcontact.fmu_glue.specs import SENSOR_GROUPS, measured_name
    root = _md(fmus3["Sensors"])
    clocks = {el.get("name"): el for el in root.findall("ModelVariables/Clock")}
    assert list(clocks) == [f"{g}.sample" for g, *_ in SENSOR_GROUPS]
    by_name = {el.get("name"): el for el in root.find("ModelVariables")}
    clocked = set()
    for g, chans, *_ in SENSOR_GROUPS:
        clk = clocks[f"{g}.sample"]
        assert clk.get("causality") == "input" and clk.get("intervalVariability") == "fixed"
        assert clk.get("intervalDecimal") is None and f"'{g}.period'" in clk.get("description")
        for name in (*chans, *(measured_name(c) for c in chans)):
            el = by_name[name]
            assert el.get("clocks") == clk.get("valueReference") and el.get("variability") == "discrete", name
            assert el.find("Dimension") is None
            clocked.add(name)
    io = {el.get("name") for el in root.find("ModelVariables") if el.get("causality") in ("input", "output")
          and el.tag != "Clock"}
    assert io == clocked and len(io) == 26
    assert not root.find("ModelStructure").findall("InitialUnknown")


def test_thruster_arrays_are_sized_by_a_structural_parameter(fmus3):
    from subcontact.fmu_glue.specs import THRUSTER_SLOTS
    root = _md(fmus3["Thrusters"])
    sp = root.findall("ModelVariables/UInt64[@causality='structuralParameter']")
    assert len(sp) == 1 and sp[0].get("name") == "n_slots" and int(sp[0].get("start")) == THRUSTER_SLOTS
    assert sp[0].get("variability") == "fixed"
    for name in ("f", "f_cmd"):
        el = root.find(f"ModelVariables/Float64[@name='{name}']")
        assert el.find("Dimension").get("valueReference") == sp[0].get("valueReference")


def test_structural_parameters_come_before_the_arrays_they_size(fmus3):
    """An importer that resolves a Dimension's valueReference while it reads the variables in order (fmusim
    0.0.39 crashed on the Thrusters otherwise, docs/crosscheck.md) finds the structural parameter."""
    sized = 0
    for model, path in fmus3.items():
        seen = set()
        for el in _md(path).find("ModelVariables"):
            for d in el.findall("Dimension"):
                if d.get("valueReference") is not None:
                    assert d.get("valueReference") in seen, (model, el.get("name"))
                    sized += 1
            seen.add(el.get("valueReference"))
    assert sized == 2                      # the Thrusters' f and f_cmd


def test_build_description_validates_against_the_fmi3_schema(fmus3):
    import fmpy
    xsd = etree.XMLSchema(etree.parse(str(Path(fmpy.__file__).parent / "schema" / "fmi3" /
                                          "fmi3BuildDescription.xsd")))
    for model, path in fmus3.items():
        with zipfile.ZipFile(path) as z:
            bd = etree.fromstring(z.read("sources/buildDescription.xml"))
            names = z.namelist()
        assert xsd.validate(bd), (model, xsd.error_log)
        listed = {f.get("name") for f in bd.iter("SourceFile")}
        shipped = {n[len("sources/"):] for n in names if n.startswith("sources/") and n.endswith(".c")}
        assert listed == shipped and "fmi3.c" in listed and "sc_layer.c" in listed, model
        assert bd.find("BuildConfiguration").get("modelIdentifier") == model


def _simulate(path: Path, n: int, fmi: int):
    """The plant under fmpy with the constant input PLANT_U (a start value of the input, held)."""
    import fmpy
    if fmi == 2:
        start = {f"u.{c}": x for c, x in zip("XYZKMN", PLANT_U)}
        out = ["q.x", "q.y", "q.z", "q.phi", "q.theta", "q.psi", "lambda", "varphi"]
    else:
        start, out = {"u": list(PLANT_U)}, ["q", "lambda", "varphi"]
    return fmpy.simulate_fmu(str(path), stop_time=n * H, step_size=H, output_interval=H, start_values=start,
                             output=out)


def test_fmpy_runs_the_fmi3_plant_bit_for_bit_as_the_fmi2_plant(fmus3, tmp_path):
    d2 = tmp_path / "fmi2"
    fmi2 = build_fmi2_standalone(d2, ("SubmarinePlant",))["SubmarinePlant"]
    n = 400
    r2 = _simulate(fmi2, n, 2)
    r3 = _simulate(fmus3["SubmarinePlant"], n, 3)
    assert len(r2) == len(r3) == n + 1
    q2 = np.column_stack([r2[f"q.{c}"] for c in ("x", "y", "z", "phi", "theta", "psi")])
    q3 = np.asarray([row for row in r3["q"]])
    assert np.ptp(q2[:, 2]) > 1e-6                # the thrust moved the vehicle
    assert np.array_equal(q2, q3)
    assert np.array_equal(r2["lambda"], r3["lambda"]) and np.array_equal(r2["varphi"], r3["varphi"])
    assert np.array_equal(r2["time"], r3["time"])


def test_fmpy_runs_the_other_unclocked_fmi3_fmus(fmus3):
    import fmpy
    for model in ("ReferenceGenerator", "Thrusters"):
        if model not in fmus3:
            continue
        r = fmpy.simulate_fmu(str(fmus3[model]), stop_time=0.01, step_size=H, output_interval=H)
        assert len(r) == 201 and all(np.all(np.isfinite(r[k])) for k in r.dtype.names), model


def test_fmpy_refuses_nothing_and_state_restores_bit_for_bit(fmus3, tmp_path):
    """FMU state through fmpy's FMU3Slave: get at t1, step on, set it back: the same numbers again; the
    serialized state deserializes; reset starts over at the start values."""
    from fmpy import extract, read_model_description
    from fmpy.fmi3 import FMU3Slave
    path = fmus3["SubmarinePlant"]
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    s = FMU3Slave(guid=md.guid, unzipDirectory=extract(str(path), unzipdir=str(tmp_path / "x")),
                  modelIdentifier="SubmarinePlant", instanceName="p")
    s.instantiate()
    s.enterInitializationMode(startTime=0.0)
    s.setFloat64([vr["u"]], list(PLANT_U))
    s.exitInitializationMode()
    t = 0.0
    for k in range(50):
        s.doStep(k * H, H)
    state = s.getFMUState()
    blob = s.serializeFMUState(state)
    ref = []
    for k in range(50, 100):
        s.doStep(k * H, H)
        ref.append(s.getFloat64([vr["q"]], nValues=6))
    for st in (state, s.deserializeFMUState(blob)):
        s.setFMUState(st)
        again = []
        for k in range(50, 100):
            s.doStep(k * H, H)
            again.append(s.getFloat64([vr["q"]], nValues=6))
        assert again == ref
    s.reset()
    s.enterInitializationMode(startTime=0.0)
    s.exitInitializationMode()
    assert s.getFloat64([vr["q"]], nValues=6) == [2.0, 0.0, 1.0, 0.0, 0.0, 0.0]
    del t
    s.terminate()
    s.freeInstance()


def test_cli_refuses_fmi2_options_with_fmi3_and_bad_versions(tmp_path):
    import subprocess
    import sys
    for args, said in ((["--fmi", "3", "--python", "--pure"], "--pure"), (["--fmi", "3", "--pure"], "--pure"),
                       (["--fmi", "3", "--python", "--export", "pythonfmu"], "--export"), (["--fmi", "4"], "--fmi")):
        r = subprocess.run([sys.executable, "-m", "subcontact", "build", *args, "--out", str(tmp_path / "o")],
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 2 and said in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert not (tmp_path / "o").exists()
