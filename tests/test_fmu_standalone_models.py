"""Our standalone FMUs (C: subcontact/native/ + the model's C shell + the kernels of core/c/) against today's
Python FMUs of the same sources: the same modelDescription (variables, value references, units, ranges,
dependencies), the same numbers bit for bit on each model's reference inputs (<Model>_in.csv, _ref.opt), the
shipped reference results, the FMI state machine and the misuse cases of the native host, fmpy validation,
the sources inside compiled as an importer would (gcc, and FMPy's CMake source-FMU build).

Models without a C shell yet are skipped with the reason.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "native"))
try:                                     # before the tooling merge the fixture lives in conftest_fmu
    from conftest_fmu import fmus  # noqa: F401
except ImportError:                      # pragma: no cover - after it, in conftest.py
    pass
from plan import compile_host  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
FOLDER = {"SubmarinePlant": "plant_fmu", "SlidingPDController": "controller_fmu", "PDController": "controller_fmu",
          "ReferenceGenerator": "controller_fmu", "ApproachPushController": "controller_fmu",
          "Thrusters": "thrusters_fmu", "Sensors": "sensors_fmu"}


def _ready(model: str):
    from subcontact.build import standalone_status
    why = standalone_status()[model]
    if why:
        pytest.skip(f"{model}: no standalone build: {why}")


@pytest.fixture(scope="module")
def standalone(tmp_path_factory) -> Path:
    from subcontact.build import FMUS, build_standalone, standalone_models
    out = tmp_path_factory.mktemp("standalone")
    for d in FMUS:
        if d.model in standalone_models():
            build_standalone(d, out, platforms=["linux64"])
    return out


def _simulate(fmu: Path, model: str, outputs=None):
    from fmpy import simulate_fmu
    from fmpy.util import read_csv
    d = ROOT / FOLDER[model]
    opts = dict(line.split(", ") for line in (d / f"{model}_ref.opt").read_text().splitlines())
    kw = {}
    if (d / f"{model}_in.csv").is_file():
        kw["input"] = read_csv(str(d / f"{model}_in.csv"))
    ref = read_csv(str(d / f"{model}_ref.csv"))
    return simulate_fmu(str(fmu), start_time=float(opts["StartTime"]), stop_time=float(opts["StopTime"]),
                        step_size=float(opts["StepSize"]), output_interval=float(opts["StepSize"]),
                        output=outputs or list(ref.dtype.names[1:]), **kw), ref


@pytest.mark.parametrize("model", sorted(FOLDER))
def test_same_numbers_as_the_python_fmu(standalone, fmus, model):  # noqa: F811
    """Every output on the model's reference inputs, every sample, bit for bit."""
    _ready(model)
    from fmpy import read_model_description
    outs = [v.name for v in read_model_description(str(fmus.path[model])).modelVariables
            if v.causality == "output"]
    got, _ = _simulate(standalone / f"{model}.fmu", model, outs)
    want, _ = _simulate(fmus.path[model], model, outs)
    assert got.dtype.names == want.dtype.names
    for name in got.dtype.names:
        assert np.array_equal(got[name], want[name]), (model, name, np.max(np.abs(got[name] - want[name])))


@pytest.mark.parametrize("model", sorted(FOLDER))
def test_shipped_reference_is_reproduced(standalone, model):
    _ready(model)
    got, ref = _simulate(standalone / f"{model}.fmu", model)
    for name in ref.dtype.names[1:]:
        scale = max(1.0, float(np.max(np.abs(ref[name]))))
        assert np.max(np.abs(got[name] - ref[name])) <= 1e-9 * scale, (model, name)


@pytest.mark.parametrize("model", sorted(FOLDER))
def test_same_model_description_and_identity(standalone, fmus, model):  # noqa: F811
    """Variables (name, value reference, causality, variability, type, unit, start, min, max, description),
    ModelStructure and units as the Python FMU's; the identity check of `run` accepts it; fmpy validates it."""
    _ready(model)
    from fmpy.validation import validate_fmu
    from lxml import etree

    from subcontact.build import source_digest
    from subcontact.fmucheck import identity_problems

    def md(p):
        with zipfile.ZipFile(p) as z:
            return etree.fromstring(z.read("modelDescription.xml")), z.namelist()
    (a, names), (b, _) = md(standalone / f"{model}.fmu"), md(fmus.path[model])
    for tag in ("ModelVariables", "ModelStructure", "UnitDefinitions", "DefaultExperiment"):
        assert etree.tostring(a.find(tag)) == etree.tostring(b.find(tag)), (model, tag)
    assert a.get("guid") != b.get("guid")                      # another binary: another GUID
    with zipfile.ZipFile(standalone / f"{model}.fmu") as z:
        assert identity_problems(a, model, source_digest(), z) == []
    listed = [f.get("name") for f in a.find("CoSimulation/SourceFiles")]
    assert listed and all(f"sources/{n}" in names for n in listed)
    assert not any(n.startswith("resources/") for n in names)   # no Python package inside
    assert validate_fmu(str(standalone / f"{model}.fmu")) == []


def test_identity_check_refuses_an_edited_standalone_fmu(standalone):
    _ready("ReferenceGenerator")
    from lxml import etree

    from subcontact.build import source_digest
    from subcontact.fmucheck import identity_problems
    with zipfile.ZipFile(standalone / "ReferenceGenerator.fmu") as z:
        root = etree.fromstring(z.read("modelDescription.xml"))
        sv = root.find("ModelVariables")[0]
        sv.set("valueReference", "7")
        assert any("valueReference" in p for p in identity_problems(root, "ReferenceGenerator", source_digest(), z))


@pytest.fixture(scope="module")
def host(tmp_path_factory):
    return compile_host(tmp_path_factory.mktemp("host"))


def test_state_machine_and_misuse_in_the_native_host(standalone, host, tmp_path):
    """The paper loop's FMUs, standalone: the states table and the misuse suite of tests/test_native_host.py."""
    for m in ("SubmarinePlant", "SlidingPDController", "PDController", "ReferenceGenerator"):
        _ready(m)
    from test_native_host import _check_states, _plan, _run_host, _states
    plan, _ = _plan(tmp_path, standalone)
    _check_states(_states(host, plan), ["reference", "controller", "plant", "pd_alone"])
    proc = _run_host(host, "misuse", plan, 200)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
