"""Systems of a scenario: components (our FMUs or a user's .fmu file, a role, parameter values, a
step) and connections, from ``[system]``, a system file (``system.file``) or the default paper loop
(systems/paper_loop.toml); a run's replacement of the component of a role."""

from __future__ import annotations

import tomllib
from pathlib import Path

from ..core.textfile import InputFileError, clip, load_toml
from ..reader import Reader, finite
from .model import BUILTIN_FMUS, DEFAULT_SYSTEM, ROLES, ComponentSpec, ConnectionSpec, ScenarioError, SystemSpec

__all__ = ["flat_parameters", "fmu_ref", "component", "parse_system", "default_system", "scenario_system",
           "role_component", "SYSTEMS_DIR"]

SYSTEMS_DIR = Path(__file__).resolve().parent.parent / "systems"


def flat_parameters(rd: Reader, d, where: str, prefix: str = "") -> dict:
    """A parameters table as {variable name: value}; nested tables join with '.' (``wall = { d = 2 }`` is
    ``wall.d``), so TOML's dotted keys work unquoted."""
    if not isinstance(d, dict):
        raise rd.err(where, "must be a table of variable = value")
    out = {}
    for k, v in d.items():
        name = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flat_parameters(rd, v, where, prefix=name + "."))
        elif isinstance(v, (bool, int, float, str)):
            if isinstance(v, (int, float)) and not isinstance(v, bool) and not finite(v):
                raise rd.err(f"{where}.{name}", f"must be finite, got {clip(repr(v))}")
            out[name] = v
        else:
            raise rd.err(f"{where}.{name}", f"must be a number, boolean or string, got {clip(repr(v))}")
    return out


def fmu_ref(rd: Reader, d, where: str, base: Path) -> str:
    fmu = rd.string(d, "fmu", where)
    if "\x00" in fmu:
        raise rd.err(f"{where}.fmu", "must not contain a NUL character")
    if fmu.endswith(".fmu"):
        p = Path(fmu).expanduser()
        p = p if p.is_absolute() else (base / p)
        if not p.is_file():
            raise rd.err(f"{where}.fmu", f"FMU file not found: {p}")
        return str(p.resolve())
    if fmu not in BUILTIN_FMUS:
        raise rd.err(f"{where}.fmu", f"must be a path ending in .fmu or one of our FMUs ({', '.join(BUILTIN_FMUS)}), "
                                     f"got {fmu!r}")
    return fmu


def component(rd: Reader, d, where: str, base: Path) -> ComponentSpec:
    if not isinstance(d, dict):
        raise rd.err(where, "must be a table like { name = \"plant\", fmu = \"my/Plant.fmu\" }")
    rd.no_unknown(d, where, {"name", "fmu", "role", "parameters", "step", "fmi"})
    name = rd.string(d, "name", where)
    if not name or "." in name or not name.replace("_", "").replace("-", "").isalnum():
        raise rd.err(f"{where}.name", f"must be letters, digits, '_' or '-' (no '.'), got {name!r}")
    role = d.get("role")
    if role is not None and role not in ROLES:
        raise rd.err(f"{where}.role", f"must be one of {', '.join(ROLES)}, got {role!r}")
    params = flat_parameters(rd, d.get("parameters", {}), f"{where}.parameters")
    step = None
    if "step" in d:
        step = rd.number(d, "step", where)
        if not step > 0.0:
            raise rd.err(f"{where}.step", f"must be > 0 s (the component's communication step), got {step!r}")
    fmu = fmu_ref(rd, d, where, base)
    return ComponentSpec(name, fmu, role, dict(params), step, fmi_version(rd, d, where, fmu))


def fmi_version(rd: Reader, d, where: str, fmu: str) -> int | None:
    """The ``fmi`` key of a component: 2 or 3, the FMI version of our FMU (None: not given)."""
    if "fmi" not in d:
        return None
    v = d["fmi"]
    if isinstance(v, bool) or v not in (2, 3):
        raise rd.err(f"{where}.fmi", f"must be 2 or 3 (the FMI version of our FMU), got {clip(repr(v))}")
    if fmu.endswith(".fmu"):
        raise rd.err(f"{where}.fmi", "applies to our FMUs only: a .fmu file is the FMI version its "
                                     "modelDescription says")
    return int(v)


def parse_system(rd: Reader, d: dict, where: str, base: Path, source: str) -> SystemSpec:
    """Parse a system table (components, connections, unconnected); names must resolve."""
    rd.no_unknown(d, where, {"components", "connections", "unconnected", "file"} if where == "system"
                  else {"components", "connections", "unconnected"})
    comps_raw = d.get("components")
    if not isinstance(comps_raw, list) or not comps_raw:
        raise rd.err(f"{where}.components", "missing: give at least one [[system.components]] table")
    comps = [component(rd, c, f"{where}.components[{i}]", base) for i, c in enumerate(comps_raw)]
    names: dict[str, int] = {}
    roles: set[str] = set()
    for i, c in enumerate(comps):
        if c.name in names:
            raise rd.err(f"{where}.components[{i}].name", f"duplicate component name {c.name!r}")
        names[c.name] = i
        if c.role:
            if c.role in roles:
                raise rd.err(f"{where}.components[{i}].role", f"two components with role {c.role!r}")
            roles.add(c.role)
    cons_raw = d.get("connections", [])
    if not isinstance(cons_raw, list):
        raise rd.err(f"{where}.connections", "must be a list of tables { from = \"a.y\", to = \"b.u\" }")
    cons = []
    for i, c in enumerate(cons_raw):
        w = f"{where}.connections[{i}]"
        if not isinstance(c, dict):
            raise rd.err(w, "must be a table like { from = \"plant.q\", to = \"controller.q\" }")
        rd.no_unknown(c, w, {"from", "to", "delayed", "optional"})
        ends = []
        for key in ("from", "to"):
            ref = rd.string(c, key, w)
            comp, dot, var = ref.partition(".")
            if not dot or not var:
                raise rd.err(f"{w}.{key}", f"must be \"component.variable\", got {ref!r}")
            if comp not in names:
                raise rd.err(f"{w}.{key}", f"no component named {comp!r}; components: {', '.join(names)}")
            ends.append(ref)
        flags = []
        for key in ("delayed", "optional"):
            v = c.get(key, False)
            if not isinstance(v, bool):
                raise rd.err(f"{w}.{key}", f"must be true or false, got {v!r}")
            flags.append(v)
        cons.append(ConnectionSpec(ends[0], ends[1], flags[0], flags[1]))
    unc = d.get("unconnected", [])
    if not isinstance(unc, list) or not all(isinstance(x, str) for x in unc):
        raise rd.err(f"{where}.unconnected", "must be a list of \"component.input\" strings")
    for j, ref in enumerate(unc):
        if ref.partition(".")[0] not in names:
            raise rd.err(f"{where}.unconnected[{j}]", f"no component named {ref.partition('.')[0]!r}")
    return SystemSpec(tuple(comps), tuple(cons), tuple(unc), source)


_DEFAULT_SYSTEM: list[SystemSpec] = []


def default_system() -> SystemSpec:
    """The paper loop (systems/paper_loop.toml): reference -> controller <-> plant."""
    if not _DEFAULT_SYSTEM:
        p = SYSTEMS_DIR / "paper_loop.toml"
        with open(p, "rb") as fh:
            rd = Reader(p, error=ScenarioError)
            _DEFAULT_SYSTEM.append(parse_system(rd, tomllib.load(fh), "", p.parent, "paper_loop"))
    return _DEFAULT_SYSTEM[0]


DEFAULT_SYSTEM.append(default_system)


def scenario_system(rd: Reader, data: dict, base: Path) -> SystemSpec | None:
    st = data.get("system")
    if st is None:
        return None
    if not isinstance(st, dict):
        raise rd.err("system", "must be a table")
    if "file" in st:
        if set(st) - {"file"}:
            raise rd.err("system.file", "give either system.file or the components and connections inline")
        f = rd.string(st, "file", "system")
        p = Path(f) if Path(f).is_absolute() else base / f
        if f == "paper_loop":
            return default_system()
        try:
            sd = load_toml(p)
        except InputFileError as exc:
            if "not found" in str(exc):
                raise rd.err("system.file", f"system file not found: {p}") from None
            raise rd.err("system.file", f"{p}: {exc}") from None
        srd = Reader(p, error=ScenarioError)
        return parse_system(srd, sd, "", p.parent, str(p))
    return parse_system(rd, st, "system", base, "inline")



def role_component(rd: Reader, d, where: str, base: Path, role: str) -> ComponentSpec:
    """A run's replacement of the component of ``role``: { fmu = "...", parameters = { ... } }."""
    if not isinstance(d, dict):
        raise rd.err(where, f"must be a table like {{ fmu = \"my/{role.title()}.fmu\", parameters = {{ ... }} }}")
    rd.no_unknown(d, where, {"fmu", "parameters", "fmi"})
    params = flat_parameters(rd, d.get("parameters", {}), f"{where}.parameters")
    fmu = fmu_ref(rd, d, where, base)
    return ComponentSpec(role, fmu, role, dict(params), fmi=fmi_version(rd, d, where, fmu))

