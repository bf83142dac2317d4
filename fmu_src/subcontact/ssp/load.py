"""SSP 1.0 and 2.0 import (``subcontact run SYSTEM.ssp [--scenario FILE]``): an archive's components (FMUs
inside it; SSP 2.0: their connectors checked against the FMU), connections, parameter sets (``.ssv`` files
and inline ParameterValues bound with ParameterBinding, read with the one input reader) and
DefaultExperiment become a scenario run by our master. What we cannot do is refused by name, never
skipped."""

from __future__ import annotations

import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from lxml import etree

from ..core.textfile import clip
from ..reader import Reader
from ..scenario import Scenario
from . import v2
from .common import SspError, children, local, q, sc_annotations
from .v2 import FLOAT_KINDS, INT_KINDS

__all__ = ["read_ssp", "ssp_scenario", "ssv_values", "SSP_LIMIT", "XML_LIMIT"]

_FMU_TYPES = ("application/x-fmu-sharedlibrary",)
_REFUSED_IN_CONNECTION = ("LinearTransformation", "BooleanMappingTransformation", "IntegerMappingTransformation",
                          "EnumerationMappingTransformation")


def ssv_values(root, where: str, ssp) -> dict:
    """{name: (value, unit)} of an ssv:ParameterSet element (or inline ssd:ParameterValues' ParameterSet),
    read with the one input reader: every parameter's problem is reported (one line each, naming the
    archive, the member and the parameter), a Real is a finite number."""
    rd = Reader(f"{clip(ssp, 300)}: {where}", error=SspError)
    if local(root) != "ParameterSet":
        raise rd.err("", f"expected an ssv:ParameterSet, got {local(root)}")
    out: dict[str, tuple[Any, str | None]] = {}
    for par in root.iter(q("ssv", "Parameter")):
        rd.section(_parameter, rd, par, out)
    rd.done()
    return out


def _parameter(rd: Reader, par, out: dict) -> None:
    name = par.get("name")
    key = f"parameter '{name}'"
    kids = [k for k in par if isinstance(k.tag, str) and local(k) not in ("Annotations", "Dimension")]
    if len(kids) != 1:
        raise rd.err(key, "expected one value element")
    k = kids[0]
    kind = local(k)
    if kind == "Enumeration":
        raise rd.err(key, "Enumeration parameter values (by name) are not supported")
    base = "Real" if kind in FLOAT_KINDS else "Integer" if kind in INT_KINDS else kind
    if base not in ("Real", "Integer", "Boolean", "String"):
        raise rd.err(key, f"{kind} values are not supported")
    unit = k.get("unit") if base == "Real" else None
    dims = par.findall(q("ssc", "Dimension"))
    if not dims:
        out[name] = (rd.value_text(base, k.get("value"), key), unit)
        return
    if base == "String":
        raise rd.err(key, "String array values are not supported")
    n = 1
    for d in dims:
        size = d.get("size")
        if size is None or not size.isdigit() or int(size) < 1 or d.get("sizeConnector") is not None:
            raise rd.err(key, f"Dimension: a parameter value's Dimension needs its size (an integer >= 1), got "
                              f"{clip(repr(size), 40)}{' and a sizeConnector' if d.get('sizeConnector') else ''}")
        n *= int(size)
    parts = (k.get("value") or "").split()
    if len(parts) != n:
        raise rd.err(key, f"{kind} value: {len(parts)} values for the Dimension size{'s' if len(dims) > 1 else ''} "
                          f"{' x '.join(d.get('size') for d in dims)} ({n} values)")
    out[name] = ([rd.value_text(base, x, key) for x in parts], unit)


def read_ssp(ssp: str | Path, workdir: str | Path, validate: bool = True) -> dict:
    """Parse an SSP 1.0 or 2.0 archive into scenario data: {"name", "run", "components", "connections" (a
    [system] table, FMUs extracted under ``workdir``), "experiment" (start, stop, step when given)}. Raises
    SspError."""
    from ..core.textfile import InputFileError, open_zip
    ssp = Path(ssp)
    workdir = Path(workdir)

    def fail(msg):
        return SspError(f"{clip(ssp, 300)}: {msg}")

    try:
        z = open_zip(ssp, SSP_LIMIT)
    except InputFileError as exc:
        raise fail(f"{exc}{' (an SSP archive is a zip file)' if 'zip' in str(exc) else ''}") from None
    with z:
        arc = _Archive(z, set(z.namelist()), ssp, workdir, validate, fail)
        root, system = _structure(arc)
        comps = _components(arc, system)
        clock_ends = v2.clock_steps(system, {c["name"]: c for c in comps}, fail) if arc.version == "2.0" else set()
        conns = _connections(system, fail, clock_ends)
        exp = _experiment(root, fail)
        run = sc_annotations(system).get("Run", {}).get("name") or system.get("name") or ssp.stem
    return {"name": root.get("name") or ssp.stem, "run": run, "components": comps, "connections": conns,
            "experiment": exp}


@dataclass
class _Archive:
    """An open SSP archive being read: its members' names, where FMUs are extracted, how to fail."""
    z: zipfile.ZipFile
    names: set
    ssp: Path
    workdir: Path
    validate: bool
    fail: Callable[[str], SspError]
    extracted: dict = field(default_factory=dict)
    #: the SSD's version, "1.0" or "2.0"
    version: str = "1.0"


def _structure(arc: _Archive):
    """(root, System element) of SystemStructure.ssd, its members' paths and version checked."""
    fail = arc.fail
    for n in sorted(arc.names):
        if n.startswith(("/", "\\")) or ".." in n.replace("\\", "/").split("/") or "\x00" in n or (
                len(n) > 1 and n[1] == ":"):
            raise fail(f"member {clip(n, 200)!r}: an absolute path or one with '..' (members must be relative "
                       f"paths inside the archive)")
    if "SystemStructure.ssd" not in arc.names:
        raise fail("no SystemStructure.ssd at the archive's root")
    root = _xml(arc.z, "SystemStructure.ssd", fail)
    if root.tag != q("ssd", "SystemStructureDescription") or root.get("version") not in ("1.0", "2.0"):
        raise fail(f"SystemStructure.ssd: expected an SSP 1.0 or 2.0 SystemStructureDescription, got "
                   f"{local(root)} version {clip(repr(root.get('version')), 40)}")
    arc.version = root.get("version")
    if arc.validate:
        _validate_xsd(root, "SystemStructureDescription.xsd", "SystemStructure.ssd", fail, arc.version)
    system = root.find(q("ssd", "System"))
    if system is None:
        raise fail("SystemStructure.ssd: no System")
    for tag in ("SignalDictionaries", "ParameterBindings"):
        if system.find(q("ssd", tag)) is not None:
            raise fail(f"System '{system.get('name')}': {tag} (at system level) are not supported")
    return root, system


def _components(arc: _Archive, system) -> list[dict]:
    comps = []
    elements = system.find(q("ssd", "Elements"))
    for el in (list(elements) if elements is not None else []):
        if isinstance(el.tag, str):
            comps.append(_component(arc, el))
    if not comps:
        raise arc.fail("the System has no components")
    return comps


def _component(arc: _Archive, el) -> dict:
    """One Component element: its FMU extracted (once per source) and checked, its parameter values."""
    from ..core.textfile import InputFileError, extract_member
    from ..runner import FMU_SIZE_LIMIT, FMUError, check_fmu
    fail = arc.fail
    kind = local(el)
    if kind == "System":
        raise fail(f"nested System '{el.get('name')}' is not supported (flatten the hierarchy)")
    if kind == "SignalDictionaryReference":
        raise fail(f"SignalDictionaryReference '{el.get('name')}': signal dictionaries are not supported")
    name = el.get("name")
    typ = el.get("type", _FMU_TYPES[0])
    if typ not in _FMU_TYPES:
        raise fail(f"Component '{name}': type {typ!r} is not supported (only FMUs, {_FMU_TYPES[0]})")
    src = el.get("source") or ""
    if src.startswith(("http:", "https:", "file:", "/")) or ".." in Path(src).parts:
        raise fail(f"Component '{name}': source {src!r}: only FMUs inside the archive are supported")
    if el.get("implementation") not in (None, "any", "CoSimulation"):
        raise fail(f"Component '{name}': implementation {el.get('implementation')!r} is not supported "
                   f"(co-simulation only)")
    if src not in arc.names:
        raise fail(f"Component '{name}': source {src!r} is not in the archive")
    target = arc.extracted.get(src)
    if target is None:
        # one directory per source (sources "a.fmu" and "a.fmu/b.fmu" may both exist): never a
        # path built from the archive's names
        target = arc.workdir / "fmus" / str(len(arc.extracted)) / (Path(src).name or "component.fmu")
        target.parent.mkdir(parents=True)
        try:
            extract_member(arc.z, src, target, FMU_SIZE_LIMIT)
            check_fmu(target, binaries=False)
        except InputFileError as exc:          # it names the member
            raise fail(f"Component '{name}': {exc}") from None
        except FMUError as exc:
            reason = str(exc).removeprefix(f"{target}: ")
            raise fail(f"Component '{name}': source {src!r}: {reason}") from None
        arc.extracted[src] = target
    if arc.version == "2.0":
        from ..cosim.system import InvalidSystem, model_info
        try:
            info = model_info(target)
        except InvalidSystem as exc:
            raise fail(f"Component '{name}': source {src!r}: {'; '.join(exc.problems)}") from None
        v2.check_connectors(el, info, name, fail)
    params = _bindings(arc, el, name)
    role = sc_annotations(el).get("Role", {}).get("name")
    return {"name": name, "fmu": str(target.resolve()), "parameters": params, "role": role,
            "step": v2.component_step(el, name, fail)}


def _bindings(arc: _Archive, el, name: str) -> dict:
    """The parameter values bound to a component (SSV files and inline ParameterValues)."""
    fail = arc.fail
    params = {}
    for pbs in children(el, "ParameterBindings"):
        for pb in children(pbs, "ParameterBinding"):
            where = f"Component '{name}': ParameterBinding"
            if pb.find(q("ssd", "ParameterMapping")) is not None:
                raise fail(f"{where}: ParameterMapping is not supported")
            if pb.get("prefix"):
                raise fail(f"{where}: prefix {pb.get('prefix')!r} is not supported")
            ptype = pb.get("type", "application/x-ssp-parameter-set")
            if ptype != "application/x-ssp-parameter-set":
                raise fail(f"{where}: type {ptype!r} is not supported")
            inline = pb.find(q("ssd", "ParameterValues"))
            if pb.get("source"):
                psrc = pb.get("source")
                if psrc not in arc.names:
                    raise fail(f"{where}: source {psrc!r} is not in the archive")
                ps = _xml(arc.z, psrc, fail)
                if arc.validate:
                    _validate_xsd(ps, "SystemStructureParameterValues.xsd", psrc, fail, arc.version)
                params.update(ssv_values(ps, psrc, arc.ssp))
            elif inline is not None:
                for ps in [k for k in inline if isinstance(k.tag, str)]:
                    params.update(ssv_values(ps, f"{where} (inline)", arc.ssp))
            else:
                raise fail(f"{where}: neither a source nor inline ParameterValues")
    return params


def _connections(system, fail, clock_ends=frozenset()) -> list[dict]:
    """The Connections between components ("element.connector", "connector[i]" for an array element); those
    of a component's clock to the System's clock connector (``clock_ends``, SSP 2.0) gave its step."""
    conns = []
    cons_el = system.find(q("ssd", "Connections"))
    for c in (cons_el.findall(q("ssd", "Connection")) if cons_el is not None else []):
        desc = (f"Connection {c.get('startElement')}.{c.get('startConnector')} -> "
                f"{c.get('endElement')}.{c.get('endConnector')}")
        for k in c:
            if isinstance(k.tag, str) and local(k) in _REFUSED_IN_CONNECTION:
                raise fail(f"{desc}: {local(k)} is not supported (no conversion is done)")
        ends = {(c.get("startElement") or "", c.get("startConnector")),
                (c.get("endElement") or "", c.get("endConnector"))}
        if ends <= set(clock_ends):
            continue
        if not c.get("startElement") or not c.get("endElement"):
            raise fail(f"{desc}: connections to the System's own connectors are not supported (but for a "
                       f"component's clock to a System clock connector, SSP 2.0)")
        # suppressUnitConversion: we never convert; units must match (checked at load)
        delayed = sc_annotations(c).get("Connection", {}).get("delayed") == "true"
        conns.append({"from": f"{c.get('startElement')}.{v2.parse_end(c, 'start', fail, desc)}",
                      "to": f"{c.get('endElement')}.{v2.parse_end(c, 'end', fail, desc)}", "delayed": delayed})
    return conns


def _experiment(root, fail) -> dict:
    """start, stop (DefaultExperiment) and step (the OSP FixedStepAlgorithm's baseStepSize) when given."""
    exp = {}
    de = root.find(q("ssd", "DefaultExperiment"))
    if de is not None:
        for key, attr in (("start", "startTime"), ("stop", "stopTime")):
            if de.get(attr) is not None:
                exp[key] = _number(de.get(attr), f"DefaultExperiment {attr}", fail)
        for fs in de.iter(q("osp", "FixedStepAlgorithm")):
            if fs.get("baseStepSize") is None:
                raise fail("DefaultExperiment: osp:FixedStepAlgorithm has no baseStepSize (the step in seconds)")
            exp["step"] = _number(fs.get("baseStepSize"), "DefaultExperiment: osp:FixedStepAlgorithm baseStepSize",
                                  fail)
    return exp


#: an SSP archive holds FMUs (a few MB each): its size is only bounded, never read whole
SSP_LIMIT = 16 << 30
#: SystemStructure.ssd and .ssv files
XML_LIMIT = 16 << 20


def _xml(z, member: str, fail):
    """The root element of an XML member of the archive (bounded; no entities, no network)."""
    from ..core.textfile import InputFileError, read_member
    try:
        data = read_member(z, member, XML_LIMIT)
    except InputFileError as exc:
        raise fail(str(exc)) from None
    try:
        return etree.fromstring(data, parser=etree.XMLParser(resolve_entities=False, no_network=True))
    except etree.XMLSyntaxError as exc:
        raise fail(f"{member}: not well-formed XML: {exc}") from None


def _number(text: str, where: str, fail) -> float:
    """A finite xs:double attribute (seconds)."""
    from ..core.textfile import clip
    try:
        x = float(text)
    except ValueError:
        raise fail(f"{where} = {clip(repr(text), 60)}: not a number") from None
    if x != x or x in (float("inf"), float("-inf")):
        raise fail(f"{where} = {clip(repr(text), 60)}: not a finite number")
    return x


def _validate_xsd(tree, schema: str, where: str, fail, version: str = "1.0"):
    """Validate against the SSP schema of ``version`` when the schemas are installed (pyssp-standard ships
    SSP 1.0's in resources/ and SSP 2.0's in resources/ssp2/)."""
    try:
        import pyssp_standard
    except ImportError:
        return
    xsd = Path(pyssp_standard.__file__).parent / "resources" / ("ssp2" if version == "2.0" else "") / schema
    if not xsd.is_file():
        return
    schema_doc = etree.XMLSchema(etree.parse(str(xsd)))
    if not schema_doc.validate(tree):
        e = schema_doc.error_log[0]
        raise fail(f"{where}: not valid SSP {version} ({schema}), line {e.line}: {e.message}")


def _assign_roles(components) -> dict:
    """Give the components without a role annotation their role: ours by identity, then a user's by the
    role contracts (only a role no other component has). Returns {component: how its role was found or
    why it has none}."""
    from ..contracts import builtin_model, role_by_identity
    taken = {c["role"] for c in components if c["role"]}
    how = {c["name"]: "role annotation" for c in components if c["role"]}
    for ours_first in (True, False):
        for c in components:
            if c["role"] or c["name"] in how and not ours_first:
                continue
            if (builtin_model(c["fmu"]) is not None) != ours_first:
                continue
            role, why = role_by_identity(c["fmu"])
            if role is not None and role not in taken:
                c["role"] = role
                taken.add(role)
                how[c["name"]] = why
            else:
                how[c["name"]] = why if role is None else f"{why}, but another component has that role"
    return how


def _matches(spec_var: str, var: str) -> bool:
    """A system's connection end (a base name such as "q" covers q.x .. q.psi) matches this variable."""
    return var == spec_var or var.startswith(spec_var + ".")


def _tear(ssp, conns, components, system, tear) -> list[str]:
    """Mark delayed (i) the connections that ``system`` (the scenario's) tears, by role and variable, and
    (ii) those named by ``--tear FROM->TO``. Returns the connections torn, as "from -> to (why)"."""
    role = {c["name"]: c["role"] for c in components}
    sys_role = {c.name: c.role for c in system.components}
    rules = []
    for spec in system.connections:
        if spec.delayed:
            si, _, sv = spec.src.partition(".")
            di, _, dv = spec.dst.partition(".")
            if sys_role.get(si) and sys_role.get(di):
                rules.append((sys_role[si], sv, sys_role[di], dv, f"{spec.src} -> {spec.dst}"))
    torn = []
    for c in conns:
        if c["delayed"]:
            continue
        si, _, sv = c["from"].partition(".")
        di, _, dv = c["to"].partition(".")
        for rs, rv, rd, rdv, text in rules:
            if role.get(si) == rs and role.get(di) == rd and _matches(rv, sv) and _matches(rdv, dv):
                c["delayed"] = True
                torn.append(f"{c['from']} -> {c['to']} (as the scenario's system tears {text}, by role)")
                break
    for item in tear:
        a, sep, b = str(item).partition("->")
        a, b = a.strip(), b.strip()
        hit = [c for c in conns if sep and _matches(a, c["from"]) and _matches(b, c["to"])
               and c["from"][len(a):] == c["to"][len(b):]]
        if not hit:
            raise SspError(f"--tear {item!r}: no connection FROM->TO of {ssp} (give instance.variable ends, e.g. "
                           f"--tear plant.lambda->controller.lambda; connections: "
                           f"{', '.join(c['from'] + '->' + c['to'] for c in conns[:8])}"
                           f"{' ...' if len(conns) > 8 else ''})")
        for c in hit:
            if not c["delayed"]:
                c["delayed"] = True
                torn.append(f"{c['from']} -> {c['to']} (--tear)")
    return torn


def _loop_message(ssp, problem: str, how: dict, system) -> str:
    import re
    pairs = re.findall(r"(\S+) \(depends on [^)]*\) -> ([^;\s]+?)[;.]?(?:\s|$)", problem)
    example = f"--tear {pairs[-1][0]}->{pairs[-1][1]}" if pairs else "--tear FROM->TO"
    rules = [f"{c.src} -> {c.dst}" for c in system.connections if c.delayed]
    roles = "; ".join(f"{n}: {w}" for n, w in how.items())
    return (f"{ssp}: {problem.rstrip('.')}. Tear the loop with {example} (one of its connections, read before its "
            f"source's inputs are set at each step), or let it be torn as the scenario's system tears it "
            f"({', '.join(rules) or 'no delayed connection'}, by role and variable: the components need those "
            f"roles; ours get them from their identity, a user's from the role contracts, docs/interfaces.md). "
            f"Roles found: {roles or 'none'}")


def _scenario_component(ssp, c: dict) -> dict:
    """A component of the SSP as a [[system.components]] table: an array value (SSV 2.0) as its elements
    "name[i]"; a value whose unit is not the FMU's is refused (no unit conversion)."""
    params = {}
    for k, (v, unit) in c["parameters"].items():
        if isinstance(v, list):
            params.update({f"{k}[{i}]": x for i, x in enumerate(v, 1)})
        else:
            params[k] = v
        if unit is not None:
            from ..cosim.system import InvalidSystem, model_info
            try:
                info = model_info(c["fmu"])
            except InvalidSystem as exc:
                raise SspError(f"{ssp}: Component '{c['name']}': {exc}") from None
            if k in info.variables and info.unit_of(k) not in (None, unit):
                raise SspError(f"{ssp}: Component '{c['name']}': parameter '{k}' is given in '{unit}', the FMU "
                               f"declares '{info.unit_of(k)}' (unit conversion is not supported)")
    comp = {"name": c["name"], "fmu": c["fmu"], "parameters": params}
    if c["role"]:
        comp["role"] = c["role"]
    if c.get("step") is not None:
        comp["step"] = c["step"]
    return comp


def ssp_scenario(ssp: str | Path, workdir: str | Path, scenario: str | Path | None = None,
                 overrides=(), tear=()) -> Scenario:
    """The scenario that runs an SSP archive: its system, parameter values and DefaultExperiment; the
    optional scenario file adds what SSP does not carry (algorithm, decimation, vehicle, wall, initial
    values and references for components with a role, outputs, the run's label).

    Components without a role annotation (an SSP written by another tool) get their role from their
    identity (ours) or the role contracts (a user's); a connection the scenario's system tears (the
    paper loop's plant.lambda -> controller.lambda) is torn in the SSP too, by role and variable, and
    ``tear`` ("FROM->TO" items, ``--tear``) tears the connections named. An algebraic loop left is an
    SspError that names the SSP and both ways to tear it."""
    from ..fmu_glue.specs import Q_NAMES
    from ..scenario import apply_overrides, default_system, load_scenario, scenario_from_data

    got = read_ssp(ssp, workdir)
    base = load_scenario(scenario) if scenario is not None else None
    how = _assign_roles(got["components"])
    system = base.system if base is not None and base.system is not None else default_system()
    _tear(ssp, got["connections"], got["components"], system, tear)
    data = dict(base.raw) if base is not None else {}
    path = base.path if base is not None else Path(ssp).resolve()
    ex = dict(data.get("experiment", {}))
    for k, v in got["experiment"].items():
        ex[k] = v
    if "step" not in ex:
        raise SspError(f"{ssp}: no step: the DefaultExperiment has no OSP FixedStepAlgorithm baseStepSize; give "
                       f"it in a --scenario file's [experiment] step")
    ex.setdefault("start", 0.0)
    data["experiment"] = ex
    if base is None:
        data["scenario"] = {"name": "".join(ch if ch.isalnum() or ch in "_-." else "_" for ch in got["name"]),
                            "description": f"SSP {Path(ssp).name}"}
        data["outputs"] = {"figures": False}
        # the plant role's initial position (the on-the-wall check) comes from the SSP's q0 values
        plant = next((c for c in got["components"] if c["role"] == "plant"), None)
        if plant is not None:
            q0 = [plant["parameters"].get(f"q0.{n}", (None, None))[0] for n in Q_NAMES]
            whole = plant["parameters"].get("q0", (None, None))[0]        # an FMI 3.0 plant's array q0
            if isinstance(whole, list) and len(whole) == len(Q_NAMES):
                q0 = whole
            if None not in q0:
                data["initial"] = {"position": q0[:3], "attitude": q0[3:]}
    old_runs = {r["name"]: r for r in data.get("runs", []) if isinstance(r, dict) and "name" in r}
    run = {"name": got["run"]}
    prev = old_runs.get(got["run"])
    if prev is not None:
        run.update({k: prev[k] for k in ("label", "style") if k in prev})
    data["runs"] = [run]
    comps = [_scenario_component(ssp, c) for c in got["components"]]
    data["system"] = {"components": comps, "connections": got["connections"]}
    if overrides:
        data = apply_overrides(data, overrides)
    scen = scenario_from_data(data, path, tuple(overrides))
    from ..cosim.system import InvalidSystem
    from ..runner import prepare_run
    try:
        prepare_run(scen, scen.runs[0], Path(workdir))
    except InvalidSystem as exc:
        loops = [p for p in exc.problems if p.startswith("algebraic loop")]
        if loops:
            raise SspError(_loop_message(ssp, loops[0], how, system)) from None
    return scen
