"""``subcontact build-fmu SCRIPT.py [--role R]`` and ``subcontact validate PATH.fmu [--role R]``:
a user's own pythonfmu script built into a valid FMU, and any FMU checked.

pythonfmu's modelDescription has no units, no ModelStructure dependencies and no InitialUnknowns, so
fmpy's validation reports problems for every pythonfmu FMU (docs: fmi-toolchain notes). build-fmu
builds the script with pythonfmu, then applies our builder's post-processing
(build.postprocess_model_description): the role contract's units on the variables it names, the
output dependencies (the script's class attribute ``dependencies = {"u.X": ["q.x", ...]}``, else every
output depends on every input, the FMI default made explicit), InitialUnknowns, a deterministic GUID.
The capability flags stay as pythonfmu wrote them (a user's hidden state is theirs to serialize).
The result must validate with zero fmpy problems and fit the role's contract.
"""

from __future__ import annotations

import hashlib
import importlib.util
import shutil
import sys
import tempfile
import zipfile
from pathlib import Path

from lxml import etree

from .core.errors import SubcontactError

__all__ = ["build_user_fmu", "validate_fmu_file", "UserFmuError"]


class UserFmuError(SubcontactError, ValueError):
    """A user's script or FMU that cannot be built or read: the message names the file."""


def _contract_units(role: str | None) -> dict[str, str]:
    from .contracts import CONTRACTS
    roles = [role] if role else list(CONTRACTS)
    out: dict[str, str] = {}
    for r in roles:
        for s in CONTRACTS[r].required + CONTRACTS[r].optional:
            out.setdefault(s.name, s.unit)
    return out


def _declared_dependencies(script: Path, model: str) -> dict | None:
    """The script class's optional ``dependencies`` attribute (imported in isolation)."""
    name = f"_subcontact_user_{hashlib.sha256(str(script).encode()).hexdigest()[:10]}"
    spec = importlib.util.spec_from_file_location(name, script)
    mod = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(mod)
    except Exception as exc:  # noqa: BLE001 - a user's script: report, never a traceback
        raise UserFmuError(f"{script}: cannot import the script: {type(exc).__name__}: {exc}") from None
    finally:
        sys.modules.pop(name, None)
    cls = getattr(mod, model, None)
    deps = getattr(cls, "dependencies", None)
    if deps is not None and not (isinstance(deps, dict) and all(isinstance(v, (list, tuple)) for v in deps.values())):
        raise UserFmuError(f"{script}: {model}.dependencies must be a dict output -> list of inputs")
    return deps


def build_user_fmu(script: str | Path, out_dir: str | Path = ".", role: str | None = None,
                   overwrite: bool = False, project_files=()) -> tuple[Path, list[str]]:
    """Build a user's pythonfmu script into ``out_dir/<Model>.fmu``; returns (path, problems) where
    problems are fmpy's validation problems and the role contract's mismatches (empty: all good)."""
    from fmpy import read_model_description

    from .build import FmuDef, _installed_pythonfmu_builder, _rewrite_zip, postprocess_model_description
    from .fmu_glue.specs import Var

    script = Path(script).resolve()
    if not script.is_file() or script.suffix != ".py":
        raise UserFmuError(f"{script}: not a Python script (.py)")
    out_dir = Path(out_dir)
    digest = hashlib.sha256(script.read_bytes()).hexdigest()[:12]
    FmuBuilder = _installed_pythonfmu_builder()
    with tempfile.TemporaryDirectory(prefix="subcontact-build-fmu-") as tmp:
        try:
            built = Path(FmuBuilder.build_FMU(script, dest=tmp, project_files=[Path(p) for p in project_files]))
        except Exception as exc:  # noqa: BLE001 - pythonfmu raises bare errors for a bad script
            raise UserFmuError(f"{script}: pythonfmu could not build it: {type(exc).__name__}: {exc}") from None
        try:
            md = read_model_description(str(built))
        except Exception as exc:  # noqa: BLE001
            raise UserFmuError(f"{script}: the built modelDescription does not read: {exc}") from None
        model = md.coSimulation.modelIdentifier
        target = out_dir / f"{model}.fmu"
        if target.exists() and not overwrite:
            raise UserFmuError(f"{target}: exists; not overwriting a file (give --overwrite to replace it)")
        deps = _declared_dependencies(script, model)
        units = _contract_units(role)
        inputs = tuple(v.name for v in md.modelVariables if v.causality == "input")
        names = {v.name for v in md.modelVariables}
        variables = []
        for v in md.modelVariables:
            dep = ()
            if v.causality == "output":
                dep = tuple(deps.get(v.name, inputs)) if deps is not None else inputs
                bad = [d for d in dep if d not in inputs]
                if bad:
                    raise UserFmuError(f"{script}: {model}.dependencies['{v.name}'] names {', '.join(bad)}, "
                                       f"which {'are' if len(bad) > 1 else 'is'} not an input")
            variables.append(Var(v.name, v.causality, units.get(v.name) if v.type == "Real" else None,
                                 v.start if v.start is not None else 0.0, v.description or "", v.type,
                                 depends_on=dep))
        if deps is not None and set(deps) - names:
            raise UserFmuError(f"{script}: {model}.dependencies names unknown outputs {sorted(set(deps) - names)}")
        with zipfile.ZipFile(built) as z:
            xml = z.read("modelDescription.xml")
        orig = etree.fromstring(xml).find("CoSimulation")
        new = postprocess_model_description(xml, variables, FmuDef(model, str(script)), digest)
        root = etree.fromstring(new)
        cs = root.find("CoSimulation")
        for flag in ("canGetAndSetFMUstate", "canSerializeFMUstate", "canHandleVariableCommunicationStepSize"):
            if orig.get(flag) is None:
                del cs.attrib[flag]
            else:
                cs.set(flag, orig.get(flag))
        root.set("version", digest)          # the model's version: its script's digest (not ours)
        _rewrite_zip(built, etree.tostring(root, pretty_print=True, xml_declaration=True, encoding="UTF-8"))
        out_dir.mkdir(parents=True, exist_ok=True)
        part = out_dir / f".{model}.fmu.part"
        shutil.copyfile(built, part)
        part.replace(target)
    return target, validate_fmu_file(target, role)


def validate_fmu_file(fmu: str | Path, role: str | None = None) -> list[str]:
    """fmpy's validation problems, a missing Linux binary, and (with ``role``) the contract's mismatches."""
    from fmpy.validation import validate_fmu

    from .build import fmu_platform_problems
    from .contracts import check_contract
    p = Path(fmu)
    if not p.is_file():
        return [f"{p}: file not found"]
    try:
        problems = [str(x) for x in validate_fmu(str(p))]
    except Exception as exc:  # noqa: BLE001 - fmpy on a damaged archive
        return [f"{p}: not a readable FMU: {exc}"]
    problems += [x for x in fmu_platform_problems(p) if "linux64" in x]
    if role:
        problems += [f"role {role}: {x}" for x in check_contract(p, role)]
    return problems
