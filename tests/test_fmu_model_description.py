"""modelDescription.xml of our FMUs (subcontact.registry): fmpy validation, units, ModelStructure dependencies,
state capabilities, and a reproducible build."""

from __future__ import annotations

import xml.etree.ElementTree as ET
import zipfile

import pytest
from conftest_fmu import FC, MODELS, Q, U, V


def _md_bytes(path) -> bytes:
    with zipfile.ZipFile(path) as z:
        return z.read("modelDescription.xml")


def _md(fmus, model):
    root = ET.fromstring(_md_bytes(fmus.path[model]))
    svs = root.find("ModelVariables").findall("ScalarVariable")
    index = {sv.get("name"): i + 1 for i, sv in enumerate(svs)}   # ModelStructure index, 1-based
    return root, svs, index


def _output_deps(root) -> dict[int, str | None]:
    outs = root.find("ModelStructure").find("Outputs")
    assert outs is not None, "no ModelStructure/Outputs"
    deps = {}
    for u in outs.findall("Unknown"):
        idx = int(u.get("index"))
        assert idx not in deps, f"output index {idx} listed twice"
        deps[idx] = u.get("dependencies")      # None: attribute absent (= depends on everything)
    return deps


@pytest.mark.parametrize("model", MODELS)
def test_validate_fmu_no_problems(fmus, model):
    from fmpy.validation import validate_fmu
    problems = validate_fmu(str(fmus.path[model]))
    assert problems == [], problems


@pytest.mark.parametrize("model", MODELS)
def test_every_real_has_a_defined_unit(fmus, model):
    root, svs, _ = _md(fmus, model)
    defined = {u.get("name") for u in root.find("UnitDefinitions").findall("Unit")}
    missing = []
    for sv in svs:
        real = sv.find("Real")
        if real is not None and not real.get("unit"):
            missing.append(sv.get("name"))
        elif real is not None:
            assert real.get("unit") in defined, (sv.get("name"), real.get("unit"))
    assert missing == []
    assert sum(sv.find("Real") is not None for sv in svs) > 10


def test_plant_units_of_the_interface(fmus):
    root, svs, _ = _md(fmus, "SubmarinePlant")
    unit = {sv.get("name"): sv.find("Real").get("unit") for sv in svs if sv.find("Real") is not None}
    for n, u in zip(U, ("N", "N", "N", "N.m", "N.m", "N.m")):
        assert unit[f"u.{n}"] == u
    for n, u in zip(Q, ("m", "m", "m", "rad", "rad", "rad")):
        assert unit[f"q.{n}"] == u
    for n, u in zip(V, ("m/s", "m/s", "m/s", "rad/s", "rad/s", "rad/s")):
        assert unit[f"v.{n}"] == u
    assert unit["lambda"] == "N"
    assert unit["varphi"] == "m"
    assert unit["vehicle.mass"] == "kg"


def test_plant_output_dependencies(fmus):
    root, svs, index = _md(fmus, "SubmarinePlant")
    deps = _output_deps(root)
    outputs = {index[sv.get("name")] for sv in svs if sv.get("causality") == "output"}
    assert set(deps) == outputs, "every output must be listed exactly once in ModelStructure/Outputs"
    u_idx = {index[f"u.{n}"] for n in U}
    feedthrough = ["lambda"] + [f"F_c.{c}" for c in FC] + ["F_t"]   # F_t: friction force, |lambda| times ...
    for name in feedthrough:
        d = deps[index[name]]
        assert d is not None, f"{name}: dependencies attribute missing (would mean 'all')"
        assert {int(i) for i in d.split()} == u_idx, (name, d)
    no_feedthrough = ([f"q.{n}" for n in Q] + [f"v.{n}" for n in V] + [f"q_dot.{n}" for n in Q]
                      + ["varphi", "slip", "n.x", "n.y", "n.z"])
    for name in no_feedthrough:
        assert deps[index[name]] == "", (name, deps[index[name]])
    assert len(feedthrough) + len(no_feedthrough) == len(outputs)


@pytest.mark.parametrize("model", ["SlidingPDController", "PDController"])
def test_controller_outputs_depend_on_inputs(fmus, model):
    root, svs, index = _md(fmus, model)
    deps = _output_deps(root)
    inputs = {index[sv.get("name")] for sv in svs if sv.get("causality") == "input"}
    outputs = {sv.get("name") for sv in svs if sv.get("causality") == "output"}
    assert set(deps) == {index[n] for n in outputs}
    feedback = {index[f"q.{n}"] for n in Q} | {index[f"v.{n}"] for n in V}
    for name in outputs:
        d = deps[index[name]]
        assert d, f"{name}: no dependencies (a controller output has direct feedthrough)"
        got = {int(i) for i in d.split()}
        assert got <= inputs, (name, got - inputs)
        if name.startswith("u."):
            assert feedback <= got, name
            if model == "SlidingPDController":
                assert {index["lambda"], index["lambda_d"]} <= got, name


def test_reference_outputs_have_no_dependencies(fmus):
    root, svs, index = _md(fmus, "ReferenceGenerator")
    assert not [sv for sv in svs if sv.get("causality") == "input"]
    deps = _output_deps(root)
    assert deps and all(d == "" for d in deps.values()), deps


@pytest.mark.parametrize("model", MODELS)
def test_state_capability_flags(fmus, model):
    root, _, _ = _md(fmus, model)
    cs = root.find("CoSimulation")
    assert cs.get("canGetAndSetFMUstate") == "true"
    assert cs.get("canSerializeFMUstate") == "true"
    assert cs.get("modelIdentifier") == model


@pytest.fixture(scope="module")
def rebuilt(fmus, tmp_path_factory):
    """Our FMUs built a second time, into another directory."""
    from subcontact.build import build_all
    return build_all(tmp_path_factory.mktemp("fmus_again"), kind="python")


@pytest.mark.slow
def test_build_twice_gives_identical_model_description(fmus, rebuilt):
    again = rebuilt
    for model in MODELS:
        assert _md_bytes(again[model]) == _md_bytes(fmus.path[model]), model


@pytest.mark.slow
def test_build_twice_gives_identical_archives(fmus, rebuilt):
    """Stronger than required: the whole .fmu is reproducible (fixed zip timestamps, no build date)."""
    again = rebuilt
    for model in MODELS:
        assert again[model].read_bytes() == fmus.path[model].read_bytes(), model
