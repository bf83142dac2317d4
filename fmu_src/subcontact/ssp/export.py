"""SSP export of one run of a scenario (``subcontact export-ssp SCENARIO OUT.ssp [--ssp 1|2]``): the system
structure (components with their connectors and units, connections, DefaultExperiment with the OSP
fixed-step annotation), the FMUs and one SSV parameter set per component, written with lxml.

SSP 1.0 (the default) describes FMI 2.0 components; SSP 2.0 (``version="2.0"``) also FMI 3.0 ones, beside
FMI 2.0 components: their arrays, clocks and types (:mod:`.v2`). A component's own communication step (a
multi-rate system) is our annotation ``Step`` (SSP has no element for it); a clocked component's interval
is its clock connection (SSP 2.0)."""

from __future__ import annotations

import zipfile
from pathlib import Path

from lxml import etree

from ..fmu_glue.specs import UNITS_SI
from ..runner import ensure_fmus, run_system
from ..scenario import Scenario, step_multiple
from . import v2
from .common import ANNOTATION, NS, SspError, q

__all__ = ["export_ssp", "ssd_tree", "ssv_tree", "SSP_VERSIONS"]

#: the SSP versions we write
SSP_VERSIONS = ("1.0", "2.0")


def _fmt(x: float) -> str:
    return repr(float(x))


def _units_element(tag_prefix: str, used: set[str]):
    units = etree.Element(q(tag_prefix, "Units"))
    for name in sorted(used):
        u = etree.SubElement(units, q("ssc", "Unit"), name=name)
        etree.SubElement(u, q("ssc", "BaseUnit"), **{k: str(e) for k, e in UNITS_SI[name].items()})
    return units


def ssv_tree(name: str, values: dict, md, version: str = "1.0", info=None) -> etree._Element:
    """One SSV parameter set: Real/Integer values (with units) of an FMU's parameters. SSV 2.0 (``info``
    the FMU's ModelInfo): the FMU's own types, and an FMI 3.0 array whole (elements "q0[2]" not given
    keep the FMU's start values)."""
    root = etree.Element(q("ssv", "ParameterSet"), nsmap={k: NS[k] for k in ("ssv", "ssc")},
                         version=version, name=name)
    params = etree.SubElement(root, q("ssv", "Parameters"))
    by_name = {v.name: v for v in md.modelVariables}
    used: set[str] = set()
    if version == "2.0":
        _ssv2_parameters(params, values, info, used)
    else:
        _ssv1_parameters(params, values, by_name, used)
    if used:
        root.append(_units_element("ssv", used))
    return root


def _ssv2_parameters(params, values: dict, info, used: set) -> None:
    from ..cosim.system import split_ref
    arrays: dict[str, dict[int, object]] = {}
    order: list[str] = []
    for key, val in values.items():
        base, idx = split_ref(key)
        if base not in order:
            order.append(base)
        if idx is not None or info.size(base) > 1 or getattr(info.variables[base], "shape", None):
            arrays.setdefault(base, {})
            if idx is not None:
                arrays[base][idx] = val
            else:
                arrays[base].update({i: x for i, x in enumerate(val, 1)})
    for base in order:
        var = info.variables[base]
        if base in arrays:
            n = info.size(base)
            v2.ssv_parameter2(params, base, var, v2.array_value(var, n, arrays[base]), n, used)
        else:
            v2.ssv_parameter2(params, base, var, values[base], None, used)


def _ssv1_parameters(params, values: dict, by_name: dict, used: set) -> None:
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


def _annotation(parent, tag: str, **attrs):
    """Our annotation ``tag`` on an element: an Annotation of our type (it holds one element) in the
    element's one Annotations."""
    anns = parent.find(q("ssd", "Annotations"))
    if anns is None:
        anns = etree.SubElement(parent, q("ssd", "Annotations"))
    ann = etree.SubElement(anns, q("ssc", "Annotation"), type=ANNOTATION)
    etree.SubElement(ann, q("sc", tag), **attrs)


def _connectors1(cons, md, used: set) -> None:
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


def ssd_tree(scen: Scenario, instances, connections, mds, roles=None, run_name=None, version: str = "1.0",
             infos=None, steps=None) -> etree._Element:
    """The SystemStructureDescription of a run's system. SSP 2.0: ``infos`` {instance: ModelInfo} (FMI 3.0
    connectors, clocks), ``steps`` {instance: its step in s} (unclocked: our Step annotation; clocked: the
    interval of its clock connection)."""
    roles = {v: k for k, v in (roles or {}).items()}      # instance name -> role
    steps = steps or {}
    root = etree.Element(q("ssd", "SystemStructureDescription"), nsmap=NS, version=version, name=scen.name)
    system = etree.SubElement(root, q("ssd", "System"), name=scen.name, description=scen.description)
    elements = etree.SubElement(system, q("ssd", "Elements"))
    used: set[str] = set()
    clocked = []
    for inst in instances:
        md = mds[inst.name]
        comp = etree.SubElement(elements, q("ssd", "Component"), name=inst.name,
                                type="application/x-fmu-sharedlibrary", source=f"resources/{Path(inst.fmu).name}")
        cons = etree.SubElement(comp, q("ssd", "Connectors"))
        info = infos[inst.name] if version == "2.0" else None
        if info is not None:
            for v in md.modelVariables:
                if v.causality in v2.KINDS:
                    v2.connector2(cons, v, info, used)
            clocked += [(inst.name, ck, steps[inst.name]) for ck in info.clocks.values()
                        if steps.get(inst.name) is not None and ck.interval is None]
        else:
            _connectors1(cons, md, used)
        if inst.start_values:
            pbs = etree.SubElement(comp, q("ssd", "ParameterBindings"))
            etree.SubElement(pbs, q("ssd", "ParameterBinding"), type="application/x-ssp-parameter-set",
                             source=f"resources/{inst.name}.ssv")
        if inst.name in roles:
            _annotation(comp, "Role", name=roles[inst.name])
        if steps.get(inst.name) is not None and not (info is not None and info.clocks):
            _annotation(comp, "Step", seconds=_fmt(steps[inst.name]))
    conns = etree.SubElement(system, q("ssd", "Connections"))
    for c in connections:
        si, sv = c.split("src")
        di, dv = c.split("dst")
        sv, s_idx = v2.connection_end(sv)
        dv, d_idx = v2.connection_end(dv)
        attrs = {"startElement": si, "startConnector": sv}
        attrs.update({"startIndices": s_idx["indices"]} if s_idx else {})
        attrs.update({"endElement": di, "endConnector": dv})
        attrs.update({"endIndices": d_idx["indices"]} if d_idx else {})
        el = etree.SubElement(conns, q("ssd", "Connection"), **attrs)
        if getattr(c, "delayed", False):
            _annotation(el, "Connection", delayed="true")
    v2.clock_connectors(system, conns, clocked)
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


def export_ssp(scen: Scenario, out: Path, run: str | None = None, fmu_dir: Path | None = None,
               version: str = "1.0") -> Path:
    """Write the SSP archive (``version`` "1.0" or "2.0") of one run of the scenario (default: the first)."""
    from ..cosim.system import InvalidSystem, model_info
    out = Path(out)
    if version not in SSP_VERSIONS:
        raise SspError(f"export-ssp: SSP version must be one of {', '.join(SSP_VERSIONS)}, got {version!r}")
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
    infos = {}
    for inst in instances:
        try:
            infos[inst.name] = model_info(inst.fmu)
        except InvalidSystem as exc:
            raise SspError(f"export-ssp: component '{inst.name}': {_missing(scen, spec, inst, exc, fmu_dir)}") from None
        if infos[inst.name].fmi == 3 and version == "1.0":
            raise SspError(f"export-ssp: component '{inst.name}' is an FMI 3.0 FMU ({Path(inst.fmu).name}): SSP 1.0 "
                           f"has no array, clock or FMI 3.0 type connectors; export SSP 2.0 (--ssp 2)")
    mds = {name: info.md for name, info in infos.items()}
    system = scen.system_of(spec)
    steps = {c.name: c.step for c in system.components
             if c.step is not None and (infos[c.name].clocks or step_multiple(c.step, scen.step) not in (None, 1))}
    ssd = ssd_tree(scen, instances, connections, mds, roles=rs.roles, run_name=spec.name, version=version,
                   infos=infos, steps=steps)
    if out.is_dir():
        raise IsADirectoryError(21, "is a directory; give a file name ending in .ssp", str(out))
    from ..results import atomic_write

    def write(fh):
        _write_archive(fh, scen, ssd, instances, mds, version, infos)
    atomic_write(out, write, mode="wb")   # a temporary file beside out, removed on any failure
    return out


def _missing(scen, spec, inst, exc, fmu_dir) -> str:
    """Why a component's FMU cannot be read; for our FMI 3.0 FMUs not built, how to build them."""
    from ..assembly import fmi3_dir
    comp = next((c for c in scen.system_of(spec).components if c.name == inst.name), None)
    reason = "; ".join(getattr(exc, "problems", None) or [str(exc)])
    if comp is not None and comp.builtin and comp.fmi == 3 and not Path(inst.fmu).is_file():
        reason += (f"; the scenario asks for our FMI 3.0 {comp.fmu} (fmi = 3): build it with subcontact build "
                   f"--fmi 3 --out {fmi3_dir(fmu_dir)}")
    return reason


def _write_archive(fh, scen, ssd, instances, mds, version="1.0", infos=None):
    with zipfile.ZipFile(fh, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("SystemStructure.ssd", etree.tostring(ssd, pretty_print=True, xml_declaration=True,
                                                        encoding="UTF-8"))
        written = set()
        for inst in instances:
            if Path(inst.fmu).name not in written:
                z.write(inst.fmu, f"resources/{Path(inst.fmu).name}")
                written.add(Path(inst.fmu).name)
            if inst.start_values:
                ssv = ssv_tree(scen.name, inst.start_values, mds[inst.name], version,
                               (infos or {}).get(inst.name))
                z.writestr(f"resources/{inst.name}.ssv",
                           etree.tostring(ssv, pretty_print=True, xml_declaration=True, encoding="UTF-8"))
