"""``subcontact validate``: an FMU file checked as ``run`` would check it (file, archive, binary,
modelDescription as the master reads it; our FMUs' identity; a user's FMU in a role of the default system
and against the role's contract), plus a child process loading the binary and fmpy's validation.

The archive and binary checks themselves are subcontact.fmucheck's; this module adds the run's view.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

from .fmucheck import binary_problems, identity_problems, probe_fmu

__all__ = ["validate_report", "role_system_problems"]


def role_system_problems(fmu_path: Path, role: str, fmu_dir: Path | None = None,
                         notes: list | None = None) -> list[str]:
    """The checks ``subcontact run`` makes of an FMU in ``role`` of the default system (the paper loop of
    scenarios/paper_setpoint.toml with this FMU in the role, our FMUs in the others): the values it takes,
    its binary, connections, causality, types, units, unconnected inputs and algebraic loops. ``notes``
    receives what ``run`` would print (the role's values the FMU does not take)."""
    from .assembly import assemble
    from .cosim.system import InvalidSystem
    from .fmustore import FMUError, ensure_fmus
    from .resources import scenario_path
    from .scenario import ScenarioError, load_scenario, with_overrides

    scen = load_scenario(scenario_path("paper_setpoint"))
    fmu = str(Path(fmu_path).resolve())
    run = {"name": "check", "controller": {"fmu": fmu}} if role == "controller" else \
        {"name": "check", "controller": "sliding_pd", role: {"fmu": fmu}}
    try:
        scen = with_overrides(scen, {"runs": [run]})
        assemble(scen, scen.runs[0], ensure_fmus(fmu_dir),
                 warn=(notes.append if notes is not None else lambda msg: None))
    except InvalidSystem as exc:
        return list(exc.problems)
    except (ScenarioError, FMUError) as exc:
        return [str(exc)]
    return []


def _pythonfmu_made(z: zipfile.ZipFile, root) -> bool:
    return "resources/slavemodule.txt" in z.namelist() or (root.get("generationTool") or "").startswith("PythonFMU")


def validate_report(fmu_path: Path, role: str | None = None, model: str | None = None,
                    fmu_dir: Path | None = None, probe: bool = True) -> tuple[list[str], list[str]]:
    """(problems, warnings) of ``subcontact validate``: the checks ``run`` makes (file, archive, binary,
    modelDescription as the master reads it; with ``model``, our FMU's identity; with ``role``, the FMU in
    that role of the default system and the role's contract), a child process loading and instantiating
    the binary (``probe``), and fmpy's validation. Problems are what ``run`` refuses or what breaks the
    FMU; warnings are fmpy's findings that ``run`` accepts (e.g. a plain pythonfmu FMU's missing
    InitialUnknowns), with the fix. Raises fmustore.FMUError for a file that is no FMU at all."""
    from fmpy.validation import validate_fmu
    from lxml import etree

    from .build import source_digest
    from .contracts import check_contract
    from .cosim.system import InvalidSystem, model_info
    from .fmustore import check_fmu

    p = Path(fmu_path)
    check_fmu(p, binaries=False)
    problems: list[str] = []
    warnings: list[str] = []
    with zipfile.ZipFile(p) as z:
        root = etree.fromstring(z.read("modelDescription.xml"),
                                parser=etree.XMLParser(resolve_entities=False, no_network=True))
        binary = binary_problems(p, z)
        problems += binary
        plain_pythonfmu = _pythonfmu_made(z, root) and model is None
        if model is not None:
            version = root.get("version", "")
            digest = version.rpartition("+")[2]
            if digest == source_digest():
                problems += identity_problems(root, model, digest, z)
            else:
                warnings.append(f"built from other sources (version {version!r}, these sources are "
                                f"+{source_digest()}): its identity is not checked, and `run` rebuilds or refuses "
                                f"it; rebuild with `subcontact build --out DIR`")
    try:
        model_info(p)
    except InvalidSystem as exc:
        problems += exc.problems
    if role:
        problems += [f"role {role}: {x}" for x in check_contract(p, role)]
    if role and not binary:
        notes: list[str] = []
        problems += [f"role {role}: {x}" for x in role_system_problems(p, role, fmu_dir, notes)
                     if f"role {role}: {x}" not in problems]
        warnings += [n.split(": run 'check': ", 1)[-1] for n in notes]
    if probe and not binary:
        problems += probe_fmu(p)
    try:
        found = [" ".join(str(x).split()) for x in validate_fmu(str(p))]
    except Exception as exc:  # noqa: BLE001 - fmpy on a damaged archive
        found = [f"fmpy cannot validate it: {exc}"]
    if found and model is None:
        warnings += [f"fmpy: {x}" for x in found]
        if plain_pythonfmu:
            warnings.append("a plain pythonfmu FMU: pythonfmu writes no units, ModelStructure dependencies or "
                            f"InitialUnknowns; `subcontact build-fmu SCRIPT.py{' --role ' + role if role else ''}` "
                            f"builds its script into an FMU with them (zero fmpy problems); `run` accepts it as it is")
    else:
        problems += [f"fmpy: {x}" for x in found]
    return problems, warnings
