"""SSP 1.0 export of one run of a scenario (``subcontact export-ssp SCENARIO OUT.ssp``): the system
structure (components with their connectors and units, connections, DefaultExperiment with the OSP
fixed-step annotation), the FMUs and one SSV parameter set per component, written with lxml."""

from __future__ import annotations

import zipfile
from pathlib import Path

from lxml import etree

from ..fmu_glue.specs import UNITS_SI
from ..runner import ensure_fmus, run_system
from ..scenario import Scenario
from .common import ANNOTATION, NS, SspError, q

__all__ = ["export_ssp", "ssd_tree", "ssv_tree"]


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
    units = etree.Element(q(tag_prefix, "Units"))
    for name in sorted(used):
        u = etree.SubElement(units, q("ssc", "Unit"), name=name)
        etree.SubElement(u, q("ssc", "BaseUnit"), **{k: str(e) for k, e in UNITS_SI[name].items()})
    return units


def ssv_tree(name: str, values: dict, md) -> etree._Element:
    """One SSV 1.0 parameter set: Real/Integer values (with units) of an FMU's parameters."""
    root = etree.Element(q("ssv", "ParameterSet"), nsmap={k: NS[k] for k in ("ssv", "ssc")},
                         version="1.0", name=name)
    params = etree.SubElement(root, q("ssv", "Parameters"))
    by_name = {v.name: v for v in md.modelVariables}
    used = set()
    for key, val in values.items():
        var = by_name[key]
        p = etree.SubElement(params, q("ssv", "Parameter"), name=key)
        if var.type == "Integer":
            etree.SubElement(p, q("ssv", "Integer"), value=str(int(val)))
        elif var.type == "Boolean":
            etree.SubElement(p, q("ssv", "Boolean"), value="true" if val else "false")
        elif var.type == "String":
            etree.SubElement(p, q("ssv", "String"), value=str(val))
        else:
            attrs = {"value": _fmt(val)}
            if var.unit:
                attrs["unit"] = var.unit
                used.add(var.unit)
            etree.SubElement(p, q("ssv", "Real"), **attrs)
    if used:
        root.append(_units_element("ssv", used))
    return root


def _annotation(parent, tag: str, **attrs):
    anns = etree.SubElement(parent, q("ssd", "Annotations"))
    ann = etree.SubElement(anns, q("ssc", "Annotation"), type=ANNOTATION)
    etree.SubElement(ann, q("sc", tag), **attrs)


def ssd_tree(scen: Scenario, instances, connections, mds, roles=None, run_name=None) -> etree._Element:
    roles = {v: k for k, v in (roles or {}).items()}      # instance name -> role
    root = etree.Element(q("ssd", "SystemStructureDescription"), nsmap=NS, version="1.0", name=scen.name)
    system = etree.SubElement(root, q("ssd", "System"), name=scen.name, description=scen.description)
    elements = etree.SubElement(system, q("ssd", "Elements"))
    used = set()
    for inst in instances:
        md = mds[inst.name]
        comp = etree.SubElement(elements, q("ssd", "Component"), name=inst.name,
                                type="application/x-fmu-sharedlibrary", source=f"resources/{Path(inst.fmu).name}")
        cons = etree.SubElement(comp, q("ssd", "Connectors"))
        for v in md.modelVariables:
            if v.causality not in ("input", "output", "parameter"):
                continue
            c = etree.SubElement(cons, q("ssd", "Connector"), name=v.name, kind=v.causality)
            if v.type == "Integer":
                etree.SubElement(c, q("ssc", "Integer"))
            else:
                attrs = {"unit": v.unit} if v.unit else {}
                if v.unit:
                    used.add(v.unit)
                etree.SubElement(c, q("ssc", "Real"), **attrs)
        if inst.start_values:
            pbs = etree.SubElement(comp, q("ssd", "ParameterBindings"))
            etree.SubElement(pbs, q("ssd", "ParameterBinding"), type="application/x-ssp-parameter-set",
                             source=f"resources/{inst.name}.ssv")
        if inst.name in roles:
            _annotation(comp, "Role", name=roles[inst.name])
    conns = etree.SubElement(system, q("ssd", "Connections"))
    for c in connections:
        si, sv = c.split("src")
        di, dv = c.split("dst")
        el = etree.SubElement(conns, q("ssd", "Connection"), startElement=si, startConnector=sv,
                              endElement=di, endConnector=dv)
        if getattr(c, "delayed", False):
            _annotation(el, "Connection", delayed="true")
    if run_name:
        _annotation(system, "Run", name=run_name)
    root.append(_units_element("ssd", used))
    de = etree.SubElement(root, q("ssd", "DefaultExperiment"), startTime=_fmt(scen.start),
                          stopTime=_fmt(scen.stop))
    anns = etree.SubElement(de, q("ssd", "Annotations"))
    ann = etree.SubElement(anns, q("ssc", "Annotation"), type="com.opensimulationplatform")
    alg = etree.SubElement(ann, q("osp", "Algorithm"))
    etree.SubElement(alg, q("osp", "FixedStepAlgorithm"), baseStepSize=_fmt(scen.step))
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
    from ..results import atomic_write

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
