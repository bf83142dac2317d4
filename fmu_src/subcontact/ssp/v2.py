"""What SSP 2.0 adds to our export and import: FMI 3.0 connector types (``ssc:Float64``, ``ssc:Int32``,
``ssc:UInt64``, ``ssc:Clock``, ...), array connectors with their dimensions (``ssc:Dimension size`` or
``sizeConnector`` naming the structural parameter), the association of clocked connectors with their
clock (``ssd:Clock``), clock connections, array parameter values (SSV 2.0: the values in row-major order,
with ``ssc:Dimension``), and the element of an array a connection is restricted to (``startIndices``,
``endIndices``).

Clocks: every input clock of an FMI 3.0 component is a connector of type ``ssc:Clock`` (its
intervalVariability, and intervalDecimal / shiftDecimal when the FMU declares them). A clock whose interval
the system sets (the component's ``step``: our controllers' ``expected_step``, which the FMU reports with
``fmi3GetIntervalDecimal``) is connected to a clock connector of the System named ``<component>.<clock>``
that carries the interval as ``intervalDecimal``: a non-triggered clock counts as an output for the allowed
connections (SSP 2.0, "Allowed Connections"), so the connection runs from the component's clock to the
System's output clock, whose intervalVariability is the component's. On import that connection gives the
component its step; a component's parameter ``expected_step`` that disagrees is refused.

Indices are counted from 1 (FMI 3.0's structured names, ``q[1]`` ... ``q[6]``); our arrays are
one-dimensional, so an index list holds one index: the element.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from lxml import etree

from ..core.textfile import clip
from .common import NS, SspError, children, local, q, sc_annotations

__all__ = ["SSP2_TYPES", "connector2", "clock_connectors", "connection_end", "ssv_parameter2", "parse_end",
           "check_connectors", "clock_steps", "component_step", "array_value", "FLOAT_KINDS", "INT_KINDS"]

#: FMI variable type -> SSP 2.0 connector / parameter type element (ssc: and ssv: share the names)
SSP2_TYPES = {"Real": "Real", "Integer": "Integer", "Boolean": "Boolean", "String": "String",
              "Float64": "Float64", "Float32": "Float32", "Int8": "Int8", "UInt8": "UInt8", "Int16": "Int16",
              "UInt16": "UInt16", "Int32": "Int32", "UInt32": "UInt32", "Int64": "Int64", "UInt64": "UInt64",
              "Binary": "Binary", "Clock": "Clock"}
FLOAT_KINDS = ("Real", "Float64", "Float32")
INT_KINDS = ("Integer", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64")
#: FMI causality -> connector kind (time, the independent variable, and locals get no connector)
KINDS = ("input", "output", "parameter", "calculatedParameter", "structuralParameter")


def _fmt(x: float) -> str:
    return repr(float(x))


def connector2(cons, v, info, used: set) -> None:
    """The Connector of one FMU variable: its type (with unit or clock attributes), its dimensions, its
    clocks. ``used`` collects the units named."""
    c = etree.SubElement(cons, q("ssd", "Connector"), name=v.name, kind=v.causality)
    tname = SSP2_TYPES.get(v.type)
    if tname == "Clock":
        ck = info.clocks.get(v.name)
        attrs = {"intervalVariability": ck.variability} if ck is not None and ck.variability else {}
        if ck is not None and ck.interval is not None:
            attrs["intervalDecimal"] = _fmt(ck.interval)
        if ck is not None and ck.shift:
            attrs["shiftDecimal"] = _fmt(ck.shift)
        etree.SubElement(c, q("ssc", "Clock"), **attrs)
    elif tname in FLOAT_KINDS:
        unit = info.unit_of(v.name)
        if unit:
            used.add(unit)
        etree.SubElement(c, q("ssc", tname), **({"unit": unit} if unit else {}))
    elif tname is not None:
        etree.SubElement(c, q("ssc", tname))
    by_vr = {x.valueReference: x.name for x in info.md.modelVariables}
    for d in getattr(v, "dimensions", None) or ():
        if d.start is not None:
            etree.SubElement(c, q("ssc", "Dimension"), size=str(int(d.start)))
        else:
            etree.SubElement(c, q("ssc", "Dimension"), sizeConnector=by_vr[d.valueReference])
    for ck in getattr(v, "clocks", None) or ():
        etree.SubElement(c, q("ssd", "Clock"), name=ck.name)


def clock_connectors(system, conns, clocked: list[tuple[str, Any, float]]) -> None:
    """For each (component, ClockInfo, interval) whose interval the system sets: the System's output clock
    connector ``component.clock`` with the interval, and the connection from the component's clock."""
    if not clocked:
        return
    cons = etree.Element(q("ssd", "Connectors"))
    system.insert(0, cons)                    # TElement: Connectors come first
    for comp, ck, interval in clocked:
        c = etree.SubElement(cons, q("ssd", "Connector"), name=f"{comp}.{ck.name}", kind="output")
        attrs = {"intervalVariability": ck.variability, "intervalDecimal": _fmt(interval)}
        etree.SubElement(c, q("ssc", "Clock"), **attrs)
        etree.SubElement(conns, q("ssd", "Connection"), startElement=comp, startConnector=ck.name,
                         endConnector=f"{comp}.{ck.name}")


def connection_end(ref: str) -> tuple[str, dict]:
    """("q", {"...Indices": "2"}) of a master reference "q[2]" (an array element), ("q", {}) of "q"."""
    from ..cosim.system import split_ref
    base, idx = split_ref(ref)
    return base, ({} if idx is None else {"indices": str(idx)})


def array_value(md_var, size: int, given: dict[int, Any]) -> list:
    """All ``size`` values of an array parameter: its start values from the modelDescription, the given
    elements ({index from 1: value}) over them."""
    start = str(md_var.start or "").split()
    vals: list = [float(x) if md_var.type in FLOAT_KINDS else int(x) for x in start]
    if len(vals) != size:
        vals = [vals[0] if len(vals) == 1 else 0] * size
    for i, x in given.items():
        vals[i - 1] = x
    return vals


def ssv_parameter2(params, name: str, var, value, size: int | None, used: set) -> None:
    """One SSV 2.0 Parameter: the FMU variable's type, the value (an array's in row-major order, with its
    Dimension), the unit for floating-point values."""
    p = etree.SubElement(params, q("ssv", "Parameter"), name=name)
    tname = SSP2_TYPES.get(var.type, "Real")
    vals = value if isinstance(value, list) else [value]
    if tname in FLOAT_KINDS:
        attrs = {"value": " ".join(_fmt(x) for x in vals)}
        if var.unit:
            attrs["unit"] = var.unit
            used.add(var.unit)
    elif tname == "Boolean":
        attrs = {"value": " ".join("true" if x else "false" for x in vals)}
    elif tname == "String":
        attrs = {"value": str(value)}
    else:
        attrs = {"value": " ".join(str(int(x)) for x in vals)}
    etree.SubElement(p, q("ssv", tname), **attrs)
    if size is not None:
        etree.SubElement(p, q("ssc", "Dimension"), size=str(size))


def parse_end(c, which: str, fail: Callable[[str], SspError], desc: str) -> str:
    """The master reference of one end of a Connection: "connector" or "connector[i]" (startIndices /
    endIndices: one index, counted from 1)."""
    conn = c.get(f"{which}Connector")
    text = c.get(f"{which}Indices")
    if text is None:
        return conn
    parts = text.split()
    if len(parts) != 1 or not parts[0].isdigit() or int(parts[0]) < 1:
        raise fail(f"{desc}: {which}Indices {clip(repr(text), 60)}: give one index counted from 1 (an element "
                   f"of a one-dimensional array connector; more dimensions are not supported)")
    return f"{conn}[{int(parts[0])}]"


def check_connectors(el, info, name: str, fail: Callable[[str], SspError]) -> None:
    """A component's SSP 2.0 connectors against its FMU: each names a variable, its kind is the variable's
    causality, its type element (when given) the variable's type, its Dimensions the variable's array
    dimensions, its Clock elements the variable's clocks."""
    for cons in children(el, "Connectors"):
        for c in children(cons, "Connector"):
            cname = c.get("name")
            where = f"Component '{name}': Connector '{clip(str(cname), 80)}'"
            v = info.variables.get(cname)
            if v is None:
                raise fail(f"{where}: {info.md.modelName} has no variable of that name")
            if c.get("kind") != v.causality:
                raise fail(f"{where}: kind {c.get('kind')!r}, the FMU's causality is {v.causality!r}")
            types = [k for k in c if isinstance(k.tag, str) and etree.QName(k).namespace == NS["ssc"]
                     and local(k) in SSP2_TYPES]
            want = SSP2_TYPES.get(v.type)
            if types and local(types[0]) != want and not (local(types[0]) in FLOAT_KINDS and want in FLOAT_KINDS
                                                           and info.fmi == 2):
                raise fail(f"{where}: type {local(types[0])}, the FMU's variable is {v.type}")
            _check_dimensions(c, v, info, where, fail)
            clocks = {x.get("name") for x in children(c, "Clock")}
            have = {ck.name for ck in (getattr(v, "clocks", None) or ())}
            if clocks != have:
                raise fail(f"{where}: Clock {', '.join(sorted(map(str, clocks))) or 'none'}, the FMU's variable "
                           f"is clocked by {', '.join(sorted(have)) or 'no clock'}")


def _check_dimensions(c, v, info, where: str, fail) -> None:
    dims = children(c, "Dimension", "ssc")
    fmu_dims = list(getattr(v, "dimensions", None) or ())
    if len(dims) != len(fmu_dims):
        raise fail(f"{where}: {len(dims)} Dimension element{'s' if len(dims) != 1 else ''}, the FMU's variable "
                   f"has {len(fmu_dims)} dimension{'s' if len(fmu_dims) != 1 else ''}")
    for d, fd in zip(dims, fmu_dims):
        size, ref = d.get("size"), d.get("sizeConnector")
        if size is not None and ref is not None:
            raise fail(f"{where}: Dimension has both size and sizeConnector")
        shape = getattr(v, "shape", None) or ()
        n = int(shape[fmu_dims.index(fd)]) if shape else None
        if size is not None and (not size.isdigit() or int(size) != n):
            raise fail(f"{where}: Dimension size {clip(repr(size), 40)}, the FMU's {v.name} has {n} elements")
        if ref is not None and (fd.variable is None or fd.variable.name != ref):
            have = fd.variable.name if fd.variable is not None else f"size {fd.start}"
            raise fail(f"{where}: Dimension sizeConnector {clip(repr(ref), 60)}, the FMU's {v.name} is sized by "
                       f"{have}")


def clock_steps(system, comps: dict, fail: Callable[[str], SspError]) -> set:
    """The components' steps from the System's clock connectors (``intervalDecimal``) and the connections
    from a component's clock to them; returns the (element, connector) ends those connections use."""
    sys_clocks = {}
    for cons in children(system, "Connectors"):
        for c in children(cons, "Connector"):
            where = f"System '{system.get('name')}': Connector '{clip(str(c.get('name')), 80)}'"
            ck = c.find(q("ssc", "Clock"))
            if ck is None:
                raise fail(f"{where}: connectors of the System are supported only for clocks (ssc:Clock)")
            sys_clocks[c.get("name")] = (ck, where)
    used = set()
    conns = system.find(q("ssd", "Connections"))
    for c in (conns.findall(q("ssd", "Connection")) if conns is not None else []):
        ends = [(c.get("startElement"), c.get("startConnector")), (c.get("endElement"), c.get("endConnector"))]
        sys_end = [conn for el, conn in ends if not el]
        comp_end = [(el, conn) for el, conn in ends if el]
        if len(sys_end) != 1 or len(comp_end) != 1 or sys_end[0] not in sys_clocks:
            continue
        ck, where = sys_clocks[sys_end[0]]
        el, conn = comp_end[0]
        if el not in comps:
            raise fail(f"{where}: connected to {clip(el, 80)}.{clip(str(conn), 80)}: no such component")
        text = ck.get("intervalDecimal")
        if text is None:
            raise fail(f"{where}: ssc:Clock has no intervalDecimal (the interval of {el}.{conn})")
        try:
            interval = float(text)
        except ValueError:
            raise fail(f"{where}: ssc:Clock intervalDecimal {clip(repr(text), 60)}: not a number") from None
        if not interval > 0.0 or interval == float("inf"):
            raise fail(f"{where}: ssc:Clock intervalDecimal {clip(repr(text), 60)}: must be a finite number > 0")
        comp = comps[el]
        given = comp["parameters"].get("expected_step")
        if given is not None and given[0] != interval:
            raise fail(f"{where}: intervalDecimal {text} s, but Component '{el}' has the parameter expected_step = "
                       f"{given[0]!r} s (its clock's interval)")
        comp["step"] = interval
        used.add((el, conn))
        used.add(("", sys_end[0]))
    return used


def component_step(el, name: str, fail) -> float | None:
    """The step of an unclocked component (our annotation ``Step``), None when it has none."""
    text = sc_annotations(el).get("Step", {}).get("seconds")
    if text is None:
        return None
    try:
        x = float(text)
    except ValueError:
        x = float("nan")
    if not x > 0.0 or x == float("inf"):
        raise fail(f"Component '{name}': annotation Step seconds {clip(repr(text), 60)}: must be a finite number > 0")
    return x
