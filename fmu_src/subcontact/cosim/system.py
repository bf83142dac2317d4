"""Load-time checks and the Gauss-Seidel order of a system of FMI 2.0 and FMI 3.0 co-simulation FMUs.

Everything here reads each FMU's own ``modelDescription.xml`` (with fmpy), so third-party FMUs are
checked and ordered by what they declare, not by our variable tables:

* :func:`check_system` collects every problem of a system (instances, connections, start values,
  recorded variables) and raises one :class:`InvalidSystem` listing them all, each naming the
  component, the variable and what was expected: missing FMU or variable, wrong causality, type
  mismatch, unit mismatch (units reduced to SI base exponents, factor and offset through the FMUs'
  UnitDefinitions), an input with two sources, and unconnected inputs (listed with the start value
  they would keep; allowed only when named in ``allow_unconnected`` or given a start value).
* :func:`gauss_seidel_order` sorts the components from the connection graph and each output's declared
  direct feedthrough (ModelStructure/Outputs ``dependencies``; a missing attribute means "depends on
  every input", FMI 2.0 sec. 2.2.8); an FMI 3.0 clocked output orders its consumers after its source too
  (it changes at the source's tick, at the communication point). A connection marked ``delayed`` is read
  before its source's inputs are set at t_k (the source's output with the input it held over the previous
  step), so it does not constrain the order. A cycle left is an algebraic loop: an error naming it as a
  path of components and variables. Ties are broken by the listed order (a deterministic Kahn sort).

FMI 3.0 FMUs sit in the same systems: a Float64 variable connects with a Real one, an array variable is
referred to whole by its name (``plant.q``: all its elements, in order) or by one element (``plant.q[2]``,
counted from 1), and both ends of a connection must hold the same number of values. Input clocks are not
connected: the master drives them from their intervals (:attr:`ModelInfo.clocks`).
"""

from __future__ import annotations

import hashlib
import math
import os
import stat
import zipfile
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..core.errors import SubcontactError

__all__ = ["InvalidSystem", "ModelInfo", "ClockInfo", "model_info", "check_system", "gauss_seidel_order",
           "reduce_unit", "did_you_mean", "split_ref", "FLOAT_TYPES"]

#: the floating-point types a connection carries (FMI 2.0 Real, FMI 3.0 Float64)
FLOAT_TYPES = ("Real", "Float64")


def split_ref(var: str) -> tuple[str, int | None]:
    """("q", 2) of "q[2]" (an element of an array, counted from 1), ("q", None) of "q"."""
    if var.endswith("]") and "[" in var:
        base, _, idx = var[:-1].rpartition("[")
        if idx.isdigit() and base:
            return base, int(idx)
    return var, None


@dataclass(frozen=True)
class ClockInfo:
    """An input clock of an FMI 3.0 FMU: value reference, intervalVariability, and the modelDescription's
    intervalDecimal and shiftDecimal (None when it gives none: a 'fixed' clock's interval is read from the
    FMU after initialization)."""

    name: str
    vr: int
    variability: str
    interval: float | None
    shift: float | None


class InvalidSystem(SubcontactError, ValueError):
    """A system that cannot run as given; ``problems`` lists every problem found (one line each)."""

    def __init__(self, problems: Sequence[str], where: str = ""):
        self.problems = list(problems)
        head = f"{where}: " if where else ""
        if len(self.problems) == 1:
            msg = head + self.problems[0]
        else:
            msg = head + f"{len(self.problems)} problems: " + "; ".join(
                f"({i}) {p}" for i, p in enumerate(self.problems, 1))
        super().__init__(msg)


@dataclass(frozen=True)
class ModelInfo:
    """What the master needs from one FMU's modelDescription."""

    path: str
    sha256: str
    md: Any                                   # fmpy ModelDescription
    variables: Mapping[str, Any]              # name -> fmpy ModelVariable
    feedthrough: Mapping[str, frozenset[str]]  # output name -> names of the inputs it depends on directly
    units: Mapping[str, tuple | None]         # unit name -> reduced (exponents..., factor, offset) or None
    #: outputs whose modelDescription states no dependencies (FMI 2.0 then: every input)
    undeclared: frozenset[str] = frozenset()
    #: 2 or 3: the FMI version
    fmi: int = 2
    #: FMI 3.0: the input clocks by name
    clocks: Mapping[str, ClockInfo] = field(default_factory=dict)

    def size(self, name: str) -> int:
        """How many values a variable holds (1 for a scalar; the product of an FMI 3.0 array's dimensions)."""
        shape = getattr(self.variables[name], "shape", None) or ()
        n = 1
        for d in shape:
            n *= int(d)
        return n

    def clock_of(self, name: str) -> str | None:
        """The input clock a variable belongs to (FMI 3.0 ``clocks``), or None."""
        cl = getattr(self.variables[name], "clocks", None) or ()
        for c in cl:
            cname = getattr(c, "name", None)
            if cname in self.clocks:
                return cname
        return None

    def unit_of(self, name: str) -> str | None:
        v = self.variables[name]
        if v.unit:
            return v.unit
        dt = getattr(v, "declaredType", None)
        return getattr(dt, "unit", None) or None


_INFO: dict[str, ModelInfo] = {}
_DIGESTS: dict[tuple, str] = {}


def file_digest(path: Path) -> str:
    """SHA-256 of a file, computed once per file version (path, size, mtime, inode): hashing the four
    3.6 MB FMUs was ~2/3 of a run's fixed cost (measured for sweeps of many short runs)."""
    st = Path(path).stat()
    key = (str(path), st.st_size, st.st_mtime_ns, st.st_ino)
    digest = _DIGESTS.get(key)
    if digest is None:
        digest = _DIGESTS[key] = hashlib.sha256(Path(path).read_bytes()).hexdigest()
    return digest


_digest = file_digest      # the name the sweep imported before file_digest was public


def reduce_unit(base) -> tuple:
    """(kg, m, s, A, K, mol, cd, rad, factor, offset) of an fmpy BaseUnit."""
    return (base.kg, base.m, base.s, base.A, base.K, base.mol, base.cd, base.rad,
            float(base.factor), float(base.offset))


def model_info(path: str | Path) -> ModelInfo:
    """Read (once per file content) an FMU's modelDescription. Raises InvalidSystem (one problem) when
    the file is not a readable FMI 2.0 co-simulation FMU."""
    from fmpy import read_model_description

    from ..core.textfile import FMU_LIMIT, MODEL_DESCRIPTION_LIMIT, InputFileError, member_info, open_zip

    p = Path(path)
    try:
        st = os.stat(p)
    except (OSError, ValueError):
        st = None
    if st is None or not stat.S_ISREG(st.st_mode) or st.st_size > FMU_LIMIT:
        try:                     # the reason, in the words of every other reader
            open_zip(p, FMU_LIMIT).close()
        except InputFileError as exc:
            raise InvalidSystem([f"{p}: {'FMU file not found' if 'not found' in str(exc) else exc}"]) from None
    digest = file_digest(p)
    if digest in _INFO:
        return _INFO[digest]
    try:
        with open_zip(p, FMU_LIMIT) as z:
            member_info(z, "modelDescription.xml", MODEL_DESCRIPTION_LIMIT)
    except InputFileError as exc:
        raise InvalidSystem([f"{p}: not an FMU ({exc})"]) from None
    try:
        md = read_model_description(str(p))
    except zipfile.BadZipFile:
        raise InvalidSystem([f"{p}: not an FMU (not a zip archive)"]) from None
    except Exception as exc:  # noqa: BLE001 - fmpy raises bare Exception / ValidationError / KeyError
        detail = "; ".join(str(x) for x in getattr(exc, "problems", [])[:3]) or str(exc).strip()
        raise InvalidSystem([f"{p}: cannot read modelDescription.xml: {' '.join(detail.split())}"]) from None
    if md.fmiVersion not in ("2.0", "3.0") or md.coSimulation is None:
        kind = "co-simulation" if md.coSimulation is not None else "without co-simulation"
        raise InvalidSystem([f"{p}: FMI {md.fmiVersion} {kind}; the master runs FMI 2.0 and 3.0 co-simulation FMUs"])
    fmi = 3 if md.fmiVersion == "3.0" else 2
    variables = {v.name: v for v in md.modelVariables}
    inputs = frozenset(v.name for v in md.modelVariables if v.causality == "input" and v.type != "Clock")
    clocks = _input_clocks(p, md) if fmi == 3 else {}
    feed: dict[str, frozenset[str]] = {}
    declared = {u.variable.name: u for u in (md.outputs or [])}
    undeclared = set()
    for v in md.modelVariables:
        if v.causality != "output":
            continue
        u = declared.get(v.name)
        if u is None or u.dependencies is None:
            feed[v.name] = inputs          # FMI 2.0: no dependencies attribute = depends on all inputs
            undeclared.add(v.name)
        else:
            feed[v.name] = frozenset(d.name for d in u.dependencies if d.causality == "input" and d.type != "Clock")
    units = {u.name: (reduce_unit(u.baseUnit) if u.baseUnit is not None else None)
             for u in (md.unitDefinitions or [])}
    info = ModelInfo(str(p), digest, md, variables, feed, units, frozenset(undeclared), fmi, clocks)
    _INFO[digest] = info
    return info


def _input_clocks(path: Path, md) -> dict[str, ClockInfo]:
    """The input clocks of an FMI 3.0 modelDescription, with intervalDecimal and shiftDecimal (which fmpy
    does not read) from the XML itself."""
    found = [v for v in md.modelVariables if v.type == "Clock" and v.causality == "input"]
    if not found:
        return {}
    from lxml import etree
    with zipfile.ZipFile(path) as z:
        root = etree.fromstring(z.read("modelDescription.xml"))
    attrs = {int(e.get("valueReference")): e for e in root.iter("Clock")}

    def num(e, key):
        x = e.get(key) if e is not None else None
        return float(x) if x is not None else None
    return {v.name: ClockInfo(v.name, v.valueReference, v.intervalVariability or "",
                              num(attrs.get(v.valueReference), "intervalDecimal"),
                              num(attrs.get(v.valueReference), "shiftDecimal")) for v in found}


def _units_problem(src: str, su: str | None, si: ModelInfo, dst: str, du: str | None, di: ModelInfo) -> str | None:
    if not su or not du or su == du:
        return None                       # a variable without a unit: nothing to compare
    rs, rd = si.units.get(su), di.units.get(du)
    if rs is not None and rd is not None:
        if rs == rd:
            return None
        return (f"unit mismatch: {src} is in '{su}', {dst} in '{du}' (different SI base units, factor or "
                f"offset; the master does not convert units)")
    return (f"unit mismatch: {src} is in '{su}', {dst} in '{du}' (no BaseUnit definition to show they are "
            f"the same; the master does not convert units)")


def _type_of_value(val) -> str:
    if isinstance(val, bool):
        return "Boolean"
    if isinstance(val, int):
        return "Integer"
    if isinstance(val, float):
        return "Real"
    if isinstance(val, str):
        return "String"
    return type(val).__name__


_INT_TYPES = ("Integer", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64")


def _value_problem(where: str, var, val, size: int = 1) -> str | None:
    if size > 1 or isinstance(val, (list, tuple)):
        if not isinstance(val, (list, tuple)):
            return f"{where}: is an array of {size} values, got {val!r} (give a list of {size}, or elements as name[i])"
        if len(val) != size:
            return f"{where}: is an array of {size} values, got {len(val)}"
        for x in val:
            p = _value_problem(where, var, x)
            if p:
                return p
        return None
    t = _type_of_value(val)
    if var.type in FLOAT_TYPES:
        if t not in ("Real", "Integer"):
            return f"{where}: is Real, got {val!r} ({t})"
        if not math.isfinite(float(val)):
            return f"{where}: must be a finite number, got {val!r}"
    elif var.type in _INT_TYPES and t != "Integer":
        if not (t == "Real" and float(val).is_integer()):
            return f"{where}: is {var.type}, got {val!r}"
    elif var.type == "Boolean" and t != "Boolean":
        return f"{where}: is Boolean, got {val!r}"
    elif var.type == "String" and t != "String":
        return f"{where}: is String, got {val!r}"
    elif var.type == "Enumeration" and t != "Integer":
        return f"{where}: is an Enumeration (an integer), got {val!r}"
    return None


def _start_text(var) -> str:
    return "no start value" if var.start is None else f"start value {var.start}"


def did_you_mean(name: str, candidates: Iterable[str]) -> str:
    """'; did you mean X?' for the candidates closest to a misspelled name ('' when none is close)."""
    import difflib
    near = difflib.get_close_matches(name, sorted(set(candidates)), n=2, cutoff=0.75)
    return f"; did you mean {' or '.join(near)}?" if near else ""


def check_system(instances, connections, record=(), allow_unconnected: Iterable[str] = (),
                 infos: Mapping[str, ModelInfo] | None = None) -> dict[str, ModelInfo]:
    """Check a system; returns {instance name: ModelInfo}. Raises InvalidSystem listing every problem.

    ``instances``: objects with ``name``, ``fmu``, ``start_values``; ``connections``: with ``src``,
    ``dst`` ("instance.variable"); ``record``: (column, "instance.variable") pairs.
    """
    problems: list[str] = []
    infos = dict(infos or {})
    names: set[str] = set()
    for inst in instances:
        if not inst.name or "." in inst.name:
            problems.append(f"component name {inst.name!r}: must be non-empty and contain no '.'")
        if inst.name in names:
            problems.append(f"component '{inst.name}': duplicate name")
        names.add(inst.name)
        if inst.name not in infos:
            try:
                infos[inst.name] = model_info(inst.fmu)
            except InvalidSystem as exc:
                problems.append(f"component '{inst.name}': {exc.problems[0]}")
    sources = _check_connections(connections, names, infos, problems)
    _check_start_values(instances, infos, problems)
    _check_unconnected(instances, infos, sources, set(allow_unconnected), problems)
    _check_record(record, names, infos, problems)
    if problems:
        raise InvalidSystem(problems)
    return infos


def resolve(info: ModelInfo, var: str):
    """(variable, element index from 1 or None, its name) of "q", "q[2]" or an FMI 2.0 name; None if
    there is no such variable."""
    v = info.variables.get(var)
    if v is not None:
        return v, None, var
    base, idx = split_ref(var)
    v = info.variables.get(base) if idx is not None else None
    if v is None:
        return None
    return v, idx, base


def _connection_end(c, role: str, ref: str, want: str, names, infos, problems):
    """(ref, variable, info, number of values, [element keys]) of one end of a connection, or None (the
    problem noted)."""
    inst, _, var = ref.partition(".")
    if inst not in names:
        problems.append(f"connection {c.src} -> {c.dst}: no component named '{inst}' "
                        f"(components: {', '.join(sorted(names))})")
        return None
    if inst not in infos:
        return None       # its FMU could not be read: reported already
    info = infos[inst]
    found = resolve(info, var)
    if found is None:
        near = sorted(n for n in info.variables if n.split(".")[0] == var.split(".")[0])[:6]
        hint = did_you_mean(var, info.variables) or (f"; similar: {', '.join(near)}" if near else "")
        problems.append(f"connection {c.src} -> {c.dst}: component '{inst}' ({info.md.modelName}) has "
                        f"no variable '{var}'{hint}")
        return None
    v, idx, base = found
    size = info.size(base)
    if v.type == "Clock":
        problems.append(f"connection {c.src} -> {c.dst}: {ref} is a clock; the master drives input clocks "
                        f"from their intervals (clocks are not connected)")
        return None
    if idx is not None and not 1 <= idx <= size:
        problems.append(f"connection {c.src} -> {c.dst}: {ref}: element {idx} of {inst}.{base}, which has "
                        f"{size} element{'s' if size != 1 else ''} (counted from 1)")
        return None
    if v.causality != want:
        problems.append(f"connection {c.src} -> {c.dst}: {ref} is {v.causality}, expected an {want} "
                        f"as the connection's {role}")
    if idx is not None:
        keys = [f"{inst}.{base}[{idx}]"]
    elif size > 1 or info.fmi == 3 and getattr(v, "shape", None):
        keys = [f"{inst}.{base}[{i}]" for i in range(1, size + 1)]
    else:
        keys = [ref]
    return ref, v, info, len(keys), keys


def _check_connections(connections, names, infos, problems) -> dict[str, str]:
    """Note every connection's problems; returns {input (an array's element as "c.u[i]"): its source}."""
    sources: dict[str, str] = {}
    for c in connections:
        ends = [_connection_end(c, role, ref, want, names, infos, problems)
                for role, ref, want in (("source", c.src, "output"), ("target", c.dst, "input"))]
        keys = ends[1][4] if ends[1] is not None else [c.dst]
        for key in keys:
            if key in sources:
                problems.append(f"connection {c.src} -> {c.dst}: {key} already has the source {sources[key]} "
                                f"(an input takes one source)")
                break
        for key in keys:
            sources.setdefault(key, c.src)
        if None in ends:
            continue
        (sref, sv, si, sn, _), (dref, dv, di, dn, _) = ends
        if sv.type != dv.type and not (sv.type in FLOAT_TYPES and dv.type in FLOAT_TYPES):
            problems.append(f"connection {c.src} -> {c.dst}: type mismatch, {sref} is {sv.type} and {dref} "
                            f"is {dv.type}")
        elif sv.type not in FLOAT_TYPES:
            problems.append(f"connection {c.src} -> {c.dst}: {sv.type} connections are not supported "
                            f"(only Real and Float64)")
        if sn != dn:
            problems.append(f"connection {c.src} -> {c.dst}: size mismatch, {sref} holds {sn} value"
                            f"{'s' if sn != 1 else ''} and {dref} {dn} (an array connects whole to an array "
                            f"of its size, or one element as name[i])")
        up = _units_problem(sref, si.unit_of(sv.name), si, dref, di.unit_of(dv.name), di)
        if up:
            problems.append(f"connection {c.src} -> {c.dst}: {up}")
    return sources


def _check_start_values(instances, infos, problems) -> None:
    for inst in instances:
        info = infos.get(inst.name)
        if info is None:
            continue
        for key, val in dict(inst.start_values).items():
            where = f"component '{inst.name}': parameter '{key}'"
            found = resolve(info, key)
            v = found[0] if found is not None else None
            if v is None:
                settable = (n for n, x in info.variables.items() if x.causality in ("parameter", "input"))
                problems.append(f"{where}: {info.md.modelName} has no such variable{did_you_mean(key, settable)}")
                continue
            if v.causality not in ("parameter", "input"):
                problems.append(f"{where}: is {v.causality}; only parameters and inputs take values")
                continue
            if v.variability == "constant":
                problems.append(f"{where}: is a constant")
                continue
            size = info.size(found[2])
            if found[1] is not None and not 1 <= found[1] <= size:
                problems.append(f"{where}: {found[2]} has {size} elements (counted from 1)")
                continue
            p = _value_problem(where, v, val, 1 if found[1] is not None else size)
            if p:
                problems.append(p)


def _check_unconnected(instances, infos, sources, allowed: set, problems) -> None:
    loose = []
    for inst in instances:
        info = infos.get(inst.name)
        if info is None:
            continue
        given = set(dict(inst.start_values))
        # a misspelled input: the other components' outputs are the names it was meant to match
        outputs = {v.name for other in instances if other.name != inst.name and other.name in infos
                   for v in infos[other.name].md.modelVariables if v.causality == "output"}
        for v in info.md.modelVariables:
            ref = f"{inst.name}.{v.name}"
            if v.causality != "input" or v.type == "Clock" or v.name in given or ref in allowed \
                    or f"{inst.name}.*" in allowed:
                continue
            if info.fmi == 3 and getattr(v, "shape", None):
                elems = [f"{ref}[{i}]" for i in range(1, info.size(v.name) + 1)]
                missing = [e for e in elems if e not in sources and e not in allowed
                           and e.partition(".")[2] not in given]
                if len(missing) == len(elems):
                    loose.append(f"{ref} ({_start_text(v)}{did_you_mean(v.name, outputs - info.variables.keys())})")
                elif missing:
                    loose.append(f"{', '.join(missing)} (elements of an array whose others are connected; "
                                 f"{_start_text(v)})")
            elif ref not in sources:
                loose.append(f"{ref} ({_start_text(v)}{did_you_mean(v.name, outputs - info.variables.keys())})")
    if loose:
        problems.append(f"unconnected input(s), which would keep their start values: {', '.join(loose)}; "
                        f"connect them, give them a value in the component's parameters, or allow them "
                        f"(system.unconnected)")


def _check_record(record, names, infos, problems) -> None:
    for col, ref in record:
        inst, _, var = ref.partition(".")
        if inst not in names:
            problems.append(f"record '{col}': no component named '{inst}'")
        elif inst in infos:
            found = resolve(infos[inst], var)
            if found is None:
                problems.append(f"record '{col}': component '{inst}' has no variable '{var}'")
            elif found[0].type not in FLOAT_TYPES:
                problems.append(f"record '{col}': {ref} is {found[0].type}; only Real and Float64 variables are "
                                f"recorded")
            else:
                size = infos[inst].size(found[2])
                if found[1] is None and infos[inst].fmi == 3 and getattr(found[0], "shape", None):
                    problems.append(f"record '{col}': {ref} is an array of {size} values; record its elements "
                                    f"one per column ({ref}[1] ... {ref}[{size}])")
                elif found[1] is not None and not 1 <= found[1] <= size:
                    problems.append(f"record '{col}': {ref}: {inst}.{found[2]} has {size} elements (counted "
                                    f"from 1)")


def _depends_text(info: ModelInfo, comp: str, out: str, inp: str | None) -> str:
    deps = info.feedthrough.get(out, frozenset())
    if inp and inp in deps:
        return f"depends on {comp}.{inp}"
    return f"depends on {comp}'s inputs"


def gauss_seidel_order(instances, connections, infos: Mapping[str, ModelInfo]) -> list[str]:
    """Component names in Gauss-Seidel order; raises InvalidSystem naming an algebraic loop."""
    names = [i.name for i in instances]
    index = {n: k for k, n in enumerate(names)}
    connected_inputs: dict[str, set[str]] = {n: set() for n in names}
    for c in connections:
        di, _, dv = c.dst.partition(".")
        connected_inputs[di].add(dv if dv in infos[di].variables else split_ref(dv)[0])
    # edge a -> b: a non-delayed connection a.y -> b.u whose y depends directly on a connected input of a
    edges: dict[str, dict[str, list]] = {n: {} for n in names}
    for c in connections:
        if getattr(c, "delayed", False):
            continue
        si, _, sv = c.src.partition(".")
        di, _, dv = c.dst.partition(".")
        sv = sv if sv in infos[si].variables else split_ref(sv)[0]
        # an FMI 3.0 clocked output changes at its clock's tick at t_k (in event mode): its consumers come
        # after the source's tick, as after a direct feedthrough
        clocked = infos[si].fmi == 3 and sv in infos[si].variables and infos[si].clock_of(sv) is not None
        if clocked or infos[si].feedthrough.get(sv, frozenset()) & connected_inputs[si]:
            edges[si].setdefault(di, []).append(c)
    indeg = {n: 0 for n in names}
    for a in names:
        for b in edges[a]:
            indeg[b] += 1
    ready = sorted((n for n in names if indeg[n] == 0), key=index.__getitem__)
    order: list[str] = []
    while ready:
        n = ready.pop(0)
        order.append(n)
        for b in edges[n]:
            indeg[b] -= 1
            if indeg[b] == 0:
                ready.append(b)
                ready.sort(key=index.__getitem__)
    if len(order) == len(names):
        return order
    left = [n for n in names if n not in order]
    raise InvalidSystem([_loop_message(left, edges, infos)])


def _loop_message(left: list[str], edges, infos) -> str:
    """Name one cycle among the components left by the sort, as a path of components and variables."""
    rest = set(left)
    path = [left[0]]
    seen = {left[0]: 0}
    while True:
        nxt = sorted((b for b in edges[path[-1]] if b in rest), key=left.index)[0]
        if nxt in seen:
            cyc = path[seen[nxt]:] + [nxt]
            break
        seen[nxt] = len(path)
        path.append(nxt)
    steps = []
    prev_input: str | None = None
    # pick, for each edge, a connection whose source output depends on the input the previous edge reached
    chosen = []
    for a, b in zip(cyc, cyc[1:]):
        cands = edges[a][b]
        pick = cands[0]
        if prev_input is not None:
            for c in cands:
                if prev_input in infos[a].feedthrough.get(c.src.partition(".")[2], ()):
                    pick = c
                    break
        chosen.append(pick)
        prev_input = pick.dst.partition(".")[2]
    for k, c in enumerate(chosen):
        a, _, out = c.src.partition(".")
        prev = chosen[k - 1].dst.partition(".")[2]
        steps.append(f"{c.src} ({_depends_text(infos[a], a, out, prev)}) -> {c.dst}")
    comps = " -> ".join(cyc)
    # outputs in the loop only because their FMU states no dependencies (a plain pythonfmu FMU's case)
    silent = sorted({c.src.partition(".")[0] for c in chosen
                     if c.src.partition(".")[2] in infos[c.src.partition(".")[0]].undeclared})
    hint = ""
    if silent:
        hint = (f". {' and '.join(silent)} declare{'s' if len(silent) == 1 else ''} no output dependencies, so "
                f"FMI 2.0 reads every output as depending on every input: declare the real ones (a pythonfmu "
                f"script: class attribute dependencies = {{\"q.x\": [], ...}}) or build the script with "
                f"subcontact build-fmu SCRIPT.py --role plant, which declares the role's "
                f"(docs/interfaces.md, \"Output dependencies\")")
    return (f"algebraic loop {comps}: {'; '.join(steps)}. Under Gauss-Seidel every output with direct "
            f"feedthrough must be computed before its consumer; mark one connection of the loop "
            f"delayed = true (read before its source's inputs are set at each step) or use the Jacobi algorithm"
            + hint)
