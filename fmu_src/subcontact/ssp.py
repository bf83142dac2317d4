"""SSP 1.0 export and import of a scenario's system (``subcontact export-ssp SCENARIO OUT.ssp``,
``subcontact run SYSTEM.ssp [--scenario FILE]``).

The archive holds ``SystemStructure.ssd`` (components reference -> controller -> plant with their
connectors and units, the connections, DefaultExperiment with the OSP fixed-step annotation that
libcosim reads), the FMUs under ``resources/``, and the scenario's parameter values as one SSV parameter
set per component (``resources/<component>.ssv``), bound to its component with a ParameterBinding.
Written with lxml; validated in the tests against the SSP 1.0 schemas shipped by ``pyssp-standard``.
What SSP has no element for is written as annotations of type ``org.subcontact`` (ignored by other
tools): a connection's ``delayed`` flag, a component's role, the run's name.

Import (:func:`read_ssp`) runs an SSP 1.0 archive in our master: components (FMUs inside the archive),
connections, parameter sets (``.ssv`` files and inline ParameterValues bound with ParameterBinding),
DefaultExperiment (start, stop; the step from the OSP FixedStepAlgorithm annotation). What we cannot
do is refused by name, never skipped: nested systems, signal dictionaries, parameter mappings,
connection transformations (LinearTransformation and the mappings), connections to the system's own
connectors, components that are not FMUs, parameter bindings with a prefix, parameter values whose
unit differs from the FMU's (no unit conversion).
"""

from __future__ import annotations

import zipfile
from pathlib import Path

from lxml import etree

from .fmu_glue.specs import UNITS_SI
from .core.textfile import extract_member
from .runner import FMU_SIZE_LIMIT, FMUError, check_fmu, ensure_fmus, run_system
from .scenario import Scenario, ScenarioError

__all__ = ["export_ssp", "NS", "ssd_tree", "ssv_tree", "read_ssp", "SspError", "ssp_scenario"]

#: annotation type of what SSP has no element for (delayed connections, roles, the run's name)
ANNOTATION = "org.subcontact"
SC_NS = "https://subcontact.invalid/SSP/annotations/1"


class SspError(ScenarioError):
    """An SSP archive we cannot run: the message names the file, the element and what is unsupported."""

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
    "sc": "https://subcontact.invalid/SSP/annotations/1",
}


def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


def _fmt(x: float) -> str:
    return repr(float(x))


def _variables(fmu: Path):
    from fmpy import read_model_description
    md = read_model_description(str(fmu))
    units = {}
    for v in md.modelVariables:
        units[v.name] = v.unit if v.type == "Real" else None
    return md, units


def _units_element(tag_prefix: str, used: set[str]):
    units = etree.Element(_q(tag_prefix, "Units"))
    for name in sorted(used):
        u = etree.SubElement(units, _q("ssc", "Unit"), name=name)
        etree.SubElement(u, _q("ssc", "BaseUnit"), **{k: str(e) for k, e in UNITS_SI[name].items()})
    return units


def ssv_tree(name: str, values: dict, md) -> etree._Element:
    """One SSV 1.0 parameter set: Real/Integer values (with units) of an FMU's parameters."""
    root = etree.Element(_q("ssv", "ParameterSet"), nsmap={k: NS[k] for k in ("ssv", "ssc")},
                         version="1.0", name=name)
    params = etree.SubElement(root, _q("ssv", "Parameters"))
    by_name = {v.name: v for v in md.modelVariables}
    used = set()
    for key, val in values.items():
        var = by_name[key]
        p = etree.SubElement(params, _q("ssv", "Parameter"), name=key)
        if var.type == "Integer":
            etree.SubElement(p, _q("ssv", "Integer"), value=str(int(val)))
        elif var.type == "Boolean":
            etree.SubElement(p, _q("ssv", "Boolean"), value="true" if val else "false")
        elif var.type == "String":
            etree.SubElement(p, _q("ssv", "String"), value=str(val))
        else:
            attrs = {"value": _fmt(val)}
            if var.unit:
                attrs["unit"] = var.unit
                used.add(var.unit)
            etree.SubElement(p, _q("ssv", "Real"), **attrs)
    if used:
        root.append(_units_element("ssv", used))
    return root


def _annotation(parent, tag: str, **attrs):
    anns = etree.SubElement(parent, _q("ssd", "Annotations"))
    ann = etree.SubElement(anns, _q("ssc", "Annotation"), type=ANNOTATION)
    etree.SubElement(ann, _q("sc", tag), **attrs)


def ssd_tree(scen: Scenario, instances, connections, mds, roles=None, run_name=None) -> etree._Element:
    roles = {v: k for k, v in (roles or {}).items()}      # instance name -> role
    root = etree.Element(_q("ssd", "SystemStructureDescription"), nsmap=NS, version="1.0", name=scen.name)
    system = etree.SubElement(root, _q("ssd", "System"), name=scen.name, description=scen.description)
    elements = etree.SubElement(system, _q("ssd", "Elements"))
    used = set()
    for inst in instances:
        md = mds[inst.name]
        comp = etree.SubElement(elements, _q("ssd", "Component"), name=inst.name,
                                type="application/x-fmu-sharedlibrary", source=f"resources/{Path(inst.fmu).name}")
        cons = etree.SubElement(comp, _q("ssd", "Connectors"))
        for v in md.modelVariables:
            if v.causality not in ("input", "output", "parameter"):
                continue
            c = etree.SubElement(cons, _q("ssd", "Connector"), name=v.name, kind=v.causality)
            if v.type == "Integer":
                etree.SubElement(c, _q("ssc", "Integer"))
            else:
                attrs = {"unit": v.unit} if v.unit else {}
                if v.unit:
                    used.add(v.unit)
                etree.SubElement(c, _q("ssc", "Real"), **attrs)
        if inst.start_values:
            pbs = etree.SubElement(comp, _q("ssd", "ParameterBindings"))
            etree.SubElement(pbs, _q("ssd", "ParameterBinding"), type="application/x-ssp-parameter-set",
                             source=f"resources/{inst.name}.ssv")
        if inst.name in roles:
            _annotation(comp, "Role", name=roles[inst.name])
    conns = etree.SubElement(system, _q("ssd", "Connections"))
    for c in connections:
        si, sv = c.split("src")
        di, dv = c.split("dst")
        el = etree.SubElement(conns, _q("ssd", "Connection"), startElement=si, startConnector=sv,
                              endElement=di, endConnector=dv)
        if getattr(c, "delayed", False):
            _annotation(el, "Connection", delayed="true")
    if run_name:
        _annotation(system, "Run", name=run_name)
    root.append(_units_element("ssd", used))
    de = etree.SubElement(root, _q("ssd", "DefaultExperiment"), startTime=_fmt(scen.start),
                          stopTime=_fmt(scen.stop))
    anns = etree.SubElement(de, _q("ssd", "Annotations"))
    ann = etree.SubElement(anns, _q("ssc", "Annotation"), type="com.opensimulationplatform")
    alg = etree.SubElement(ann, _q("osp", "Algorithm"))
    etree.SubElement(alg, _q("osp", "FixedStepAlgorithm"), baseStepSize=_fmt(scen.step))
    return root


def export_ssp(scen: Scenario, out: Path, run: str | None = None, fmu_dir: Path | None = None) -> Path:
    """Write the SSP archive of one run of the scenario (default: the first run)."""
    out = Path(out)
    runs = {r.name: r for r in scen.runs}
    if run is not None and run not in runs:
        raise SspError(f"scenario {scen.name} has no run '{run}'; runs: {', '.join(runs)}")
    spec = runs[run] if run else scen.runs[0]
    fmu_dir = ensure_fmus(fmu_dir)
    rs = run_system(scen, spec, fmu_dir)
    instances, connections = rs.instances, rs.connections
    names = [Path(i.fmu).name for i in instances]
    dup = {n for n in names if names.count(n) > 1 and len({str(i.fmu) for i in instances if Path(i.fmu).name == n}) > 1}
    if dup:
        raise SspError(f"export-ssp: two different FMU files named {', '.join(sorted(dup))} (archive paths collide)")
    mds = {i.name: _variables(i.fmu)[0] for i in instances}
    ssd = ssd_tree(scen, instances, connections, mds, roles=rs.roles, run_name=spec.name)
    if out.is_dir():
        raise IsADirectoryError(21, "is a directory; give a file name ending in .ssp", str(out))
    from .results import atomic_write

    def write(fh):
        _write_archive(fh, scen, ssd, instances, mds)
    atomic_write(out, write, mode="wb")   # a temporary file beside out, removed on any failure
    return out


def _write_archive(fh, scen, ssd, instances, mds):
    with zipfile.ZipFile(fh, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("SystemStructure.ssd", etree.tostring(ssd, pretty_print=True, xml_declaration=True,
                                                        encoding="UTF-8"))
        written = set()
        for inst in instances:
            if Path(inst.fmu).name not in written:
                z.write(inst.fmu, f"resources/{Path(inst.fmu).name}")
                written.add(Path(inst.fmu).name)
            if inst.start_values:
                ssv = ssv_tree(scen.name, inst.start_values, mds[inst.name])
                z.writestr(f"resources/{inst.name}.ssv",
                           etree.tostring(ssv, pretty_print=True, xml_declaration=True, encoding="UTF-8"))


# ------------------------------------------------------------------------------------------------
# import

_FMU_TYPES = ("application/x-fmu-sharedlibrary",)
_REFUSED_IN_CONNECTION = ("LinearTransformation", "BooleanMappingTransformation", "IntegerMappingTransformation",
                          "EnumerationMappingTransformation")


def _local(el) -> str:
    return etree.QName(el).localname


def _children(el, tag: str, ns: str = "ssd"):
    return el.findall(_q(ns, tag))


def _sc_annotations(el):
    """Our annotations (type org.subcontact) of an element: {tag: attributes}."""
    out = {}
    for anns in _children(el, "Annotations"):
        for ann in anns.findall(_q("ssc", "Annotation")):
            if ann.get("type") == ANNOTATION:
                for child in ann:
                    if isinstance(child.tag, str):        # not a comment or processing instruction
                        out[_local(child)] = dict(child.attrib)
    return out


def _ssv_values(root, where: str, fail) -> dict:
    """{name: value} of an ssv:ParameterSet element (or inline ssd:ParameterValues' ParameterSet)."""
    if _local(root) != "ParameterSet":
        raise fail(f"{where}: expected an ssv:ParameterSet, got {_local(root)}")
    units = {}
    for u in root.iter(_q("ssc", "Unit")):
        units[u.get("name")] = u
    out = {}
    for par in root.iter(_q("ssv", "Parameter")):
        name = par.get("name")
        kids = [k for k in par if isinstance(k.tag, str) and _local(k) != "Annotations"]
        if len(kids) != 1:
            raise fail(f"{where}: parameter '{name}': expected one value element")
        k = kids[0]
        kind, text = _local(k), k.get("value")
        try:
            if kind == "Real":
                out[name] = (float(text), k.get("unit"))
            elif kind == "Integer" or kind == "Enumeration":
                if kind == "Enumeration":
                    raise fail(f"{where}: parameter '{name}': Enumeration parameter values (by name) are not supported")
                out[name] = (int(text), None)
            elif kind == "Boolean":
                if text not in ("true", "false", "1", "0"):
                    raise ValueError(text)
                out[name] = (text in ("true", "1"), None)
            elif kind == "String":
                out[name] = (text, None)
            else:
                raise fail(f"{where}: parameter '{name}': {kind} values are not supported")
        except (TypeError, ValueError):
            raise fail(f"{where}: parameter '{name}': {kind} value {text!r} does not parse") from None
    return out


def read_ssp(ssp: str | Path, workdir: str | Path, validate: bool = True) -> dict:
    """Parse an SSP 1.0 archive into scenario data: {"name", "run", "system" (a [system] table, FMUs
    extracted under ``workdir``), "experiment" (start, stop, step when given)}. Raises SspError."""
    from .core.textfile import InputFileError, clip, open_zip
    ssp = Path(ssp)
    workdir = Path(workdir)

    def fail(msg):
        return SspError(f"{clip(ssp, 300)}: {msg}")

    try:
        z = open_zip(ssp, SSP_LIMIT)
    except InputFileError as exc:
        raise fail(f"{exc}{' (an SSP archive is a zip file)' if 'zip' in str(exc) else ''}") from None
    with z:
        names = set(z.namelist())
        for n in sorted(names):
            if n.startswith(("/", "\\")) or ".." in n.replace("\\", "/").split("/") or "\x00" in n or (
                    len(n) > 1 and n[1] == ":"):
                raise fail(f"member {clip(n, 200)!r}: an absolute path or one with '..' (members must be relative "
                           f"paths inside the archive)")
        if "SystemStructure.ssd" not in names:
            raise fail("no SystemStructure.ssd at the archive's root")
        root = _xml(z, "SystemStructure.ssd", fail)
        if validate:
            _validate_xsd(root, "SystemStructureDescription.xsd", "SystemStructure.ssd", fail)
        if root.tag != _q("ssd", "SystemStructureDescription") or root.get("version") != "1.0":
            raise fail(f"SystemStructure.ssd: expected an SSP 1.0 SystemStructureDescription, got "
                       f"{_local(root)} version {root.get('version')!r}")
        system = root.find(_q("ssd", "System"))
        if system is None:
            raise fail("SystemStructure.ssd: no System")
        for tag in ("SignalDictionaries", "ParameterBindings"):
            if system.find(_q("ssd", tag)) is not None:
                raise fail(f"System '{system.get('name')}': {tag} (at system level) are not supported")
        comps, extracted = [], {}
        elements = system.find(_q("ssd", "Elements"))
        for el in (list(elements) if elements is not None else []):
            if not isinstance(el.tag, str):
                continue
            kind = _local(el)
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
            if src not in names:
                raise fail(f"Component '{name}': source {src!r} is not in the archive")
            target = extracted.get(src)
            if target is None:
                # one directory per source (sources "a.fmu" and "a.fmu/b.fmu" may both exist): never a
                # path built from the archive's names
                target = workdir / "fmus" / str(len(extracted)) / (Path(src).name or "component.fmu")
                target.parent.mkdir(parents=True)
                try:
                    extract_member(z, src, target, FMU_SIZE_LIMIT)
                    check_fmu(target, binaries=False)
                except InputFileError as exc:          # it names the member
                    raise fail(f"Component '{name}': {exc}") from None
                except FMUError as exc:
                    reason = str(exc).removeprefix(f"{target}: ")
                    raise fail(f"Component '{name}': source {src!r}: {reason}") from None
                extracted[src] = target
            params = {}
            for pbs in _children(el, "ParameterBindings"):
                for pb in _children(pbs, "ParameterBinding"):
                    where = f"Component '{name}': ParameterBinding"
                    if pb.find(_q("ssd", "ParameterMapping")) is not None:
                        raise fail(f"{where}: ParameterMapping is not supported")
                    if pb.get("prefix"):
                        raise fail(f"{where}: prefix {pb.get('prefix')!r} is not supported")
                    ptype = pb.get("type", "application/x-ssp-parameter-set")
                    if ptype != "application/x-ssp-parameter-set":
                        raise fail(f"{where}: type {ptype!r} is not supported")
                    inline = pb.find(_q("ssd", "ParameterValues"))
                    if pb.get("source"):
                        psrc = pb.get("source")
                        if psrc not in names:
                            raise fail(f"{where}: source {psrc!r} is not in the archive")
                        ps = _xml(z, psrc, fail)
                        if validate:
                            _validate_xsd(ps, "SystemStructureParameterValues.xsd", psrc, fail)
                        params.update(_ssv_values(ps, psrc, fail))
                    elif inline is not None:
                        sets = [k for k in inline if isinstance(k.tag, str)]
                        for ps in sets:
                            params.update(_ssv_values(ps, f"{where} (inline)", fail))
                    else:
                        raise fail(f"{where}: neither a source nor inline ParameterValues")
            role = _sc_annotations(el).get("Role", {}).get("name")
            comps.append({"name": name, "fmu": str(target.resolve()), "parameters": params, "role": role})
        if not comps:
            raise fail("the System has no components")
        conns = []
        cons_el = system.find(_q("ssd", "Connections"))
        for c in (cons_el.findall(_q("ssd", "Connection")) if cons_el is not None else []):
            desc = (f"Connection {c.get('startElement')}.{c.get('startConnector')} -> "
                    f"{c.get('endElement')}.{c.get('endConnector')}")
            for k in c:
                if isinstance(k.tag, str) and _local(k) in _REFUSED_IN_CONNECTION:
                    raise fail(f"{desc}: {_local(k)} is not supported (no conversion is done)")
            if not c.get("startElement") or not c.get("endElement"):
                raise fail(f"{desc}: connections to the System's own connectors are not supported")
            if c.get("suppressUnitConversion") == "true":
                pass          # we never convert: units must match (checked at load)
            delayed = _sc_annotations(c).get("Connection", {}).get("delayed") == "true"
            conns.append({"from": f"{c.get('startElement')}.{c.get('startConnector')}",
                          "to": f"{c.get('endElement')}.{c.get('endConnector')}", "delayed": delayed})
        exp = {}
        de = root.find(_q("ssd", "DefaultExperiment"))
        if de is not None:
            for key, attr in (("start", "startTime"), ("stop", "stopTime")):
                if de.get(attr) is not None:
                    exp[key] = _number(de.get(attr), f"DefaultExperiment {attr}", fail)
            for fs in de.iter(_q("osp", "FixedStepAlgorithm")):
                if fs.get("baseStepSize") is None:
                    raise fail("DefaultExperiment: osp:FixedStepAlgorithm has no baseStepSize (the step in seconds)")
                exp["step"] = _number(fs.get("baseStepSize"), "DefaultExperiment: osp:FixedStepAlgorithm baseStepSize",
                                      fail)
        run = _sc_annotations(system).get("Run", {}).get("name") or system.get("name") or ssp.stem
    return {"name": root.get("name") or ssp.stem, "run": run, "components": comps, "connections": conns,
            "experiment": exp}


#: an SSP archive holds FMUs (a few MB each): its size is only bounded, never read whole
SSP_LIMIT = 16 << 30
#: SystemStructure.ssd and .ssv files
XML_LIMIT = 16 << 20


def _xml(z, member: str, fail):
    """The root element of an XML member of the archive (bounded; no entities, no network)."""
    from .core.textfile import InputFileError, read_member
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
    from .core.textfile import clip
    try:
        x = float(text)
    except ValueError:
        raise fail(f"{where} = {clip(repr(text), 60)}: not a number") from None
    if x != x or x in (float("inf"), float("-inf")):
        raise fail(f"{where} = {clip(repr(text), 60)}: not a finite number")
    return x


def _validate_xsd(tree, schema: str, where: str, fail):
    """Validate against the SSP 1.0 schema when the schemas are installed (pyssp-standard)."""
    try:
        import pyssp_standard
    except ImportError:
        return
    xsd = Path(pyssp_standard.__file__).parent / "resources" / schema
    if not xsd.is_file():
        return
    schema_doc = etree.XMLSchema(etree.parse(str(xsd)))
    if not schema_doc.validate(tree):
        e = schema_doc.error_log[0]
        raise fail(f"{where}: not valid SSP 1.0 ({schema}), line {e.line}: {e.message}")


def _assign_roles(components) -> dict:
    """Give the components without a role annotation their role: ours by identity, then a user's by the
    role contracts (only a role no other component has). Returns {component: how its role was found or
    why it has none}."""
    from .contracts import builtin_model, role_by_identity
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
                           f"{', '.join(c['from'] + '->' + c['to'] for c in conns[:8])}{' ...' if len(conns) > 8 else ''})")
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
    import tomllib

    from .fmu_glue.specs import Q_NAMES
    from .scenario import apply_overrides, default_system, load_scenario, scenario_from_data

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
            if None not in q0:
                data["initial"] = {"position": q0[:3], "attitude": q0[3:]}
    old_runs = {r["name"]: r for r in data.get("runs", []) if isinstance(r, dict) and "name" in r}
    run = {"name": got["run"]}
    prev = old_runs.get(got["run"])
    if prev is not None:
        run.update({k: prev[k] for k in ("label", "style") if k in prev})
    data["runs"] = [run]
    comps = []
    for c in got["components"]:
        params = {}
        for k, (v, unit) in c["parameters"].items():
            params[k] = v
            if unit is not None:
                from .cosim.system import InvalidSystem, model_info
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
        comps.append(comp)
    data["system"] = {"components": comps, "connections": got["connections"]}
    if overrides:
        data = apply_overrides(data, overrides)
    _ = tomllib
    scen = scenario_from_data(data, path, tuple(overrides))
    from .cosim.system import InvalidSystem
    from .runner import prepare_run
    try:
        prepare_run(scen, scen.runs[0], Path(workdir))
    except InvalidSystem as exc:
        loops = [p for p in exc.problems if p.startswith("algebraic loop")]
        if loops:
            raise SspError(_loop_message(ssp, loops[0], how, system)) from None
    return scen
