"""FMI 3.0 co-simulation builds of our standalone FMUs (``subcontact build --fmi 3``, default build/fmus3).

The same C shells, kernels and variable table (fmu_glue/specs.py) as the FMI 2.0 standalone FMUs, with the FMI 3
layer (native/fmi3.c, sharing native/sc_layer.c with fmi2.c) instead of fmi2.c. The FMI 3 view of the table:

- arrays: a contiguous run of the table's ``base.<elem>`` scalars (same causality and type, the elements a known
  component set: x..psi, u..r, X..N, x/y/z, surge..yaw, fx..mz, 0..n-1, and no other variable under ``base``)
  is ONE fmi3Float64 (or fmi3Int32) array ``base`` with ``<Dimension start="n"/>``; its value reference is the
  table index of its first element (the elements keep their FMI 2 value references, contiguous); the rest stay
  scalars. An array whose elements have different units (q: m and rad) has no unit attribute (FMI 3 gives one
  unit per array); its description names the units per element.
- the independent variable ``time``, the input clocks and the structural parameters follow the table's value
  references (nvars, nvars + 1, ...).
- clocks: a sampled model (the controllers) has one time-based periodic input clock ``sample``
  (``intervalVariability="fixed"``, no intervalDecimal: the interval is the parameter ``expected_step``, which
  the importer reads with fmi3GetIntervalDecimal in initialization mode, as the standard requires for a fixed
  clock whose interval depends on a parameter; shift 0). Its inputs and outputs are clocked (``clocks=``,
  variability discrete). The Sensors have one such clock per sensor group, ``<group>.sample`` with the
  interval ``<group>.period``, clocking that group's inputs and outputs only; a variable belongs to one clock,
  so an array never spans two groups (the Sensors' q, v, q_m and v_m stay the scalars ``q.x`` ...), and the
  FMI 3 layer activates the groups through the shell's ``sc_sensors_fmu_activate``.
- structural parameter: the Thrusters' thruster slots ``n_slots`` (fmi3UInt64) gives the dimension of f and
  f_cmd (``<Dimension valueReference=...>``); the variable table has its slots fixed at build, so the FMU
  accepts only that value (another size is another build).
- ModelStructure: an Output per output (dependencies: its direct-feedthrough inputs, whole arrays), an
  InitialUnknown per unclocked output (a clocked output gets its values at its clock's activations).
- sources/ carries every file the binary was compiled from and sources/buildDescription.xml (FMI 3.0).
"""

from __future__ import annotations

import uuid
from dataclasses import dataclass, field
from pathlib import Path

from lxml import etree

from . import __version__, registry
from .build import (
    FMUS,
    BuildError,
    FmuDef,
    compile_and_publish,
    kernel_dir,
    shell_class,
    source_digest,
    standalone_status,
)
from .core.vehicle import DOF_NAMES
from .fmu_glue.specs import Q_NAMES, SENSOR_GROUPS, U_NAMES, UNITS_SI, V_NAMES, measured_name

__all__ = ["FMI3_DEFAULT_OUT", "Var3", "Clock3", "Table3", "Md3Options", "fmi3_table", "model_description3",
           "build_description3", "generated_fmi3_c", "build_fmi3", "build_all3", "fmi3_guid",
           "default_platforms3", "host_platform3", "CLOCKED_MODELS", "GROUP_CLOCKED"]

FMI3_DEFAULT_OUT = "build/fmus3"

#: element names of an array (in this order)
_COMPONENT_SETS = (Q_NAMES, V_NAMES, U_NAMES, ("x", "y", "z"), tuple(DOF_NAMES),
                   ("fx", "fy", "fz", "mx", "my", "mz"))
#: the sampled models: their clock's name and the parameter whose value is its interval
CLOCKED_MODELS = {e.model: ("sample", "expected_step") for e in registry.FMUS if e.role == "controller"}
#: the models that sample per clock: [(clock, interval parameter, the table variables it clocks)] in the order
#: of the shell's clock bits, and the shell's activate function (native/sc_fmi3.h)
GROUP_CLOCKED = {"Sensors": ([(f"{g}.sample", f"{g}.period", (*chans, *(measured_name(c) for c in chans)))
                              for g, chans, *_ in SENSOR_GROUPS], "sc_sensors_fmu_activate")}
#: the models whose array size is a structural parameter: (parameter, arrays it sizes, description)
STRUCTURAL = {"Thrusters": ("n_slots", ("f", "f_cmd"),
                            "Number of thruster slots: the size of f and f_cmd (idle slots have a zero column "
                            "and zero limits; this build has its slots fixed)")}
_DEG = repr(180.0 / 3.141592653589793)


@dataclass
class Var3:
    name: str
    vr: int
    kind: str                 # Float64 | Int32 | time | Clock | UInt64
    causality: str
    elems: list = field(default_factory=list)   # the specs.Var of the table entries
    first: int = 0
    clock: int = -1           # index in Table3.clocks
    size_param: int = -1      # index in Table3.vars of the structural parameter giving the size
    description: str = ""
    start: int = 0            # UInt64 structural parameter's value

    @property
    def n(self) -> int:
        return len(self.elems) if self.kind in ("Float64", "Int32") else 1


@dataclass
class Clock3:
    vr: int
    name: str
    interval_param: int       # table index
    shift: float = 0.0


@dataclass
class Table3:
    vars: list
    clocks: list
    nvars_table: int
    activate: str | None = None   # the shell's per-clock activation (GROUP_CLOCKED), or None

    def by_name(self, name: str) -> Var3:
        return next(v for v in self.vars if v.name == name)


def _base(name: str) -> tuple[str, str]:
    head, _, tail = name.rpartition(".")
    return head, tail


#: the FMI 3 type of each FMI 2 type (only Float64 and Int32 runs become arrays)
_TYPE3 = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "String": "String"}


def fmi3_table(model: str, variables, sampled: bool | None = None, structural: bool = True,
               group_clocks: bool = True) -> Table3:
    """The FMI 3 variables of a model's table (module docstring). ``sampled``: whether the model gets the sample
    clock (None: our controllers, CLOCKED_MODELS); ``structural``: whether the models of STRUCTURAL get their
    structural parameter; ``group_clocks``: whether the models of GROUP_CLOCKED get a clock per group (False:
    unclocked, the groups sampling on their own grid as in FMI 2.0)."""
    variables = list(variables)
    grouped = group_clocks and model in GROUP_CLOCKED
    # the clock of each table variable of a model that samples per clock (an array never spans two clocks)
    group_clock = {name: k for k, (_, _, names) in enumerate(GROUP_CLOCKED[model][0]) for name in names} \
        if grouped else {}
    for v in variables:
        if v.type not in _TYPE3:
            raise BuildError(f"{model}: variable {v.name!r} has the type {v.type!r}, which has no FMI 3 build here "
                             f"(Real, Integer, Boolean and String have)")
    bases: dict[str, int] = {}
    for v in variables:
        b, _ = _base(v.name)
        if b:
            bases[b] = bases.get(b, 0) + 1
    out: list[Var3] = []
    i = 0
    while i < len(variables):
        v = variables[i]
        b, _ = _base(v.name)
        j = i
        if b:
            while (j + 1 < len(variables) and _base(variables[j + 1].name)[0] == b
                   and variables[j + 1].causality == v.causality and variables[j + 1].type == v.type
                   and group_clock.get(variables[j + 1].name) == group_clock.get(v.name)):
                j += 1
        run = variables[i:j + 1]
        elems = tuple(_base(x.name)[1] for x in run)
        is_array = (len(run) >= 2 and bases.get(b) == len(run) and v.type in ("Real", "Integer")
                    and (elems in _COMPONENT_SETS or elems == tuple(str(k) for k in range(len(run)))))
        if is_array:
            out.append(Var3(b, i, _TYPE3[v.type], v.causality, list(run), i))
            i = j + 1
        else:
            out.append(Var3(v.name, i, _TYPE3[v.type], v.causality, [v], i,
                            description=v.description))
            i += 1
    names = [v.name for v in out]
    if len(set(names)) != len(names):
        raise BuildError(f"{model}: FMI 3 variable names collide: {sorted(n for n in names if names.count(n) > 1)}")
    nvars = len(variables)
    extra = nvars
    out.insert(0, Var3("time", extra, "time", "independent", description="Simulation time"))
    extra += 1
    clocks: list[Clock3] = []
    if (model in CLOCKED_MODELS) if sampled is None else sampled:
        cname, param = CLOCKED_MODELS.get(model, ("sample", "expected_step"))
        index = {x.name: k for k, x in enumerate(variables)}
        if param not in index:
            raise BuildError(f"{model}: the clock's interval parameter {param!r} is not in the variable table")
        clocks.append(Clock3(extra, cname, index[param]))
        out.append(Var3(cname, extra, "Clock", "input",
                        description=f"Sample clock: activates every '{param}' seconds from the start time; the "
                                    f"inputs are read and the outputs change only at its activations"))
        for x in out:
            if x.causality in ("input", "output"):
                x.clock = 0
        extra += 1
    activate = None
    if grouped:
        specs, activate = GROUP_CLOCKED[model]
        index = {x.name: k for k, x in enumerate(variables)}
        for cname, param, members in specs:
            if param not in index or any(n not in index for n in members):
                raise BuildError(f"{model}: the clock {cname!r} names variables that are not in the table")
            clocks.append(Clock3(extra, cname, index[param]))
            out.append(Var3(cname, extra, "Clock", "input",
                            description=f"Sample clock of the {cname.partition('.')[0]} group: activates every "
                                        f"'{param}' seconds from the start time; the group's inputs are read and "
                                        f"its outputs change only at its activations"))
            extra += 1
        for x in out:
            if x.elems and x.elems[0].name in group_clock:
                x.clock = group_clock[x.elems[0].name]
    if structural and model in STRUCTURAL:
        pname, arrays, desc = STRUCTURAL[model]
        sizes = {len(out[k].elems) for k, x in enumerate(out) if x.name in arrays}
        if len(sizes) != 1:
            raise BuildError(f"{model}: the arrays {arrays} sized by {pname} differ in size or are missing")
        out.append(Var3(pname, extra, "UInt64", "structuralParameter", description=desc, start=sizes.pop()))
        k = len(out) - 1
        for x in out:
            if x.name in arrays:
                x.size_param = k
        extra += 1
    if len(clocks) > 32:
        raise BuildError(f"{model}: more than 32 clocks")
    return Table3(out, clocks, nvars, activate)


def _units(run) -> str | None:
    units = {e.unit for e in run}
    return units.pop() if len(units) == 1 else None


def _description(v: Var3) -> str:
    if v.description or not v.elems:
        return v.description
    d = v.elems[0].description
    tail = f" ({_base(v.elems[0].name)[1]})"
    if d.endswith(tail):
        d = d[: -len(tail)]
    elems = [_base(e.name)[1] + (f" {e.unit}" if _units(v.elems) is None and e.unit else "") for e in v.elems]
    return f"{d} [{', '.join(elems)}]"


def _num(x, kind: str) -> str:
    if kind == "Boolean":
        return "true" if x and str(x).lower() not in ("false", "0", "0.0") else "false"
    return repr(float(x)) if kind == "Float64" else str(int(x))


@dataclass
class Md3Options:
    """What a Python FMU's FMI 3 modelDescription differs in from a standalone one's."""
    generation: str                  # generationTool
    description: str | None = None   # the model's description (None: the shell class's docstring)
    needs_execution_tool: bool = True
    flags: dict = field(default_factory=dict)   # CoSimulation capability flags that differ
    version: str | None = None       # the model's version (None: ours + digest)


def _table_variable(mv, v: Var3, table: Table3, a: dict) -> None:
    """The ModelVariables element of a variable of the table (a scalar or an array of its entries)."""
    a["description"] = _description(v)
    a["causality"] = v.causality
    given = getattr(v.elems[0], "variability", None)
    if v.causality == "parameter":
        a["variability"] = "tunable" if given == "tunable" else "fixed"
    elif v.clock >= 0 or v.kind != "Float64" or given == "discrete":
        a["variability"] = "discrete"
    else:
        a["variability"] = "continuous"
    if v.clock >= 0:
        a["clocks"] = str(table.clocks[v.clock].vr)
    if v.causality == "parameter":
        a["initial"] = "exact"
    unit = _units(v.elems) if v.kind == "Float64" else None
    if unit:
        a["unit"] = unit
        if unit == "rad":
            a["displayUnit"] = "deg"
    mins = {e.min for e in v.elems}
    maxs = {e.max for e in v.elems}
    if len(mins) == 1 and None not in mins and v.kind in ("Float64", "Int32"):
        a["min"] = _num(mins.pop(), v.kind)
    if len(maxs) == 1 and None not in maxs and v.kind in ("Float64", "Int32"):
        a["max"] = _num(maxs.pop(), v.kind)
    if v.causality != "output" and v.kind != "String":
        a["start"] = " ".join(_num(e.start, v.kind) for e in v.elems)
    el = etree.SubElement(mv, v.kind, **a)
    if v.causality != "output" and v.kind == "String":
        etree.SubElement(el, "Start", value=str(v.elems[0].start if v.elems[0].start is not None else ""))
    if len(v.elems) >= 2 or v.size_param >= 0:
        if v.size_param >= 0:
            etree.SubElement(el, "Dimension", valueReference=str(table.vars[v.size_param].vr))
        else:
            etree.SubElement(el, "Dimension", start=str(len(v.elems)))


def model_description3(fmu: FmuDef, table: Table3, guid: str, digest: str, platforms,
                       options: Md3Options | None = None) -> bytes:
    """modelDescription.xml (FMI 3.0 co-simulation with event mode) from the FMI 3 table (``options``: a Python
    FMU's, on our FMI 3 layer for Python slaves)."""
    gen = (options.generation if options else
           f"subcontact {__version__} (standalone C FMI 3.0 layer; binaries: {', '.join(platforms)})")
    desc = options.description if options and options.description is not None else \
        (shell_class(fmu).__doc__ or fmu.model).strip().splitlines()[0]
    ns = {"fmiVersion": "3.0", "modelName": fmu.model, "instantiationToken": guid, "description": desc,
          "generationTool": gen, "version": (options.version if options and options.version else
                                             f"{__version__}+{digest}"), "variableNamingConvention": "flat"}
    root = etree.Element("fmiModelDescription", **ns)
    cs = {"modelIdentifier": fmu.model,
          "needsExecutionTool": "true" if options and options.needs_execution_tool else "false",
          "canBeInstantiatedOnlyOncePerProcess": "false", "canGetAndSetFMUState": "true",
          "canSerializeFMUState": "true", "canHandleVariableCommunicationStepSize": "true",
          "hasEventMode": "true", "providesIntermediateUpdate": "false",
          "canReturnEarlyAfterIntermediateUpdate": "false", **(options.flags if options else {})}
    etree.SubElement(root, "CoSimulation", **cs)
    units = sorted({e.unit for v in table.vars for e in v.elems if v.kind == "Float64" and e.unit})
    ud = etree.SubElement(root, "UnitDefinitions")
    for u in units:
        el = etree.SubElement(ud, "Unit", name=u)
        base = UNITS_SI.get(u, {})
        etree.SubElement(el, "BaseUnit", **{k: str(e) for k, e in base.items()})
        if u == "rad":
            etree.SubElement(el, "DisplayUnit", name="deg", factor=_DEG)
        elif u == "rad/s":
            etree.SubElement(el, "DisplayUnit", name="deg/s", factor=_DEG)
    if not units:
        root.remove(ud)
    cats = etree.SubElement(root, "LogCategories")
    for name, d in (("logStatusOK", "Messages with status fmi3OK"), ("logStatusWarning", "Warnings"),
                    ("logStatusDiscard", "Messages with status fmi3Discard"), ("logStatusError", "Errors"),
                    ("logStatusFatal", "Fatal errors"), ("logEvents", "Event mode, clock activations, samples")):
        etree.SubElement(cats, "Category", name=name, description=d)
    etree.SubElement(root, "DefaultExperiment", startTime="0.0", stopTime=repr(fmu.stop_time),
                     stepSize=repr(fmu.step_size))
    mv = etree.SubElement(root, "ModelVariables")
    # the structural parameters before the arrays they size: an importer that resolves a Dimension's
    # valueReference while it reads the variables in order (fmusim 0.0.39 does) finds them
    order = sorted(table.vars, key=lambda v: {"time": 0, "UInt64": 1}.get(v.kind, 2))
    for v in order:
        a = {"name": v.name, "valueReference": str(v.vr)}
        if v.kind == "time":
            etree.SubElement(mv, "Float64", **a, causality="independent", variability="continuous",
                             description=v.description)
            continue
        if v.kind == "Clock":
            etree.SubElement(mv, "Clock", **a, causality="input", variability="discrete",
                             description=v.description, intervalVariability="fixed")
            continue
        if v.kind == "UInt64":
            etree.SubElement(mv, "UInt64", **a, causality="structuralParameter", variability="fixed",
                             description=v.description, start=str(v.start), min=str(v.start), max=str(v.start))
            continue
        _table_variable(mv, v, table, a)
    ms = etree.SubElement(root, "ModelStructure")
    vr_of_elem = {e.name: v.vr for v in table.vars for e in v.elems}
    outs = [v for v in table.vars if v.causality == "output"]
    for v in outs:
        deps = []
        for e in v.elems:
            for d in e.depends_on:
                if vr_of_elem[d] not in deps:
                    deps.append(vr_of_elem[d])
        etree.SubElement(ms, "Output", valueReference=str(v.vr), dependencies=" ".join(map(str, deps)))
    for v in outs:
        if v.clock < 0:   # a clocked output is no initial unknown: it gets its value at an activation
            etree.SubElement(ms, "InitialUnknown", valueReference=str(v.vr))
    return etree.tostring(root, pretty_print=True, xml_declaration=True, encoding="UTF-8")


def build_description3(model: str, c_files) -> bytes:
    """sources/buildDescription.xml (FMI 3.0): one build configuration, C99, every .c of sources/."""
    root = etree.Element("fmiBuildDescription", fmiVersion="3.0")
    bc = etree.SubElement(root, "BuildConfiguration", modelIdentifier=model,
                          description="Compile every source file into one shared library; link libm")
    from .native import CFLAGS
    fs = etree.SubElement(bc, "SourceFileSet", language="C99", compilerOptions=" ".join(CFLAGS))
    for name in c_files:
        etree.SubElement(fs, "SourceFile", name=name)
    etree.SubElement(fs, "IncludeDirectory", name=".")
    etree.SubElement(bc, "Library", name="m", description="the C math library (libm)")
    return etree.tostring(root, pretty_print=True, xml_declaration=True, encoding="UTF-8")


def generated_fmi3_c(table: Table3) -> str:
    """The C source of SC_FMI3 (native/sc_fmi3.h) for a model's FMI 3 table."""
    kinds = {"Float64": "SC3_FLOAT64", "Int32": "SC3_INT32", "time": "SC3_TIME", "Clock": "SC3_CLOCK",
             "UInt64": "SC3_STRUCTURAL"}
    caus = {"input": "SC_INPUT", "output": "SC_OUTPUT", "parameter": "SC_PARAMETER"}
    rows = []
    for v in table.vars:
        n = v.start if v.kind == "UInt64" else v.n
        name = '"' + v.name.replace("\\", "\\\\").replace('"', '\\"') + '"'
        rows.append(f"    {{{name}, {v.vr}u, {kinds[v.kind]}, {caus.get(v.causality, '0')}, {v.first}u, {n}u, "
                    f"{v.clock}, {v.size_param}}},")
    nvr = max(v.vr for v in table.vars) + 1
    by_vr = [-1] * nvr
    for k, v in enumerate(table.vars):
        by_vr[v.vr] = k
    clocks = [f"    {{{c.vr}u, {c.interval_param}, {c.shift!r}}}," for c in table.clocks]
    lines = ["/* Generated by subcontact build --fmi 3 from fmu_glue/specs.py: do not edit. */",
             '#include "sc_fmi3.h"', "",
             f"static const sc3_var VARS3[{len(rows)}] = {{", *rows, "};", "",
             f"static const int BY_VR[{nvr}] = {{{', '.join(map(str, by_vr))}}};", ""]
    if clocks:
        lines += [f"static const sc3_clock CLOCKS[{len(clocks)}] = {{", *clocks, "};", ""]
    if table.activate:
        lines += [f"int {table.activate}(sc_ctx *ctx, unsigned int active);", ""]
    lines.append(f"const sc_fmi3_def SC_FMI3 = {{{len(rows)}u, VARS3, {nvr}u, BY_VR, {len(clocks)}u, "
                 f"{'CLOCKS' if clocks else 'NULL'}, {table.activate or 'NULL'}}};")
    return "\n".join(lines) + "\n"


def fmi3_guid(model: str, digest: str) -> str:
    """The instantiationToken of the FMI 3 build of ``model`` from sources ``digest``."""
    return "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, f"subcontact/{model}/{digest}/fmi3")) + "}"


def default_platforms3() -> tuple[str, ...]:
    """x86_64-linux, and the cross-compiled platforms when zig is installed."""
    from .native import FMI3_PLATFORMS, zig_available
    return ("x86_64-linux",) if zig_available() else tuple(FMI3_PLATFORMS)


def host_platform3() -> str:
    """The FMI 3.0 platform tuple of this machine (the binary a run's automatic build compiles); BuildError on
    a machine we build no binary for."""
    import platform
    system, machine = platform.system(), platform.machine().lower()
    arch = {"amd64": "x86_64", "x86_64": "x86_64", "aarch64": "aarch64", "arm64": "aarch64"}.get(machine)
    os_ = {"Linux": "linux", "Windows": "windows", "Darwin": "darwin"}.get(system)
    key = f"{arch}-{os_}"
    from .native import FMI3_PLATFORMS
    if arch is None or os_ is None or key not in FMI3_PLATFORMS:
        raise BuildError(f"no FMI 3.0 binary for this machine ({system} {machine})")
    return key


def build_fmi3(fmu: FmuDef, out_dir: Path, digest: str | None = None, platforms=None,
               kernels: Path | None = None) -> Path:
    """Build the FMI 3.0 standalone FMU of ``fmu`` (its C shell must exist) into ``out_dir/<Model>.fmu``."""
    from .native import FMI3_PLATFORMS, LAYER3_FILES, generated_vars_c, shell_sources
    from .native import HERE as NATIVE_DIR
    if not fmu.c_shell.is_file():
        raise BuildError(f"{fmu.model}: no C shell {fmu.c_shell} (no standalone build of this model yet)")
    digest = digest or source_digest()
    platforms = tuple(platforms or default_platforms3())
    for p in platforms:
        if p not in FMI3_PLATFORMS:
            raise BuildError(f"unknown FMI 3 platform {p!r} (one of {', '.join(FMI3_PLATFORMS)})")
    variables = shell_class(fmu).variables()
    table = fmi3_table(fmu.model, variables)
    guid = fmi3_guid(fmu.model, digest)
    files = [NATIVE_DIR / f for f in LAYER3_FILES] + shell_sources(fmu.c_shell, kernels or kernel_dir())
    names = [f.name for f in files]
    if len(set(names)) != len(names):
        raise BuildError(f"{fmu.model}: two source files of the same name: {sorted(names)}")
    vars_name, fmi3_name = f"{fmu.model}_vars.c", f"{fmu.model}_fmi3.c"
    c_files = [n for n in names if n.endswith(".c")] + [vars_name, fmi3_name]
    out: dict[str, bytes] = {"modelDescription.xml": model_description3(fmu, table, guid, digest, platforms)}
    for f in files:
        out[f"sources/{f.name}"] = f.read_bytes()
    out[f"sources/{vars_name}"] = generated_vars_c(fmu.model, guid, variables).encode()
    out[f"sources/{fmi3_name}"] = generated_fmi3_c(table).encode()
    out["sources/buildDescription.xml"] = build_description3(fmu.model, c_files)
    readme = fmu.script_path.parent / "README.md"
    if readme.is_file():
        out["documentation/README.md"] = readme.read_bytes()
    return compile_and_publish(out, fmu.model, c_files, [FMI3_PLATFORMS[p] for p in platforms], Path(out_dir))


def build_all3(out_dir: Path | str = FMI3_DEFAULT_OUT, models=None, platforms=None) -> dict[str, Path]:
    """FMI 3.0 builds of our models with a C shell into out_dir (the others have no FMI 3 build yet: a
    BuildError names them when asked for explicitly)."""
    digest = source_digest()
    status = standalone_status()
    out = {}
    for fmu in FMUS:
        if models is not None and fmu.model not in models:
            continue
        why = status.get(fmu.model)
        if why:
            if models is not None:
                raise BuildError(f"{fmu.model}: no FMI 3 build: {why}")
            continue
        out[fmu.model] = build_fmi3(fmu, Path(out_dir), digest, platforms)
    return out
