"""Two different builds of the same FMU in one process must each run their own code.

build.py bundles the core under a private, digest-named package so that "an FMU never uses a host's
subcontact (or another build's copy)". Here a variant of the sources (only the default start value
q0.x = 3 instead of 2) is built from a copy of the repository into a temporary directory, and both
SubmarinePlant builds are instantiated in one fresh interpreter.
"""

from __future__ import annotations

import json
import shutil
import zipfile
import xml.etree.ElementTree as ET

import pytest
from conftest_fmu import run_python, site_packages  # noqa: F401

pytestmark = pytest.mark.slow   # a variant of the sources built and Cython-compiled (a new digest: ~80 s)

VARIANT_PATCH = '''

# --- test variant (tests/test_fmu_isolation.py): default q0.x = 3 ---
_original_plant_variables = plant_variables


def plant_variables(vehicle, wall):
    from dataclasses import replace
    return [replace(v, start=3.0) if v.name == "q0.x" else v for v in _original_plant_variables(vehicle, wall)]
'''

BUILD_SCRIPT = r"""
import json, sys
sys.path[:0] = [sys.argv[1]]
sys.path.extend(json.loads(sys.argv[2]))
import subcontact.build as b
assert b.PKG_DIR.is_relative_to(sys.argv[1]), b.PKG_DIR
out = b.build_all(sys.argv[3], models=["SubmarinePlant"], kind="python")
print(json.dumps({k: str(v) for k, v in out.items()}))
"""

RUN_SCRIPT = r"""
import json, sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
res = []
for i, path in enumerate(json.loads(sys.argv[1])):
    md = read_model_description(path)
    ud = extract(path)            # kept: no deleted-directory effects
    vr = {v.name: v.valueReference for v in md.modelVariables}
    s = FMU2Slave(guid=md.guid, unzipDirectory=ud, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName=f"plant{i}")
    try:
        s.instantiate()
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
        s.doStep(currentCommunicationPoint=0.0, communicationStepSize=5e-5)
        res.append({"q.x": s.getReal([vr["q.x"]])[0], "q0.x": s.getReal([vr["q0.x"]])[0]})
        s.terminate()
        s.freeInstance()
    except Exception as exc:
        res.append({"error": repr(exc)})
print(json.dumps({"runs": res}))
"""


def _start_value(fmu_path, name):
    with zipfile.ZipFile(fmu_path) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    for sv in root.find("ModelVariables").findall("ScalarVariable"):
        if sv.get("name") == name:
            return float(sv.find("Real").get("start"))
    raise KeyError(name)


@pytest.fixture(scope="module")
def variant_plant(fmus, tmp_path_factory):
    from subcontact.build import repo_root
    root = repo_root()
    var = tmp_path_factory.mktemp("variant")
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.csv", "*.md", "*.png")
    shutil.copytree(root / "fmu_src", var / "fmu_src", ignore=ignore)
    from subcontact.build import FMUS
    for d in sorted({f.script.split("/")[0] for f in FMUS}):    # every FMU's shell folder
        shutil.copytree(root / d, var / d, ignore=ignore)
    specs = var / "fmu_src" / "subcontact" / "fmu_glue" / "specs.py"
    specs.write_text(specs.read_text() + VARIANT_PATCH)
    proc, res = run_python(BUILD_SCRIPT, var / "fmu_src", json.dumps(site_packages()), var / "out",
                           no_site=True, cwd=var, timeout=400.0)   # a full Cython compile: > 120 s on a loaded machine
    assert proc.returncode == 0 and res, proc.stderr[-3000:]
    path = res["SubmarinePlant"]
    assert _start_value(path, "q0.x") == 3.0
    assert _start_value(fmus.path["SubmarinePlant"], "q0.x") == 2.0
    return path


def test_variant_alone_runs_its_own_code(variant_plant):
    proc, res = run_python(RUN_SCRIPT, json.dumps([variant_plant]))
    assert proc.returncode == 0 and res, proc.stderr[-3000:]
    (run,) = res["runs"]
    assert run["q0.x"] == 3.0 and abs(run["q.x"] - 3.0) < 0.01, run


@pytest.mark.parametrize("order", ["original-first", "variant-first"])
def test_two_builds_in_one_process(fmus, variant_plant, order):
    paths = [str(fmus.path["SubmarinePlant"]), variant_plant]
    expected = [2.0, 3.0]
    if order == "variant-first":
        paths.reverse()
        expected.reverse()
    proc, res = run_python(RUN_SCRIPT, json.dumps(paths))
    assert proc.returncode == 0 and res, proc.stderr[-3000:]
    assert [r.get("q0.x") for r in res["runs"]] == expected, res["runs"]


MIXED_SCRIPT = r"""
import json, shutil, sys, tempfile
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from subcontact.cosim import fmilog
msgs = {}
out = {}
for fmu in sys.argv[1:]:
    md = read_model_description(fmu)
    d = extract(fmu, unzipdir=tempfile.mkdtemp())
    name = f"i{len(out)}"
    cb = fmilog.LogCallbacks(lambda n, st, cat, m: msgs.setdefault(n, []).append(m))
    s = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    s.instantiate(callbacks=cb.struct, loggingOn=True)
    s.freeInstance()
    shutil.rmtree(d)          # as fmpy.simulate_fmu does: the next FMU must not need these files
    out[fmu] = " ".join(msgs.get(name, []))
print(json.dumps(out))
"""


def test_pure_and_compiled_builds_in_one_process_each_run_their_own_glue(fmus, tmp_path):  # noqa: F811
    """A --pure build and a compiled build of the same sources, loaded one after the other in either order
    (the first one's extraction deleted): the compiled FMU takes the compiled glue's C interface, the pure
    one runs Python methods. Both used to share one package name, so the second ran the first's modules:
    pure first made the compiled FMU run pure Python (slower, silently), compiled first the reverse."""
    from subcontact.build import build_all
    pure = build_all(tmp_path / "pure", models=["ReferenceGenerator"], pure=True)["ReferenceGenerator"]
    compiled = fmus.path["ReferenceGenerator"]
    for order in ((pure, compiled), (compiled, pure)):
        proc, res = run_python(MIXED_SCRIPT, *order)
        assert res is not None, proc.stderr[-2000:]
        assert "compiled glue's C interface" in res[str(compiled)], res
        assert "every call through Python methods" in res[str(pure)], res
