"""The one registry of our FMUs (subcontact/registry.py) agrees with the shells on disk, and the build,
scenario loading, the contract checks and the reference files read it rather than a list of their own."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from subcontact import build, contracts, reffiles, registry, scenario

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("e", registry.FMUS, ids=lambda e: e.model)
def test_entry_matches_its_shell_and_reference_files(e):
    shell = ROOT / e.script
    assert shell.is_file(), shell
    classes = [n.name for n in ast.parse(shell.read_text()).body if isinstance(n, ast.ClassDef)]
    assert e.model in classes, f"{shell}: no class {e.model} (classes: {classes})"
    for f in e.reference_files:
        assert (ROOT / e.folder / f).is_file(), ROOT / e.folder / f
    assert (ROOT / e.folder / f"{e.model}_in.csv").is_file() == e.has_inputs


def test_every_shell_and_reference_file_on_disk_is_registered():
    folders = sorted({e.folder for e in registry.FMUS})
    known = {e.model for e in registry.FMUS}
    for folder in folders:
        for ref in (ROOT / folder).glob("*_ref.csv"):
            assert ref.name[: -len("_ref.csv")] in known, f"{ref}: reference file of an unregistered FMU"
    shells = {e.script for e in registry.FMUS}
    for folder in folders:
        for py in (ROOT / folder).glob("*.py"):
            tree = ast.parse(py.read_text())
            if any(isinstance(n, ast.ClassDef) for n in tree.body):
                assert f"{folder}/{py.name}" in shells, f"{py}: an FMU shell missing from registry.py"


def test_roles_and_controllers():
    assert registry.MODELS == tuple(e.model for e in registry.FMUS)
    assert len(set(registry.MODELS)) == len(registry.MODELS) == 7
    assert {e.model for e in registry.by_role("plant")} == {"SubmarinePlant"}
    assert {e.model for e in registry.by_role("reference")} == {"ReferenceGenerator"}
    assert set(registry.CONTROLLERS.values()) == {e.model for e in registry.by_role("controller")}
    assert registry.entry("Sensors").role is None and registry.entry("Thrusters").role is None
    with pytest.raises(KeyError, match="not one of our FMUs"):
        registry.entry("NoSuchModel")


def test_consumers_read_the_registry():
    assert [(d.model, d.script) for d in build.FMUS] == [(e.model, e.script) for e in registry.FMUS]
    assert tuple(scenario.BUILTIN_FMUS) == registry.MODELS
    assert scenario.CONTROLLERS == registry.CONTROLLERS
    assert contracts.BUILTIN_ROLES == registry.ROLES
    assert reffiles.FOLDERS == registry.FOLDERS


def test_no_model_list_kept_by_hand():
    """No module of the package and no test spells out five or more of our seven model names in one literal
    (a tuple, list, set or dict): such a list is a second copy of the registry. (A deliberate subset of a
    few, such as a test's choice of FMUs to build pure, is not a copy.)"""
    names = set(registry.MODELS)
    offenders = []
    files = sorted((ROOT / "fmu_src" / "subcontact").rglob("*.py")) + sorted((ROOT / "tests").glob("*.py"))
    for p in files:
        if p.name == "registry.py":
            continue
        for node in ast.walk(ast.parse(p.read_text())):
            elts = (node.elts if isinstance(node, (ast.Tuple, ast.List, ast.Set))
                    else node.keys if isinstance(node, ast.Dict) else None)
            if elts is None:
                continue
            hits = {e.value for e in elts if isinstance(e, ast.Constant) and e.value in names}
            if len(hits) >= 5:
                offenders.append(f"{p.relative_to(ROOT)}:{node.lineno}: {sorted(hits)}")
    assert offenders == [], "model lists kept by hand:\n" + "\n".join(offenders)
