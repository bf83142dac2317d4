"""``subcontact build-fmu SCRIPT.py [--role R]`` and ``subcontact validate PATH.fmu [--role R]``:
a user's own pythonfmu script built into a valid FMU, and any FMU checked.

pythonfmu's modelDescription has no units, no ModelStructure dependencies and no InitialUnknowns, so
fmpy's validation reports problems for every pythonfmu FMU (docs: fmi-toolchain notes). build-fmu
builds the script with pythonfmu in a child process (the script is imported to build it: a script that
exits or crashes at import ends that process, not ours), then applies our builder's post-processing
(build.postprocess_model_description): the role contract's units on the variables it names, the
output dependencies, InitialUnknowns, a deterministic GUID. An output's dependencies are, first, the
script's class attribute ``dependencies = {"u.X": ["q.x", ...]}``; else the role's direct feedthrough
(contracts.role_dependencies: with ``--role plant`` the motion outputs depend on no input and
``lambda`` on the thrust); else every input, the FMI default made explicit. Without them a plant reads
as an algebraic loop with any controller. The capability flags stay as pythonfmu wrote them (a
user's hidden state is theirs to serialize). The Linux binary is our FMI layer (subcontact.fmi2c, as
in our own FMUs) instead of pythonfmu's, so an exception in the user's code is an fmi2Error of that
call, never a crash of the host. The result must validate with zero fmpy problems and fit the role's
contract.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import os
import shutil
import subprocess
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
    if spec is None or spec.loader is None:
        raise UserFmuError(f"{script}: cannot import the script (not a Python source file)")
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


#: how long the child process that imports and builds a user's script may take
BUILD_TIMEOUT = 600.0


def _child_build(script: str, tmp: str, files: list[str]) -> int:
    """In the child process: build the script with pythonfmu into ``tmp``, read its class's
    ``dependencies``; write ``tmp/result.json`` ({"fmu", "model", "dependencies"} or {"error"})."""
    from fmpy import read_model_description

    from .fmuzip import installed_pythonfmu_builder
    result = {}
    try:
        builder = installed_pythonfmu_builder()
        try:
            built = Path(builder.build_FMU(Path(script), dest=tmp, project_files=[Path(p) for p in files]))
        except Exception as exc:  # noqa: BLE001 - pythonfmu raises bare errors for a bad script
            raise UserFmuError(f"{script}: pythonfmu could not build it: {type(exc).__name__}: {exc}") from None
        try:
            model = read_model_description(str(built)).coSimulation.modelIdentifier
        except Exception as exc:  # noqa: BLE001
            raise UserFmuError(f"{script}: the built modelDescription does not read: {exc}") from None
        result = {"fmu": str(built), "model": model, "dependencies": _declared_dependencies(Path(script), model)}
    except UserFmuError as exc:
        result = {"error": str(exc)}
    (Path(tmp) / "result.json").write_text(json.dumps(result))
    return 0


def _build_in_child(script: Path, tmp: Path, project_files) -> tuple[Path, str, dict | None]:
    """(built FMU, model identifier, declared dependencies) from a child process (see _child_build)."""
    env = dict(os.environ)
    here = str(Path(__file__).resolve().parent.parent)       # this subcontact, whatever the child's path
    env["PYTHONPATH"] = here + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    scratch = tmp / "tmp"            # pythonfmu's own temporary files: inside ours, removed whatever the child does
    scratch.mkdir()
    env["TMPDIR"] = str(scratch)
    code = ("import sys; from subcontact.userfmu import _child_build; "
            "sys.exit(_child_build(sys.argv[1], sys.argv[2], sys.argv[3:]))")
    try:
        proc = subprocess.run([sys.executable, "-c", code, str(script), str(tmp), *map(str, project_files)],
                              capture_output=True, text=True, env=env, timeout=BUILD_TIMEOUT)
    except subprocess.TimeoutExpired:
        raise UserFmuError(f"{script}: building it did not finish within {BUILD_TIMEOUT:.0f} s "
                           f"(does the script block when imported?)") from None
    res = tmp / "result.json"
    if not res.is_file():
        how = (f"was killed by signal {-proc.returncode}" if proc.returncode < 0
               else f"exited with status {proc.returncode}")
        tail = " | ".join(ln for ln in proc.stderr.strip().splitlines()[-2:] if ln.strip())
        raise UserFmuError(f"{script}: the build process {how} before pythonfmu wrote an FMU (the script is "
                           f"imported to build it: does it call os._exit or sys.exit, or crash, at import?)"
                           + (f": {tail}" if tail else ""))
    out = json.loads(res.read_text())
    if "error" in out:
        raise UserFmuError(out["error"])
    return Path(out["fmu"]), out["model"], out["dependencies"]


def _check_out_dir(out_dir: Path):
    """``--out`` must be a directory or a path where one can be made (no file in the way)."""
    for p in (out_dir, *out_dir.parents):
        if p.exists():
            if not p.is_dir():
                what = "--out" if p == out_dir else f"--out {out_dir}: its parent"
                raise UserFmuError(f"{p}: {what} is a file, not a directory")
            if not os.access(p, os.W_OK | os.X_OK):
                raise UserFmuError(f"{p}: not writable (--out {out_dir})")
            return


def build_user_fmu(script: str | Path, out_dir: str | Path = ".", role: str | None = None,
                   overwrite: bool = False, project_files=(), fmi: int = 2) -> tuple[Path, list[str]]:
    """Build a user's pythonfmu script into ``out_dir/<Model>.fmu`` (``fmi=3``: an FMI 3.0 FMU on our FMI 3 layer
    for Python slaves, python_fmi3); returns (path, problems) where problems are fmpy's validation problems and
    the role contract's mismatches (empty: all good)."""
    from fmpy import read_model_description

    from .build import FmuDef, postprocess_model_description
    from .contracts import role_dependencies
    from .fmu_glue.specs import Var
    from .fmuzip import layer_files, rewrite_zip

    if fmi not in (2, 3):
        raise UserFmuError(f"fmi must be 2 or 3, got {fmi!r}")
    script = Path(script).resolve()
    if not script.is_file() or script.suffix != ".py":
        raise UserFmuError(f"{script}: not a Python script (.py)")
    out_dir = Path(out_dir)
    _check_out_dir(out_dir)
    for f in project_files:
        if not Path(f).exists():
            raise UserFmuError(f"{f}: --file not found")
    digest = hashlib.sha256(script.read_bytes()).hexdigest()[:12]
    with tempfile.TemporaryDirectory(prefix="subcontact-build-fmu-") as tmp:
        built, model, deps = _build_in_child(script, Path(tmp), [Path(p).resolve() for p in project_files])
        try:
            md = read_model_description(str(built))
        except Exception as exc:  # noqa: BLE001
            raise UserFmuError(f"{script}: the built modelDescription does not read: {exc}") from None
        target = out_dir / f"{model}.fmu"
        if target.exists() and not overwrite:
            raise UserFmuError(f"{target}: exists; not overwriting a file (give --overwrite to replace it)")
        if target.exists() and not target.is_file():
            raise UserFmuError(f"{target}: exists and is not a file; not replacing it")
        units = _contract_units(role)
        from_role = role_dependencies(role) if role else {}
        inputs = tuple(v.name for v in md.modelVariables if v.causality == "input")
        names = {v.name for v in md.modelVariables}
        variables = []
        for v in md.modelVariables:
            dep: tuple[str, ...] = ()
            if v.causality == "output":
                if deps is not None and v.name in deps:
                    dep, where = tuple(deps[v.name]), f"{model}.dependencies['{v.name}']"
                elif v.name in from_role:
                    # the role's feedthrough, restricted to the inputs this FMU has
                    dep, where = tuple(d for d in from_role[v.name] if d in inputs), ""
                else:
                    dep, where = (inputs if deps is None else tuple(deps.get(v.name, inputs))), ""
                bad = [d for d in dep if d not in inputs]
                if bad:
                    raise UserFmuError(f"{script}: {where} names {', '.join(bad)}, "
                                       f"which {'are' if len(bad) > 1 else 'is'} not an input")
            variables.append(Var(v.name, v.causality, units.get(v.name) if v.type == "Real" else None,
                                 v.start if v.start is not None else 0.0, v.description or "", v.type,
                                 depends_on=dep, variability=v.variability))
        if deps is not None and set(deps) - names:
            raise UserFmuError(f"{script}: {model}.dependencies names unknown outputs {sorted(set(deps) - names)}")
        with zipfile.ZipFile(built) as z:
            xml = z.read("modelDescription.xml")
            module = z.read("resources/slavemodule.txt").decode().strip() \
                if "resources/slavemodule.txt" in z.namelist() else built.stem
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
        md_bytes = etree.tostring(root, pretty_print=True, xml_declaration=True, encoding="UTF-8")
        # our FMI layer as the Linux binary (pythonfmu's when it cannot be compiled here: a warning says so)
        rewrite_zip(built, md_bytes, layer_files("subcontact", model, module, md_bytes))
        if fmi == 3:
            built = _as_fmi3(built, Path(tmp) / "fmi3" / f"{model}.fmu", model, variables, md, orig, digest, script)
        part = out_dir / f".{model}.fmu.{os.getpid()}.part"
        try:
            out_dir.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(built, part)
            part.replace(target)
        except OSError as exc:
            part.unlink(missing_ok=True)
            raise UserFmuError(f"{target}: cannot write the FMU: {exc.strerror or exc}") from None
    return target, validate_fmu_file(target, role)


def _as_fmi3(built: Path, target: Path, model: str, variables, md, orig, digest: str, script: Path) -> Path:
    """The FMI 3.0 build of a user's FMU from its FMI 2.0 build ``built`` (python_fmi3.to_fmi3): the same
    slave, unclocked (its doStep steps the slave), its variability and capability flags kept."""
    from . import __version__
    from .build import FmuDef
    from .build_fmi3 import Md3Options, fmi3_table, model_description3
    from .fmuzip import BuildError
    from .python_fmi3 import PLATFORM3, python3_guid, to_fmi3
    vrs = [v.valueReference for v in md.modelVariables]
    if vrs != list(range(len(vrs))):
        raise UserFmuError(f"{script}: the FMI 3 build needs the value references 0, 1, ... in the order of the "
                           f"variables (pythonfmu's); this FMU has {vrs[:8]}...")
    try:
        table = fmi3_table(model, variables, sampled=False, structural=False)
    except BuildError as exc:
        raise UserFmuError(f"{script}: {exc}") from None
    flags = {"canGetAndSetFMUState": orig.get("canGetAndSetFMUstate") or "false",
             "canSerializeFMUState": orig.get("canSerializeFMUstate") or "false",
             "canHandleVariableCommunicationStepSize": orig.get("canHandleVariableCommunicationStepSize") or "false"}
    guid = python3_guid(model, digest)
    opts = Md3Options(generation=f"subcontact {__version__} build-fmu (pythonfmu script; subcontact FMI 3.0 layer "
                                 f"for Python; binaries: {PLATFORM3})",
                      description=md.description or model, flags=flags, version=digest)
    md3 = model_description3(FmuDef(model, str(script)), table, guid, digest, (PLATFORM3,), opts)
    target.parent.mkdir(parents=True, exist_ok=True)
    try:
        return to_fmi3(built, target, table, md3, model, guid)
    except BuildError as exc:
        raise UserFmuError(f"{script}: {exc}") from None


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
    problems += [x for x in fmu_platform_problems(p) if "linux" in x]
    if role:
        problems += [f"role {role}: {x}" for x in check_contract(p, role)]
    return problems
