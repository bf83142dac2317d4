"""FMI 3.0 builds of Python FMUs (subcontact.python_fmi3, the FMI 3 layer fmi2c/fmi3c_entry.c): our models
(`build --python --fmi 3`) and users' plain pythonfmu scripts (`build-fmu --fmi 3`).

* fmpy's validation finds no problem in any of them, and their variables (names, value references, types,
  causalities, variabilities, arrays, clocks, start values) are the standalone FMI 3 FMUs' (one mapping);
* in tests/native/host3.c (no Python in the host: the layer starts it) the paper loops with the Python FMI 3
  plant, controllers and reference equal the standalone FMI 3 loops bit for bit (the kernels are the same C),
  the sliding PD on its sample clock; misuse is fmi3Error with exactly one log line and the host lives on;
* the same paper loop in our master (a Python host), the controller's clock at 2 h: Python FMI 3 = standalone FMI 3;
* the user's PD/PI controller template (and the plant template) built with --fmi 3 runs in our master against
  our FMI 3 FMUs and gives its FMI 2 build's run (against the FMI 2 FMUs) bit for bit;
* a user slave's Int32, Boolean and String variables, its tunable parameter, and an exception in its do_step;
* FMU state get/set/serialize and reset through fmpy's FMU3Slave: the same numbers again after a restore;
  damaged state bytes, a wrong value reference, an nValues mismatch: fmi3Error naming it, the instance usable.
"""

from __future__ import annotations

import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from lxml import etree

from fmi3_builds import (NATIVE, ROOT, build_fmi2_standalone, build_fmi3, compile_host3, misuse_refusals, paper_system,
                         write_plan3)
from subcontact.registry import ROLES

sys.path.insert(0, str(NATIVE))

LOOP = tuple(ROLES)
TEMPLATE = ROOT / "examples" / "controller_template" / "pdpi_controller.py"
H = 5e-5


@pytest.fixture(scope="module")
def builds(tmp_path_factory):
    """FMI 2 standalone (the loop's instances), FMI 3 standalone, FMI 3 Python builds (all our models)."""
    from subcontact import cli
    from subcontact.build import standalone_models
    d2, d3, p3 = (tmp_path_factory.mktemp(n) for n in ("fmi2", "fmi3", "python3"))
    build_fmi2_standalone(d2, LOOP)
    build_fmi3(d3, standalone_models())
    assert cli.main(["build", "--python", "--fmi", "3", "--out", str(p3)]) == 0
    return d2, d3, p3


@pytest.fixture(scope="module")
def host3(tmp_path_factory):
    return compile_host3(tmp_path_factory.mktemp("host3"))


def _md(path: Path):
    with zipfile.ZipFile(path) as z:
        return etree.fromstring(z.read("modelDescription.xml"))


def _variables(root) -> list[tuple]:
    out = []
    for el in root.find("ModelVariables"):
        dims = [(d.get("start"), d.get("valueReference")) for d in el.findall("Dimension")]
        out.append((el.tag, el.get("name"), el.get("valueReference"), el.get("causality"), el.get("variability"),
                    el.get("start"), el.get("unit"), el.get("clocks"), el.get("intervalVariability"), tuple(dims)))
    return out


@pytest.mark.slow   # builds every model three ways
def test_python_fmi3_builds_validate_and_have_the_standalone_variables(builds):
    from fmpy.validation import validate_fmu

    from subcontact.build import FMUS
    _, d3, p3 = builds
    for d in FMUS:
        path = p3 / f"{d.model}.fmu"
        assert validate_fmu(str(path)) == [], d.model
        root = _md(path)
        assert root.get("fmiVersion") == "3.0"
        names = set(zipfile.ZipFile(path).namelist())
        assert f"binaries/x86_64-linux/{d.model}.so" in names and not any(n.startswith("binaries/linux64")
                                                                           for n in names)
        std = d3 / f"{d.model}.fmu"
        if std.is_file() and d.model == "Sensors":
            # the standalone Sensors have a clock per group; the Python build is unclocked (its groups sample on
            # their own grid, as in FMI 2.0): the same variables otherwise, on the same value references
            # (a group's channels form arrays across groups there, q[6] and v[6]; the clocked build keeps them
            # scalars, an array never spans two clocks): the same value references carry the same causality
            def covered(r):
                out = {}
                for tag, _name, vr, causality, *_rest, dims in _variables(r):
                    if tag != "Clock":
                        for k in range(int(dims[0][0]) if dims else 1):
                            out[int(vr) + k] = causality
                return out
            assert [v for v in _variables(_md(std)) if v[0] == "Clock"]
            assert not [v for v in _variables(root) if v[0] == "Clock"]
            assert covered(root) == covered(_md(std))
        elif std.is_file():
            assert _variables(root) == _variables(_md(std)), d.model
            s_ms, p_ms = _md(std).find("ModelStructure"), root.find("ModelStructure")
            assert [(e.tag, e.attrib) for e in s_ms] == [(e.tag, e.attrib) for e in p_ms], d.model
    ctrl = _md(p3 / "SlidingPDController.fmu")
    clock = ctrl.find("ModelVariables/Clock[@name='sample']")
    assert clock is not None and clock.get("intervalVariability") == "fixed"
    assert ctrl.find("ModelVariables/Float64[@name='u']").get("clocks") == clock.get("valueReference")
    assert ctrl.find("CoSimulation").get("needsExecutionTool") == "true"   # Python on the host


def _run(exe, *args):
    import os
    import subprocess
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON") and k != "LD_PRELOAD"}
    return subprocess.run([str(exe), *map(str, args)], capture_output=True, text=True, timeout=600, env=env)


def _plan(builds, fmi3_dir: Path, path: Path, run_name: str, stop: float, plan: Path, unzip: Path):
    from dataclasses import replace

    from subcontact.runner import closed_loop
    from subcontact.scenario import load_scenario
    from subcontact.timegrid import whole_steps
    scen = load_scenario(path)
    run = next(r for r in scen.runs if r.name == run_name)
    instances, con, record = closed_loop(scen, run, Path(builds[0]))
    instances = [replace(i, fmu=fmi3_dir / Path(i.fmu).name, start_values=dict(i.start_values)) for i in instances]
    write_plan3(plan, instances, con, record, scen.start, scen.step, whole_steps(scen.start, stop, scen.step), unzip)
    return record


@pytest.mark.slow   # native host runs
@pytest.mark.parametrize("scenario, run_name, stop", [("paper_setpoint", "sliding_pd", 0.1),
                                                       ("paper_setpoint", "pd", 0.02),
                                                       ("approach_and_push", "approach_push", 0.02)])
def test_python_fmi3_loop_in_a_native_host_equals_the_standalone_fmi3_loop(builds, host3, tmp_path, scenario,
                                                                         run_name, stop):
    path = ROOT / "scenarios" / f"{scenario}.toml"
    out = {}
    for name, d in (("standalone", builds[1]), ("python", builds[2])):
        record = _plan(builds, d, path, run_name, stop, tmp_path / f"{name}.txt", tmp_path / f"u_{name}")
        r = _run(host3, "run", tmp_path / f"{name}.txt", tmp_path / f"{name}.csv")
        assert r.returncode == 0, r.stderr[-2000:]
        out[name] = np.loadtxt(tmp_path / f"{name}.csv", delimiter=",", ndmin=2)
    a, b = out["standalone"], out["python"]
    assert a.shape == b.shape and a.shape[0] == round(stop / H) + 1
    cols = [c for c, _ in record]
    u = a[:, 1 + cols.index(next(c for c in cols if c.endswith("u.X")))]
    assert np.ptp(u) > 1.0                      # the clocked controller's output moved
    assert np.array_equal(a, b), f"max |diff| {np.max(np.abs(a - b))}"


@pytest.mark.slow   # a native host run
def test_misuse_of_python_fmi3_fmus_is_fmi3_error_with_one_log_line(builds, host3, tmp_path):
    _plan(builds, builds[2], ROOT / "scenarios" / "paper_setpoint.toml", "sliding_pd", 0.001, tmp_path / "p.txt",
          tmp_path / "u")
    r = _run(host3, "misuse", tmp_path / "p.txt")
    assert r.returncode == 0, r.stderr[-2000:]
    bad = misuse_refusals(r.stdout)
    rows = [ln.split("\t") for ln in r.stdout.splitlines()]
    for fmu, case, _status, _n_err, last in bad:
        assert last.startswith(f"{fmu}: "), (fmu, case, last)                    # naming the instance
    for fmu, case, status, n_err, last in [row for row in rows if row[1].startswith("ok:")]:
        assert status == "0" and n_err == "0", (fmu, case, status, last)
    cases = {row[1] for row in bad}
    assert {"getFloat64 unknown value reference", "setFloat64 nValues too large", "deserialize garbage",
            "setFloat64 clocked input in StepMode", "doStep in EventMode"} <= cases
    assert any("nValues" in row[4] for row in bad)


RUN = """
[[runs]]
name = "user"
{run}

[outputs]
transient = 0.05
figures = false
"""


PLANT_TEMPLATE = ROOT / "examples" / "plant_template" / "simple_plant.py"
USERS = {"controller": (TEMPLATE, "PDPIController", 'controller = {{ fmu = "{user}", parameters = {{ k_f = 0.5 }} }}'),
         "plant": (PLANT_TEMPLATE, "SimplePlant", 'controller = "sliding_pd"\nplant = {{ fmu = "{user}" }}')}


@pytest.mark.slow   # two build-fmu builds and two runs
@pytest.mark.parametrize("role", sorted(USERS))
def test_user_fmu_fmi3_build_runs_in_the_master_as_its_fmi2_build(builds, tmp_path, role):
    """examples/controller_template (examples/plant_template) built twice (FMI 2, --fmi 3): the FMI 3 one against
    our FMI 3 FMUs (the sliding PD on its clock) equals the FMI 2 one against the FMI 2 FMUs, bit for bit, over
    2000 steps."""
    import shutil

    from subcontact import cli
    from subcontact.assembly import assemble, fmi3_dir
    from subcontact.scenario import load_scenario
    template, model, run_line = USERS[role]
    script = tmp_path / template.name
    shutil.copyfile(template, script)
    for fmi in ("2", "3"):
        assert cli.main(["build-fmu", str(script), "--role", role, "--fmi", fmi, "--out",
                         str(tmp_path / f"fmi{fmi}")]) == 0
    user3 = tmp_path / "fmi3" / f"{model}.fmu"
    assert _md(user3).get("fmiVersion") == "3.0"
    assert cli.main(["validate", str(user3), "--role", role]) == 0   # loads and instantiates in a child
    array = "M_hat" if role == "controller" else "q"
    assert _md(user3).find(f"ModelVariables/Float64[@name='{array}']").find("Dimension").get("start") == "6"
    fmus = tmp_path / "fmus"            # our FMI 2 standalone FMUs, and their FMI 3 builds in fmus3
    shutil.copytree(builds[0], fmus)
    shutil.copytree(builds[1], fmi3_dir(fmus))
    base = (ROOT / "scenarios" / "paper_setpoint.toml").read_text().replace("stop = 5.0", "stop = 0.1")
    base = base.partition("[[runs]]")[0]
    results = {}
    for fmi in ("2", "3"):
        p = tmp_path / f"s{fmi}.toml"
        user = tmp_path / f"fmi{fmi}" / f"{model}.fmu"
        v = 3 if fmi == "3" else 2
        p.write_text(base + paper_system(v, v, v) + RUN.format(run=run_line.format(user=user)))
        scen = load_scenario(p)
        run = scen.runs[0]
        cs = assemble(scen, run, fmus, warn=lambda msg: None)
        assert {i.fmi for i in cs.infos.values()} == {int(fmi)}
        results[fmi] = cs.master(warn=lambda msg: None).run(scen.start, scen.stop, scen.step)
    two, three = results["2"], results["3"]
    assert two.columns == three.columns and two.data.shape == (2001, len(two.columns))
    lam = two.data[:, two.columns.index("lambda")]
    assert np.isfinite(two.data).all() and lam.max() > 10.0      # the controller pushed into the wall
    assert np.array_equal(two.data, three.data), f"max |diff| {np.max(np.abs(two.data - three.data))}"


@pytest.mark.slow   # the builds
def test_state_restore_reset_and_refusals_through_fmpy(builds, tmp_path):
    """The Python FMI 3 plant under fmpy's FMU3Slave: a state taken at t1 and set back (also through its bytes)
    gives the same 50 steps again; reset starts over at the start values; a bad value reference, an nValues
    mismatch, a NaN input and damaged state bytes are fmi3Error with a log line naming the instance, and the
    instance steps on."""
    from fmpy import extract, read_model_description
    from fmpy.fmi3 import FMU3Slave
    path = builds[2] / "SubmarinePlant.fmu"
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    lines = []
    s = FMU3Slave(guid=md.guid, unzipDirectory=extract(str(path), unzipdir=str(tmp_path / "x")),
                  modelIdentifier="SubmarinePlant", instanceName="p3")
    s.instantiate(loggingOn=True, logMessage=lambda env, status, cat, msg: lines.append((status, msg.decode())))
    s.enterInitializationMode(startTime=0.0)
    s.setFloat64([vr["u"]], [-300.0, 0.0, 500.0, 0.0, -50.0, 0.0])
    s.exitInitializationMode()
    for k in range(50):
        s.doStep(k * H, H)
    assert s.getFloat64([vr["time"]]) == [pytest.approx(50 * H, rel=0, abs=1e-15)]
    q = s.getFloat64([vr["q"]], nValues=6)
    assert s.getFloat64([vr["q"], vr["time"], vr["q"], vr["q"]], nValues=19) == q + [50 * H] + q + q
    state = s.getFMUState()
    blob = s.serializeFMUState(state)
    ref = []
    for k in range(50, 100):
        s.doStep(k * H, H)
        ref.append(s.getFloat64([vr["q"], vr["lambda"]], nValues=7))
    assert ref[-1] != ref[0]
    for st in (state, s.deserializeFMUState(blob)):
        s.setFMUState(st)
        again = []
        for k in range(50, 100):
            s.doStep(k * H, H)
            again.append(s.getFloat64([vr["q"], vr["lambda"]], nValues=7))
        assert again == ref
    from fmpy.fmi1 import FMICallException
    calls = [lambda: s.getFloat64([9999], nValues=1), lambda: s.getFloat64([vr["q"]], nValues=5),
             lambda: s.setFloat64([vr["u"]], [float("nan")] * 6), lambda: s.deserializeFMUState(blob[:40] + b"x" * 8),
             lambda: s.deserializeFMUState(b"\0" * len(blob))]
    for f in calls:
        before = len(lines)
        with pytest.raises(FMICallException):
            f()
        new = lines[before:]
        assert len(new) == 1 and new[0][0] == 3 and new[0][1].startswith("p3: "), new
    s.doStep(100 * H, H)                          # still usable
    s.reset()
    s.enterInitializationMode(startTime=0.0)
    s.exitInitializationMode()
    assert s.getFloat64([vr["q"]], nValues=6) == [2.0, 0.0, 1.0, 0.0, 0.0, 0.0]
    s.terminate()
    s.freeInstance()


MIXED = '''
from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real, String


class Mixed(Fmi2Slave):
    """y = gain x (when on); the sign, a tag and a step count; raises in do_step for x > 1e5."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.x, self.gain, self.on, self.label = 0.0, 2, True, "abc"
        self.y, self.positive, self.tag, self.count = 0.0, False, "", 0
        c, v = Fmi2Causality, Fmi2Variability
        self.register_variable(Real("x", causality=c.input))
        self.register_variable(Integer("gain", causality=c.parameter, variability=v.tunable))
        self.register_variable(Boolean("on", causality=c.parameter, variability=v.fixed))
        self.register_variable(String("label", causality=c.parameter, variability=v.fixed))
        self.register_variable(Real("y", causality=c.output))
        self.register_variable(Boolean("positive", causality=c.output, variability=v.discrete))
        self.register_variable(String("tag", causality=c.output, variability=v.discrete))
        self.register_variable(Integer("count", causality=c.output, variability=v.discrete))

    def do_step(self, current_time, step_size):
        if self.x > 1e5:
            raise RuntimeError("boom in do_step")
        self.y = self.gain * self.x if self.on else 0.0
        self.positive = self.y > 0
        self.tag = f"{self.label}:{self.count}"
        self.count += 1
        return True
'''


@pytest.mark.slow   # build-fmu
def test_user_fmu_int32_boolean_string_tunable_and_a_raising_step(tmp_path):
    """A user's slave with Integer, Boolean and String variables built with --fmi 3: Int32, Boolean and String in
    FMI 3 (values through, types checked); its tunable parameter changes in step mode, its fixed one does not;
    an exception in its do_step is fmi3Error with the traceback logged, the time stays, the next step works."""
    from fmpy import extract, read_model_description
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi3 import FMU3Slave

    from subcontact.userfmu import build_user_fmu
    script = tmp_path / "mixed.py"
    script.write_text(MIXED)
    path, problems = build_user_fmu(script, tmp_path / "out", fmi=3)
    assert problems == []
    md = read_model_description(str(path))
    types = {v.name: (v.type, v.causality, v.variability) for v in md.modelVariables}
    assert types["gain"] == ("Int32", "parameter", "tunable") and types["on"] == ("Boolean", "parameter", "fixed")
    assert types["label"][0] == "String" and types["count"][0] == "Int32" and types["positive"][0] == "Boolean"
    vr = {v.name: v.valueReference for v in md.modelVariables}
    lines = []
    s = FMU3Slave(guid=md.guid, unzipDirectory=extract(str(path), unzipdir=str(tmp_path / "x")),
                  modelIdentifier="Mixed", instanceName="m")
    s.instantiate(loggingOn=True, logMessage=lambda env, st, cat, msg: lines.append((st, msg.decode())))
    s.enterInitializationMode(startTime=0.0)
    assert s.getString([vr["label"]]) == ["abc"] and s.getBoolean([vr["on"]]) == [True]
    s.setInt32([vr["gain"]], [3])
    s.setString([vr["label"]], ["lbl"])
    s.setFloat64([vr["x"]], [1.5])
    s.exitInitializationMode()
    s.doStep(0.0, 0.1)
    assert s.getFloat64([vr["y"]]) == [4.5] and s.getBoolean([vr["positive"]]) == [True]
    assert s.getString([vr["tag"]]) == ["lbl:0"] and s.getInt32([vr["count"]]) == [1]
    s.setInt32([vr["gain"]], [-2])                      # tunable: takes effect at the next step
    s.doStep(0.1, 0.1)
    assert s.getFloat64([vr["y"]]) == [-3.0] and s.getBoolean([vr["positive"]]) == [False]
    for f, said in ((lambda: s.setBoolean([vr["on"]], [False]), "fixed parameter"),
                    (lambda: s.setInt32([vr["y"]], [1]), "not Int32"),
                    (lambda: s.getString([vr["gain"]]), "not String")):
        before = len(lines)
        with pytest.raises(FMICallException) as err:
            f()
        assert err.value.status == 3 and len(lines) == before + 1 and said in lines[-1][1], lines[before:]
    s.setFloat64([vr["x"]], [2e5])
    before = len(lines)
    with pytest.raises(FMICallException) as err:
        s.doStep(0.2, 0.1)
    assert err.value.status == 3
    assert any("boom in do_step" in m and "Traceback" in m for _, m in lines[before:]), lines[before:]
    s.setFloat64([vr["x"]], [1.0])
    s.doStep(0.2, 0.1)                                  # the failed step did not move the time
    assert s.getFloat64([vr["y"]]) == [-2.0] and s.getInt32([vr["count"]]) == [3]
    s.terminate()
    s.freeInstance()


@pytest.mark.slow   # two 2000-step runs in the master
def test_python_fmi3_paper_loop_in_the_master_equals_the_standalone_fmi3_loop(builds, tmp_path):
    """The paper loop of tests/test_master_fmi3_paper.py (reference and sliding PD at 100 us: the controller's
    clock at 2 h) with `fmi = 3` components, once on the standalone FMI 3 FMUs and once on the Python FMI 3
    builds, in our master (a Python host: the layer uses its interpreter): the same numbers bit for bit."""
    import shutil

    from test_master_fmi3_paper import _run, _scenario

    from subcontact.assembly import fmi3_dir
    path = _scenario(tmp_path, "fmi3", 3, 3, 3)
    out = {}
    for name, d in (("standalone", builds[1]), ("python", builds[2])):
        fmus = tmp_path / name / "fmus"
        shutil.copytree(builds[0], fmus)
        shutil.copytree(d, fmi3_dir(fmus))
        cs, _, out[name] = _run(path, fmus)
        assert cs.infos["controller"].fmi == 3 and cs.infos["controller"].clocks
    a, b = out["standalone"], out["python"]
    assert a.columns == b.columns and a.data.shape == (2001, len(a.columns))
    u = a.data[:, a.columns.index("u.X")]
    assert np.all(u[0:-1:2] == u[1::2]) and np.ptp(u) > 1.0      # held over the 100 us sample, and moving
    assert np.array_equal(a.data, b.data), f"max |diff| {np.max(np.abs(a.data - b.data))}"
