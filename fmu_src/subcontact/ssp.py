"""SSP 1.0 export of a scenario's closed loop (``subcontact export-ssp SCENARIO OUT.ssp``).

The archive holds ``SystemStructure.ssd`` (components reference -> controller -> plant with their
connectors and units, the connections, DefaultExperiment with the OSP fixed-step annotation that
libcosim reads), the FMUs under ``resources/``, and the scenario's parameter values as one SSV parameter
set per component (``resources/<component>.ssv``), bound to its component with a ParameterBinding.
Written with lxml; validated in the tests against the SSP 1.0 schemas shipped by ``pyssp-standard``.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

from lxml import etree

from .fmu_glue.specs import UNITS_SI
from .runner import closed_loop, ensure_fmus
from .scenario import Scenario

__all__ = ["export_ssp", "NS", "ssd_tree", "ssv_tree"]

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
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
        else:
            attrs = {"value": _fmt(val)}
            if var.unit:
                attrs["unit"] = var.unit
                used.add(var.unit)
            etree.SubElement(p, _q("ssv", "Real"), **attrs)
    if used:
        root.append(_units_element("ssv", used))
    return root


def ssd_tree(scen: Scenario, instances, connections, mds) -> etree._Element:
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
    conns = etree.SubElement(system, _q("ssd", "Connections"))
    for c in connections:
        si, sv = c.split("src")
        di, dv = c.split("dst")
        etree.SubElement(conns, _q("ssd", "Connection"), startElement=si, startConnector=sv,
                         endElement=di, endConnector=dv)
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
        raise ValueError(f"scenario {scen.name} has no run '{run}'; runs: {', '.join(runs)}")
    spec = runs[run] if run else scen.runs[0]
    fmu_dir = ensure_fmus(fmu_dir)
    instances, connections, _ = closed_loop(scen, spec, fmu_dir)
    mds = {i.name: _variables(i.fmu)[0] for i in instances}
    ssd = ssd_tree(scen, instances, connections, mds)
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
        for inst in instances:
            z.write(inst.fmu, f"resources/{Path(inst.fmu).name}")
            if inst.start_values:
                ssv = ssv_tree(scen.name, inst.start_values, mds[inst.name])
                z.writestr(f"resources/{inst.name}.ssv",
                           etree.tostring(ssv, pretty_print=True, xml_declaration=True, encoding="UTF-8"))
