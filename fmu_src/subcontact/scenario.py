"""Scenario files (TOML): load, validate, resolve. The schema is documented in scenarios/README.md.

Every error is a :class:`ScenarioError` naming the file, the key and the problem. Unknown keys are
rejected. Angles are radians inside; in the file, angle values carry a ``_deg`` suffix (degrees) or
are given in radians under the plain key, never both.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from .core.contact import CONTACT_MODES, Wall, WallError
from .core.control import GainError, PDGains, SlidingPDGains
from .core.current import Current, CurrentError
from .core.reference import PROFILE_KINDS, Profile, Reference, ReferenceError_
from .core.stability import force_loop_bound
from .core.supervisor import SUPERVISOR_PARAMETERS, ApproachPushGains
from .core.textfile import MAX_DEPTH, InputFileError, clip, load_toml
from .core.vehicle import VehicleError, VehicleParams, load_vehicle
from .timegrid import grid_problem, whole_steps
from .core.errors import SubcontactError
from . import registry

__all__ = ["Scenario", "RunSpec", "ScenarioError", "load_scenario", "scenario_from_data", "apply_overrides_dict",
           "compliant_loop",
           "CONTROLLERS", "ComponentSpec",
           "ConnectionSpec", "SystemSpec", "BUILTIN_FMUS", "ROLES", "default_system"]

#: run.controller value -> controller model (registry.py)
CONTROLLERS = dict(registry.CONTROLLERS)
#: controllers whose force loop is the sliding PD's (the sampled force-loop bound applies)
SLIDING_FORCE_LOOP = ("sliding_pd", "approach_push")
#: our FMUs, by model name (built from the sources into the FMU directory; registry.py lists them)
BUILTIN_FMUS = registry.MODELS
#: roles of the paper loop (docs/interfaces.md): the runner sets the scenario's values on these
ROLES = ("reference", "controller", "plant")
#: run keys that replace the component of a role
_ROLE_KEYS = ("controller", "plant", "reference")
_SLIDING_GAINS = ("alpha", "beta", "gamma1", "gamma2", "k_d", "sigma", "eta", "mu")
_PD_GAINS = ("k_p", "k_d", "sigma", "alpha")
CHANNELS = ("x", "y", "z", "phi", "theta", "psi", "lambda")
_ANGLES = ("phi", "theta", "psi")
_ALGORITHMS = ("gauss-seidel", "jacobi")


class ScenarioError(SubcontactError, ValueError):
    """Invalid scenario: the message names the file, key and problem (one line, at most ~2000 characters:
    echoed values are shortened)."""

    def __init__(self, msg):
        msg = " ".join(str(msg).split("\n"))
        super().__init__(clip(msg, 2000))


#: bounds on texts that end up in figures and tables (matplotlib lays out every character)
MAX_DESCRIPTION = 500
MAX_LABEL = 80
MAX_NAME = 100
#: an angle given under a radian key beyond this is almost surely degrees
MAX_RADIANS = 2 * math.pi


def _check_text(rd, key: str, text: str, limit: int):
    """Bounded length, and valid matplotlib mathtext if it has a '$' (checked now, not after the run)."""
    if len(text) > limit:
        raise rd.err(key, f"at most {limit} characters, got {len(text)}")
    if "\x00" in text:
        raise rd.err(key, "must not contain a NUL character")
    if text.count("$") >= 2:
        from matplotlib.mathtext import MathTextParser
        try:
            MathTextParser("path").parse(text)
        except Exception as exc:  # noqa: BLE001 - matplotlib raises ValueError or its parser's own errors
            raise rd.err(key, f"is not valid matplotlib mathtext ({clip(' '.join(str(exc).split()), 120)}); "
                              f"escape a literal dollar as \\$") from None


@dataclass(frozen=True)
class ComponentSpec:
    """One component of a system: a name (no '.'), an FMU (one of BUILTIN_FMUS, or the absolute path
    of a .fmu file, which is only read), an optional role, and parameter values by variable name."""

    name: str
    fmu: str
    role: str | None = None
    parameters: Mapping[str, Any] = field(default_factory=dict)   # a plain dict: Scenario objects pickle
    #: communication step of this component, s (an integer multiple of experiment.step; None: that step).
    #: docs/multirate.md
    step: float | None = None

    @property
    def builtin(self) -> bool:
        return not self.fmu.endswith(".fmu")


@dataclass(frozen=True)
class ConnectionSpec:
    """``src`` -> ``dst`` ("component.variable"; a base name such as "plant.q" expands over q.x..q.psi).
    ``delayed``: read before the source's inputs are set at each step (tears an algebraic loop);
    ``optional``: dropped when either side lacks the variable (the default system's optional signals)."""

    src: str
    dst: str
    delayed: bool = False
    optional: bool = False


@dataclass(frozen=True)
class SystemSpec:
    components: tuple[ComponentSpec, ...]
    connections: tuple[ConnectionSpec, ...]
    unconnected: tuple[str, ...] = ()
    source: str = "paper_loop"       # where it came from: "paper_loop" (the default), a file, or "inline"

    def component(self, role: str) -> ComponentSpec | None:
        for c in self.components:
            if c.role == role:
                return c
        return None

    def with_components(self, replacements) -> "SystemSpec":
        """The system with each replacement put in place of the component of the same role."""
        comps = list(self.components)
        for rep in replacements:
            for i, c in enumerate(comps):
                if c.role == rep.role:
                    comps[i] = ComponentSpec(c.name, rep.fmu, c.role, rep.parameters, c.step)
                    break
        return SystemSpec(tuple(comps), self.connections, self.unconnected, self.source)

    def to_dict(self) -> dict:
        return {"source": self.source,
                "components": [{"name": c.name, "fmu": c.fmu, "role": c.role, "parameters": dict(c.parameters),
                                **({"step": c.step} if c.step is not None else {})}
                               for c in self.components],
                "connections": [{"from": c.src, "to": c.dst, "delayed": c.delayed, "optional": c.optional}
                                for c in self.connections],
                "unconnected": list(self.unconnected)}


@dataclass(frozen=True)
class RunSpec:
    name: str
    controller: str                 # "sliding_pd" | "pd" (our controllers, with gains) | "fmu" (a user's)
    label: str
    gains: object                   # SlidingPDGains | PDGains | None (controller = "fmu")
    style: str = "-"
    components: tuple[ComponentSpec, ...] = ()    # replacements by role (controller, plant, reference)


@dataclass(frozen=True)
class Scenario:
    path: Path
    name: str
    description: str
    start: float
    stop: float
    step: float
    algorithm: str
    decimation: int
    allow_unstable_step: bool
    vehicle: VehicleParams
    vehicle_preset: str
    vehicle_overrides: dict
    wall: Wall
    q0: tuple[float, ...]
    v0: tuple[float, ...]
    reference: Reference
    runs: tuple[RunSpec, ...]
    transient: float = 0.5
    figures: bool = True
    overrides: tuple = ()
    current: Current = Current()
    raw: dict = field(default_factory=dict, compare=False)
    system: SystemSpec | None = None     # None: the default system (systems/paper_loop.toml)
    timeout: float | None = None         # wall-clock limit of each run [s] (None: none)

    def __post_init__(self):
        if not getattr(_BUILDING, "active", False):
            raise TypeError("a Scenario is made by load_scenario, scenario_from_data or Scenario.with_overrides "
                            "(which validate it); dataclasses.replace or Scenario(...) would bypass the checks")

    def with_overrides(self, overrides: Mapping[str, Any]) -> "Scenario":
        """A new scenario with ``{"experiment.step": 1e-4, "runs.0.gains.k_d": 150.0}`` applied to this
        one's data, validated like a file (ScenarioError naming the key otherwise)."""
        data = apply_overrides_dict(self.raw, overrides)
        items = tuple(DictOverride(f"{k}={v!r}") for k, v in overrides.items())
        return scenario_from_data(data, self.path, tuple(self.overrides) + items)

    def system_of(self, run: "RunSpec") -> SystemSpec:
        """The system one run co-simulates: the scenario's (or the default) with the run's replacements."""
        return (self.system or default_system()).with_components(run.components)

    def resolved(self) -> dict:
        """The scenario as resolved (SI units), for metadata.json."""
        def prof(p):
            return {"kind": p.kind, "value": p.value, "amplitude": p.amplitude, "t0": p.t0,
                    "duration": p.duration, "period": p.period, "phase": p.phase}
        return {
            "name": self.name, "description": self.description, "file": str(self.path),
            "overrides": list(self.overrides),
            "experiment": {"start": self.start, "stop": self.stop, "step": self.step,
                           "algorithm": self.algorithm, "decimation": self.decimation,
                           "allow_unstable_step": self.allow_unstable_step,
                           **({"timeout": self.timeout} if self.timeout is not None else {})},
            "vehicle": {"preset": self.vehicle_preset, "overrides": self.vehicle_overrides,
                        "parameters": self.vehicle.to_flat()},
            "wall": {"n": self.wall.n, "d": self.wall.d, "r_c": self.wall.r_c, "P": self.wall.P,
                     "D": self.wall.D, "mode": self.wall.mode, "mu_s": self.wall.mu_s, "mu_d": self.wall.mu_d,
                     "v_eps": self.wall.v_eps, "v_stribeck": self.wall.v_stribeck, "stiffness": self.wall.k,
                     "exponent": self.wall.exponent, "restitution": self.wall.restitution},
            "current": {"velocity": self.current.velocity, "tau": self.current.tau, "sigma": self.current.sigma,
                        "seed": self.current.seed, "interval": self.current.interval},
            "initial": {"q": self.q0, "v": self.v0},
            "reference": {ch: prof(p) for ch, p in zip(CHANNELS, tuple(self.reference.q) + (self.reference.lam,))},
            "runs": [{"name": r.name, "controller": r.controller, "label": r.label, "style": r.style,
                      "gains": ({k: v for k, v in r.gains.__dict__.items()} if r.gains is not None else None),
                      "system": self.system_of(r).to_dict()} for r in self.runs],
            "outputs": {"transient": self.transient, "figures": self.figures},
        }


class DictOverride(str):
    """An override that came as a dict entry (``Scenario.with_overrides``, the API's ``overrides=``),
    recorded as ``KEY=repr(value)`` like a ``--set`` and named as a dict entry in messages."""

    __slots__ = ()

    def shown(self) -> str:
        key, _, value = self.partition("=")
        return f"overrides[{key.strip()!r}] = {value}"


def _source(item: str) -> str:
    """How the user gave an override: ``--set KEY=VALUE`` or ``overrides['KEY'] = value``."""
    return item.shown() if isinstance(item, DictOverride) else f"--set {item}"


def _blame(path: Path, overrides, key: str, problem: str) -> ScenarioError:
    """The error of ``key``, attributed to the ``--set KEY=VALUE`` that gave the value when one did
    (same key, a table above it, or a key inside it), else to the scenario file."""
    dotted = key.replace("[", ".").replace("]", "")
    for exact in (True, False):
        for item in overrides:
            k = item.partition("=")[0].strip()
            hit = (dotted == k or dotted.startswith(k + ".")) if exact else k.startswith(dotted + ".")
            if hit:
                return ScenarioError(f"{_source(item)}: {key}: {problem} (scenario {path})")
    return ScenarioError(f"{path}: {key}: {problem}")


class _Reader:
    def __init__(self, path: Path, overrides=()):
        self.path = path
        self.overrides = tuple(overrides)

    def err(self, key: str, problem: str) -> ScenarioError:
        return _blame(self.path, self.overrides, key, problem)

    def table(self, data, key, allowed, required=()):
        val = data.get(key.split(".")[-1]) if isinstance(data, dict) else None
        if val is None:
            if required:
                raise self.err(key, "missing table")
            return {}
        if not isinstance(val, dict):
            raise self.err(key, f"must be a table, got {type(val).__name__}")
        self.no_unknown(val, key, allowed)
        for r in required:
            if r not in val:
                raise self.err(f"{key}.{r}", "missing key")
        return val

    def no_unknown(self, d, key, allowed):
        bad = sorted(set(d) - set(allowed))
        if bad:
            raise self.err(f"{key}.{bad[0]}" if key else bad[0],
                           f"unknown key; allowed here: {', '.join(sorted(allowed))}")

    def number(self, d, key, where, default=None, positive=False, nonneg=False):
        if key not in d:
            if default is None:
                raise self.err(f"{where}.{key}", "missing key")
            return float(default)
        v = d[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise self.err(f"{where}.{key}", f"must be a number, got {clip(repr(v))}")
        try:
            v = float(v)
        except OverflowError:
            raise self.err(f"{where}.{key}", f"must be a finite number, got an integer of {len(str(abs(v)))} "
                                             f"digits") from None
        if not math.isfinite(v):
            raise self.err(f"{where}.{key}", f"must be finite, got {v!r}")
        if positive and not v > 0:
            raise self.err(f"{where}.{key}", f"must be > 0, got {v!r}")
        if nonneg and v < 0:
            raise self.err(f"{where}.{key}", f"must be >= 0, got {v!r}")
        return v

    def vector(self, d, key, where, n, default=None):
        if key not in d:
            if default is None:
                raise self.err(f"{where}.{key}", "missing key")
            return tuple(float(x) for x in default)
        v = d[key]
        if (not isinstance(v, list) or len(v) != n
                or any(isinstance(x, bool) or not isinstance(x, (int, float)) for x in v)):
            raise self.err(f"{where}.{key}", f"must be a list of {n} numbers, got {clip(repr(v))}")
        if not all(_finite(x) for x in v):
            raise self.err(f"{where}.{key}", f"must be finite numbers, got {clip(repr(v))}")
        return tuple(float(x) for x in v)

    def radians(self, d, key, where, n=None, default=None):
        """An angle (or n angles) under a radian key; refused beyond 2 pi (degrees given by mistake)."""
        v = self.vector(d, key, where, n, default) if n else (self.number(d, key, where, default),)
        if key in d and any(abs(x) > MAX_RADIANS for x in v):
            raise self.err(f"{where}.{key}", f"is in radians; {clip(repr(d[key]))} is beyond 2 pi, which looks "
                                             f"like degrees: use {key}_deg for degrees")
        return v if n else v[0]

    def string(self, d, key, where, default=None, choices=None):
        if key not in d:
            if default is None:
                raise self.err(f"{where}.{key}", "missing key")
            return default
        v = d[key]
        if not isinstance(v, str):
            raise self.err(f"{where}.{key}", f"must be a string, got {clip(repr(v))}")
        if choices and v not in choices:
            raise self.err(f"{where}.{key}", f"must be one of {', '.join(choices)}, got {clip(repr(v))}")
        return v


def _finite(x) -> bool:
    try:
        return math.isfinite(float(x))
    except OverflowError:   # an integer of hundreds of digits
        return False


_TOP = {"scenario", "experiment", "vehicle", "wall", "current", "initial", "reference", "runs", "outputs", "system"}
_SYSTEMS_DIR = Path(__file__).resolve().parent / "systems"


def _flat_parameters(rd: "_Reader", d, where: str, prefix: str = "") -> dict:
    """A parameters table as {variable name: value}; nested tables join with '.' (``wall = { d = 2 }`` is
    ``wall.d``), so TOML's dotted keys work unquoted."""
    if not isinstance(d, dict):
        raise rd.err(where, "must be a table of variable = value")
    out = {}
    for k, v in d.items():
        name = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flat_parameters(rd, v, where, prefix=name + "."))
        elif isinstance(v, (bool, int, float, str)):
            if isinstance(v, (int, float)) and not isinstance(v, bool) and not _finite(v):
                raise rd.err(f"{where}.{name}", f"must be finite, got {clip(repr(v))}")
            out[name] = v
        else:
            raise rd.err(f"{where}.{name}", f"must be a number, boolean or string, got {clip(repr(v))}")
    return out


def _fmu_ref(rd: "_Reader", d, where: str, base: Path) -> str:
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


def _component(rd: "_Reader", d, where: str, base: Path) -> ComponentSpec:
    if not isinstance(d, dict):
        raise rd.err(where, "must be a table like { name = \"plant\", fmu = \"my/Plant.fmu\" }")
    rd.no_unknown(d, where, {"name", "fmu", "role", "parameters", "step"})
    name = rd.string(d, "name", where)
    if not name or "." in name or not name.replace("_", "").replace("-", "").isalnum():
        raise rd.err(f"{where}.name", f"must be letters, digits, '_' or '-' (no '.'), got {name!r}")
    role = d.get("role")
    if role is not None and role not in ROLES:
        raise rd.err(f"{where}.role", f"must be one of {', '.join(ROLES)}, got {role!r}")
    params = _flat_parameters(rd, d.get("parameters", {}), f"{where}.parameters")
    step = None
    if "step" in d:
        step = rd.number(d, "step", where)
        if not step > 0.0:
            raise rd.err(f"{where}.step", f"must be > 0 s (the component's communication step), got {step!r}")
    return ComponentSpec(name, _fmu_ref(rd, d, where, base), role, dict(params), step)


def _system(rd: "_Reader", d: dict, where: str, base: Path, source: str) -> SystemSpec:
    """Parse a system table (components, connections, unconnected); names must resolve."""
    rd.no_unknown(d, where, {"components", "connections", "unconnected", "file"} if where == "system"
                  else {"components", "connections", "unconnected"})
    comps_raw = d.get("components")
    if not isinstance(comps_raw, list) or not comps_raw:
        raise rd.err(f"{where}.components", "missing: give at least one [[system.components]] table")
    comps = [_component(rd, c, f"{where}.components[{i}]", base) for i, c in enumerate(comps_raw)]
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
        p = _SYSTEMS_DIR / "paper_loop.toml"
        with open(p, "rb") as fh:
            _DEFAULT_SYSTEM.append(_system(_Reader(p), tomllib.load(fh), "", p.parent, "paper_loop"))
    return _DEFAULT_SYSTEM[0]


def _scenario_system(rd: "_Reader", data: dict, base: Path) -> SystemSpec | None:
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
        srd = _Reader(p)
        return _system(srd, sd, "", p.parent, str(p))
    return _system(rd, st, "system", base, "inline")


def apply_overrides_dict(data: dict, overrides: Mapping[str, Any], source: str = "overrides") -> dict:
    """``{"experiment.step": 1e-4, "runs.0.gains.k_d": 150.0}`` applied to a copy of scenario data (the
    same dotted keys as ``--set``; values are Python values). Validate the result with scenario_from_data."""
    import copy
    if not isinstance(overrides, Mapping):
        raise ScenarioError(f"{source}: must be a dict of dotted key -> value, got {type(overrides).__name__}")
    data = copy.deepcopy(dict(data))
    for key, value in overrides.items():
        if not isinstance(key, str) or not key:
            raise ScenarioError(f"{source}: keys must be dotted strings such as 'experiment.step', got {key!r}")
        _set_path(data, _key_parts(key), copy.deepcopy(value), f"{source} {key!r}")
    return data


def _set_path(data: dict, parts: list[str], value, label: str):
    """data[parts[0]][parts[1]]... = value (tables created as needed, list items by index); ``label`` starts
    every error message (the override's source and key)."""
    node = data
    for i, part in enumerate(parts):
        last = i == len(parts) - 1
        where = ".".join(parts[: i + 1])
        if isinstance(node, list):
            if not (part.isascii() and part.isdigit()) or int(part) >= len(node):
                raise ScenarioError(f"{label}: '{clip(where, 80)}': index {clip(repr(part), 40)} is not "
                                    f"one of 0..{len(node) - 1}")
            if last:
                node[int(part)] = value
            else:
                node = node[int(part)]
        elif isinstance(node, dict):
            if last:
                node[part] = value
            else:
                node = node.setdefault(part, {})
        else:
            raise ScenarioError(f"{label}: '{clip('.'.join(parts[:i]), 80)}' is a value, not a table")


import threading as _threading  # noqa: E402

#: set while the loader constructs a Scenario (Scenario.__post_init__ refuses construction otherwise)
_BUILDING = _threading.local()


def apply_overrides(data: dict, overrides, source: str = "--set") -> dict:
    """Apply ``KEY=VALUE`` overrides to parsed scenario data (a copy is returned).

    KEY is a dotted path (``experiment.step``, ``runs.0.gains.k_d``, ``reference.z.amplitude``); VALUE is
    a TOML value (``1e-4``, ``"jacobi"``, ``true``, ``[2.0, 0.0, 1.0]``, ``{ value = 1.5 }``). The
    result is validated like the file itself.
    """
    import copy
    data = copy.deepcopy(data)
    for item in overrides:
        key, sep, text = item.partition("=")
        key = key.strip()
        shown = clip(repr(item), 120)
        if not sep or not key:
            raise ScenarioError(f"{source} {shown}: expected KEY=VALUE, e.g. experiment.step=1e-4")
        if len(item) > _MAX_SET:
            raise ScenarioError(f"{source} {shown}: longer than {_MAX_SET} characters")
        if key.count(".") >= MAX_DEPTH:
            raise ScenarioError(f"{source} {shown}: KEY has more than {MAX_DEPTH} parts; a scenario key has a few")
        parts = _key_parts(key) if not any(c in key for c in "\n\r\x00") else []
        if not parts or not all(p.strip() for p in parts):
            raise ScenarioError(f"{source} {shown}: KEY must be a dotted path like runs.0.gains.k_d")
        try:
            parsed = tomllib.loads(f"v = {text.strip()}")
        except tomllib.TOMLDecodeError as exc:
            raise ScenarioError(f"{source} {shown}: the value is not a TOML value ({exc}); strings need "
                                f"quotes, e.g. experiment.algorithm=\"jacobi\"") from None
        except (RecursionError, ValueError) as exc:
            raise ScenarioError(f"{source} {shown}: the value is not a usable TOML value "
                                f"({'nested too deeply' if isinstance(exc, RecursionError) else exc})") from None
        if set(parsed) != {"v"}:
            raise ScenarioError(f"{source} {shown}: the value must be one TOML value; it goes on to define "
                                f"{', '.join(repr(k) for k in parsed if k != 'v')[:80]} (a second line?)")
        _set_path(data, parts, parsed["v"], f"{source} {shown}")
    return data


_MAX_SET = 100_000


def _key_parts(key: str) -> list[str]:
    """The segments of a dotted KEY, TOML's way (``vehicle.overrides."D_lin.surge"``); a vehicle
    parameter's own dots need no quotes (``vehicle.overrides.D_lin.surge``)."""
    parts = None
    try:
        node = tomllib.loads(f"{key} = 0")
        parts = []
        while isinstance(node, dict) and len(node) == 1:
            k, node = next(iter(node.items()))
            parts.append(k)
    except tomllib.TOMLDecodeError:
        pass
    if not parts:
        parts = key.split(".")
    if parts[:2] == ["vehicle", "overrides"] and len(parts) > 3:
        parts = parts[:2] + [".".join(parts[2:])]
    return parts


def load_scenario(path: str | Path, fmu_check=None, overrides=()) -> Scenario:
    """Read and validate a scenario file (with optional ``KEY=VALUE`` overrides, see
    :func:`apply_overrides`); raise ScenarioError naming file, key and problem."""
    path = Path(path)
    set_values = tuple(overrides)
    try:
        data = load_toml(path)
    except InputFileError as exc:
        raise ScenarioError(f"{clip(path, 300)}: {'scenario ' if 'not found' in str(exc) else ''}{exc}") from None
    if set_values:
        try:
            data = apply_overrides(data, set_values)
        except RecursionError:
            raise ScenarioError(f"{clip(path, 300)}: nested too deeply") from None
    return scenario_from_data(data, path, set_values)


def scenario_from_data(data: Mapping[str, Any], path: str | Path, set_values: tuple = ()) -> Scenario:
    """Validate parsed scenario data (a dict shaped like the TOML file); ``path`` names it in messages
    and is the base of relative paths (vehicle files, FMUs). Raises ScenarioError."""
    path = Path(path)
    rd = _Reader(path, set_values)
    if not isinstance(data, dict):
        raise ScenarioError(f"{path}: a scenario must be a table (dict), got {type(data).__name__}")
    rd.no_unknown(data, "", _TOP)
    sc = rd.table(data, "scenario", {"name", "description"})
    name = rd.string(sc, "name", "scenario", default=path.stem if path.suffix == ".toml" else "scenario")
    if (not name or not name.replace("_", "").replace("-", "").replace(".", "").isalnum() or name.startswith(".")
            or not name.isascii() or len(name) > MAX_NAME):
        raise rd.err("scenario.name", f"must be at most {MAX_NAME} ASCII letters, digits, '_', '-' or '.' (it "
                                      f"names the results directory), got {clip(repr(name))}")
    description = rd.string(sc, "description", "scenario", default="")
    _check_text(rd, "scenario.description", description, MAX_DESCRIPTION)

    ex = rd.table(data, "experiment", {"start", "stop", "step", "algorithm", "decimation", "record_interval",
                                       "allow_unstable_step", "timeout"}, required=("stop", "step"))
    start = rd.number(ex, "start", "experiment", default=0.0)
    stop = rd.number(ex, "stop", "experiment")
    step = rd.number(ex, "step", "experiment", positive=True)
    if not stop > start:
        raise rd.err("experiment.stop", f"must be > experiment.start ({start}), got {stop}")
    problem = grid_problem(start, stop, step)
    if problem is not None:
        raise rd.err("experiment.step", problem)
    n = whole_steps(start, stop, step)
    algorithm = rd.string(ex, "algorithm", "experiment", default="gauss-seidel", choices=_ALGORITHMS)
    if "decimation" in ex and "record_interval" in ex:
        raise rd.err("experiment.record_interval", "give either decimation (samples) or record_interval (s), "
                                                   "not both")
    if "record_interval" in ex:
        interval = rd.number(ex, "record_interval", "experiment", positive=True)
        dec = round(interval / step) if interval / step < 2 ** 62 else 0
        if dec < 1 or abs(dec * step - interval) > 1e-9 * interval:
            raise rd.err("experiment.record_interval", f"must be a whole multiple of experiment.step ({step!r} s), "
                                                       f"got {interval!r} s")
    else:
        dec = ex.get("decimation", 1)
        if isinstance(dec, bool) or not isinstance(dec, int) or dec < 1:
            raise rd.err("experiment.decimation", f"must be an integer >= 1, got {clip(repr(dec))}")
    allow = ex.get("allow_unstable_step", False)
    if not isinstance(allow, bool):
        raise rd.err("experiment.allow_unstable_step", f"must be true or false, got {allow!r}")
    timeout = rd.number(ex, "timeout", "experiment", positive=True) if "timeout" in ex else None
    rows = n // dec + 2
    if rows * 64 * 8 > MAX_RESULT_BYTES:
        raise rd.err("experiment.stop", f"{n} steps with decimation {dec} would record {rows} rows "
                                        f"(~{rows * 64 * 8 / 2**30:.1f} GiB per run); raise experiment.decimation "
                                        f"or shorten the run (limit {MAX_RESULT_BYTES / 2**30:.0f} GiB)")

    vt = rd.table(data, "vehicle", {"preset", "overrides"})
    preset = rd.string(vt, "preset", "vehicle", default="rexrov")
    if "\x00" in preset:
        raise rd.err("vehicle.preset", "must not contain a NUL character")
    if preset.endswith(".toml") and not Path(preset).is_absolute():
        preset = str(path.parent / preset)   # a vehicle file of one's own, beside the scenario
    try:
        veh = load_vehicle(preset)
    except VehicleError as exc:
        raise rd.err("vehicle.preset", str(exc)) from None
    overrides = vt.get("overrides", {})
    if not isinstance(overrides, dict):
        raise rd.err("vehicle.overrides", "must be a table of vehicle parameters")
    if overrides:
        flat = veh.to_flat()
        for k, v in overrides.items():
            if k not in flat:
                raise rd.err(f"vehicle.overrides.{clip(k, 60)}", f"unknown vehicle parameter; known: {', '.join(flat)}")
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not _finite(v):
                raise rd.err(f"vehicle.overrides.{k}", f"must be a finite number, got {clip(repr(v))}")
        try:
            by_set = [i for i in set_values if i.partition("=")[0].strip().startswith("vehicle")]
            src = (f"{', '.join(_source(i) for i in by_set)} (scenario {path}): vehicle.overrides" if by_set
                   else f"{path}: vehicle.overrides")
            veh = veh.with_flat(overrides, source=src)
        except VehicleError as exc:
            raise ScenarioError(str(exc)) from None

    wt = rd.table(data, "wall", {"normal", "offset", "contact_point", "P", "D", "mode", "mu_s", "mu_d", "v_eps",
                                 "v_stribeck", "stiffness", "exponent", "restitution"})
    defaults = Wall()
    mu_s = rd.number(wt, "mu_s", "wall", default=defaults.mu_s, nonneg=True)
    try:
        wall = Wall(n=rd.vector(wt, "normal", "wall", 3, default=(1.0, 0.0, 0.0)),
                    d=rd.number(wt, "offset", "wall", default=2.0),
                    r_c=rd.vector(wt, "contact_point", "wall", 3, default=(0.0, 0.0, 0.0)),
                    P=rd.number(wt, "P", "wall", default=9e6),
                    D=rd.number(wt, "D", "wall", default=36e3),
                    mode=rd.string(wt, "mode", "wall", default="bilateral", choices=CONTACT_MODES),
                    mu_s=mu_s, mu_d=rd.number(wt, "mu_d", "wall", default=mu_s, nonneg=True),
                    v_eps=rd.number(wt, "v_eps", "wall", default=defaults.v_eps, positive=True),
                    v_stribeck=rd.number(wt, "v_stribeck", "wall", default=defaults.v_stribeck, positive=True),
                    k=rd.number(wt, "stiffness", "wall", default=defaults.k, positive=True),
                    exponent=rd.number(wt, "exponent", "wall", default=defaults.exponent),
                    restitution=rd.number(wt, "restitution", "wall", default=defaults.restitution))
    except WallError as exc:
        raise rd.err("wall", str(exc)) from None

    ct = rd.table(data, "current", {"velocity", "tau", "sigma", "seed", "interval"})
    seed = ct.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**31:
        raise rd.err("current.seed", f"must be an integer within 0..2147483647, got {seed!r}")
    try:
        current = Current(velocity=rd.vector(ct, "velocity", "current", 3, default=(0.0, 0.0, 0.0)),
                          tau=rd.number(ct, "tau", "current", default=60.0, positive=True),
                          sigma=rd.number(ct, "sigma", "current", default=0.0, nonneg=True), seed=seed,
                          interval=rd.number(ct, "interval", "current", default=1.0, positive=True))
    except CurrentError as exc:
        raise rd.err("current", str(exc)) from None
    if current.sigma > 0.0 and start < 0.0:
        raise rd.err("experiment.start", f"must be >= 0 with a Gauss-Markov current (current.sigma > 0: its "
                                         f"knots start at t = 0), got {start!r}")

    it = rd.table(data, "initial", {"position", "attitude_deg", "attitude", "velocity"})
    pos = rd.vector(it, "position", "initial", 3, default=(2.0, 0.0, 1.0))
    if "attitude_deg" in it and "attitude" in it:
        raise rd.err("initial.attitude", "give either attitude (rad) or attitude_deg (deg), not both")
    if "attitude_deg" in it:
        att = tuple(math.radians(a) for a in rd.vector(it, "attitude_deg", "initial", 3))
        if any(abs(a) > 360.0 for a in rd.vector(it, "attitude_deg", "initial", 3)):
            raise rd.err("initial.attitude_deg", f"angles beyond 360 deg, got {clip(repr(it['attitude_deg']))}")
    else:
        att = rd.radians(it, "attitude", "initial", 3, default=(0.0, 0.0, 0.0))
    if abs(att[1]) >= PITCH_LIMIT:
        raise rd.err("initial.attitude", "pitch must be within +-89 deg (roll-pitch-yaw singularity at 90 deg)")
    v0 = rd.vector(it, "velocity", "initial", 6, default=(0.0,) * 6)
    q0 = pos + att

    rt = rd.table(data, "reference", set(CHANNELS))
    profiles = []
    for ch in CHANNELS:
        profiles.append(_profile(rd, rt.get(ch), ch, default_value=(q0[CHANNELS.index(ch)] if ch != "lambda" else 0.0)))
    reference = Reference(q=tuple(profiles[:6]), lam=profiles[6])
    th = profiles[CHANNELS.index("theta")]
    if abs(th.value) + abs(th.amplitude) >= PITCH_LIMIT:
        raise rd.err("reference.theta", "the pitch reference must stay within +-89 deg (roll-pitch-yaw "
                                        "singularity at 90 deg)")

    system = _scenario_system(rd, data, path.parent)
    for i, c in enumerate(system.components if system is not None else ()):
        if c.step is not None:
            m = step_multiple(c.step, step)
            if m is None or whole_steps(start, stop, c.step) is None:
                raise rd.err(f"system.components[{i}].step",
                             f"{c.step!r} s must be an integer multiple of experiment.step = {step!r} s that divides "
                             f"stop - start = {stop - start!r} s (docs/multirate.md)")
    sys_for_roles = system or default_system()
    runs_raw = data.get("runs")
    if not isinstance(runs_raw, list) or not runs_raw:
        raise rd.err("runs", "missing: give at least one [[runs]] table (controller = \"sliding_pd\" or \"pd\")")
    runs = []
    names = set()
    for i, r in enumerate(runs_raw):
        where = f"runs[{i}]"
        if not isinstance(r, dict):
            raise rd.err(where, "must be a table")
        rd.no_unknown(r, where, {"name", "controller", "label", "gains", "plant", "reference"})
        replace = []
        ctrl_raw = r.get("controller")
        if ctrl_raw is None and system is None:
            raise rd.err(f"{where}.controller", "missing key (\"sliding_pd\", \"pd\" or { fmu = \"my/Controller.fmu\" })")
        gains = None
        if isinstance(ctrl_raw, dict):
            ctrl = "fmu"
            replace.append(_role_component(rd, ctrl_raw, f"{where}.controller", path.parent, "controller"))
            default_name = Path(replace[-1].fmu).stem if not replace[-1].builtin else replace[-1].fmu
        elif ctrl_raw is None:
            comp = sys_for_roles.component("controller")
            ctrl = "fmu"
            default_name = f"run{i}" if comp is None else (comp.fmu if comp.builtin else Path(comp.fmu).stem)
        else:
            ctrl = rd.string(r, "controller", where, choices=tuple(CONTROLLERS))
            default_name = ctrl
            if sys_for_roles.component("controller") is None:
                raise rd.err(f"{where}.controller", "the system has no component with role \"controller\"")
            replace.append(ComponentSpec("controller", CONTROLLERS[ctrl], "controller"))
        for key in ("plant", "reference"):
            if key in r:
                replace.append(_role_component(rd, r[key], f"{where}.{key}", path.parent, key))
        for rep in replace:
            if sys_for_roles.component(rep.role) is None:
                raise rd.err(f"{where}.{rep.role}", f"the system has no component with role {rep.role!r} to replace")
        rname = rd.string(r, "name", where, default=default_name)
        if (not rname.replace("_", "").replace("-", "").isalnum() or not rname.isascii()
                or len(rname) > MAX_NAME):
            raise rd.err(f"{where}.name", f"must be at most {MAX_NAME} ASCII letters, digits, '_' or '-' (it names "
                                          f"the CSV file), got {clip(repr(rname))}")
        if rname in names:
            raise rd.err(f"{where}.name", f"duplicate run name {rname!r}")
        names.add(rname)
        label = rd.string(r, "label", where, default={"sliding_pd": "sliding PD", "pd": "PD",
                                                      "approach_push": "approach + sliding PD"}.get(ctrl, rname))
        _check_text(rd, f"{where}.label", label, MAX_LABEL)
        style = {"sliding_pd": "-", "pd": ":"}.get(ctrl, "--")   # the paper's convention (plots.py), not a key
        gt = r.get("gains", {})
        if not isinstance(gt, dict):
            raise rd.err(f"{where}.gains", "must be a table")
        if ctrl in CONTROLLERS:
            allowed = {"sliding_pd": _SLIDING_GAINS, "pd": _PD_GAINS,
                       "approach_push": _SLIDING_GAINS + SUPERVISOR_PARAMETERS}[ctrl] + ("M_hat",)
            rd.no_unknown(gt, f"{where}.gains", allowed)
            kw = {k: rd.number(gt, k, f"{where}.gains") for k in gt if k != "M_hat"}
            # M_hat: the controller's only model knowledge (diag of M_v, scales the gains); default from the
            # scenario's vehicle. A sweep over the vehicle pins it at the nominal vehicle (docs/sweeps.md).
            m_hat = rd.vector(gt, "M_hat", f"{where}.gains", 6, default=veh.M_hat())
            try:
                gains = {"sliding_pd": SlidingPDGains, "pd": PDGains,
                         "approach_push": ApproachPushGains}[ctrl](M_hat=m_hat, **kw)
                if ctrl == "approach_push":
                    from .core.supervisor import ApproachPush
                    ApproachPush(gains, wall)           # the contact threshold against the approach's push
            except GainError as exc:
                raise rd.err(f"{where}.gains", str(exc)) from None
        elif gt:
            raise rd.err(f"{where}.gains", "gains are for our controllers (sliding_pd, pd, approach_push); give a user FMU's "
                                           "values in controller.parameters")
        runs.append(RunSpec(rname, ctrl, label, gains, style, tuple(replace)))

    ot = rd.table(data, "outputs", {"transient", "figures"})
    transient = rd.number(ot, "transient", "outputs", default=min(0.5, 0.2 * (stop - start)), nonneg=True)
    figures = ot.get("figures", True)
    if not isinstance(figures, bool):
        raise rd.err("outputs.figures", f"must be true or false, got {figures!r}")

    if wall.mode == "bilateral":
        from .core.contact import contact_geometry
        phi, phid, _, _ = contact_geometry(wall, q0, v0)
        if abs(phi) > 1e-6 or abs(phid) > 1e-6:
            raise rd.err("initial.position", f"the bilateral wall (the paper's constraint, always active) needs "
                                             f"the vehicle on it: varphi(q0) = {phi:.6g} m, varphi_dot = "
                                             f"{phid:.6g} m/s; start on the wall or use wall.mode = \"unilateral\"")
    _BUILDING.active = True
    try:
        scen = Scenario(path=path, name=name, description=description, start=start, stop=stop, step=step,
                        algorithm=algorithm, decimation=dec, allow_unstable_step=allow, vehicle=veh,
                        vehicle_preset=preset, vehicle_overrides=dict(overrides), wall=wall, q0=q0, v0=v0,
                        reference=reference, runs=tuple(runs), transient=transient, figures=figures,
                        overrides=set_values, current=current, raw=data, system=system, timeout=timeout)
    finally:
        _BUILDING.active = False
    check_step(scen)
    return scen


MAX_RESULT_BYTES = 4 * 2**30
PITCH_LIMIT = math.radians(89.0)


def _profile(rd: _Reader, t, ch: str, default_value: float) -> Profile:
    where = f"reference.{ch}"
    if t is None:
        return Profile(value=default_value)
    if not isinstance(t, dict):
        raise rd.err(where, "must be a table like { kind = \"constant\", value = 1.0 }")
    base = {"kind", "t0", "duration", "period", "phase", "phase_deg"}
    vals = {"value", "amplitude"}
    allowed = base | vals | ({"value_deg", "amplitude_deg"} if ch in _ANGLES else set())
    rd.no_unknown(t, where, allowed)
    kw = {"kind": rd.string(t, "kind", where, default="constant", choices=PROFILE_KINDS)}
    for key in ("value", "amplitude", "phase"):
        deg = key + "_deg"
        if deg in t and key in t:
            raise rd.err(f"{where}.{key}", f"give either {key} or {deg}, not both")
        if deg in t:
            kw[key] = math.radians(rd.number(t, deg, where))
        elif key in t:
            angle = key == "phase" or ch in _ANGLES
            kw[key] = rd.radians(t, key, where) if angle else rd.number(t, key, where)
    if "value" not in kw:
        kw["value"] = default_value
    for key in ("t0", "duration", "period"):
        if key in t:
            kw[key] = rd.number(t, key, where)
    try:
        return Profile(**kw)
    except ReferenceError_ as exc:
        raise rd.err(where, str(exc)) from None


def _role_component(rd: _Reader, d, where: str, base: Path, role: str) -> ComponentSpec:
    """A run's replacement of the component of ``role``: { fmu = "...", parameters = { ... } }."""
    if not isinstance(d, dict):
        raise rd.err(where, f"must be a table like {{ fmu = \"my/{role.title()}.fmu\", parameters = {{ ... }} }}")
    rd.no_unknown(d, where, {"fmu", "parameters"})
    params = _flat_parameters(rd, d.get("parameters", {}), f"{where}.parameters")
    return ComponentSpec(role, _fmu_ref(rd, d, where, base), role, dict(params))


def sliding_loop(scen: Scenario, run: RunSpec):
    """(gains, vehicle or inertia, wall) of a run whose force loop is the sliding PD's, else None: a run of our
    sliding-PD controllers (its gains, the scenario's vehicle and wall), or a system whose controller is our
    SlidingPDController or ApproachPushController FMU by identity (e.g. an SSP's): the gains, M_hat and wall
    geometry it is given (its parameter values over its defaults), as the FMU's own check takes them. The
    one source of the sampled force-loop bound for every path (check_step, runner.assess, sweeps)."""
    if run.controller in SLIDING_FORCE_LOOP and run.gains is not None:
        return run.gains, scen.vehicle, scen.wall
    if run.controller != "fmu":
        return None
    comp = scen.system_of(run).component("controller")
    if comp is None or comp.builtin:
        return None
    from .contracts import builtin_model
    model = builtin_model(comp.fmu)
    if model not in ("SlidingPDController", "ApproachPushController"):
        return None
    import numpy as np

    from .core.contact import Wall
    from .core.vehicle import DOF_NAMES
    from .cosim.system import model_info
    info = model_info(comp.fmu)

    def value(name):
        if name in comp.parameters:
            return float(comp.parameters[name])
        return float(info.variables[name].start)
    gains = SlidingPDGains(M_hat=tuple(value(f"M_hat.{d}") for d in DOF_NAMES),
                           **{k: value(k) for k in _SLIDING_GAINS})
    wall = Wall(n=tuple(value(f"wall.n.{c}") for c in "xyz"), d=value("wall.d"),
                r_c=tuple(value(f"wall.r_c.{c}") for c in "xyz"), mode=scen.wall.mode)
    return gains, np.diag(gains.M_hat), wall


def force_bound(scen: Scenario, run: RunSpec):
    """The sampled force-loop bound of a sliding-PD run (see :func:`sliding_loop`; None if it has none)."""
    loop = sliding_loop(scen, run)
    if loop is None:
        return None
    gains, vehicle, wall = loop
    return force_loop_bound(gains, vehicle, wall, scen.q0, scen.algorithm)


def step_multiple(component_step: float | None, base_step: float) -> int | None:
    """component_step / base_step when it is an integer >= 1 (to 1e-9); 1 for None; else None."""
    if component_step is None:
        return 1
    m = round(component_step / base_step)
    return m if m >= 1 and abs(m * base_step - component_step) <= 1e-9 * component_step else None


def compliant_loop(scen: Scenario, run: RunSpec, G: float):
    """The sliding PD's force loop on the scenario's compliant wall, linearised at the largest force
    reference (core/stability.compliant_force_loop; docs/contact.md), or None for a rigid wall. The
    Hunt-Crossley damping is chi lambda with chi = alpha(e) / v_0: v_0 is the approach_push controller's
    contact speed, else the plant's floor for a contact that starts at rest (the most damped case)."""
    import numpy as np

    from .core.contact import V0_MIN, contact_geometry, restitution_alpha
    from .core.stability import compliant_force_loop, hunt_crossley_linearised
    w = scen.wall
    if w.mode != "compliant":
        return None
    lam0 = max(abs(scen.reference.lam.value) + abs(scen.reference.lam.amplitude), 1.0)
    v0 = run.gains.v_contact if run.controller == "approach_push" else V0_MIN
    k_lin, c = hunt_crossley_linearised(w.k, w.exponent, restitution_alpha(w.restitution) / max(v0, V0_MIN), lam0)
    _, _, a, _ = contact_geometry(w, scen.q0, (0.0,) * 6)
    a = np.array(a)
    m = float(1.0 / (a @ np.linalg.solve(scen.vehicle.M_v(), a)))
    d_h = float(sum(ai * ai * abs(d) for ai, d in zip(a[:3], scen.vehicle.damping_linear[:3])))
    return compliant_force_loop(G, m, k_lin, c, d_h), lam0


def check_step(scen: Scenario):
    """Refuse a step that breaks the sampled force-loop bound, or a compliant wall on which the sliding
    PD's force loop is unstable, unless allow_unstable_step = true."""
    for r in scen.runs:
        b = force_bound(scen, r) if scen.wall.mode != "none" else None
        if b is None:
            continue
        cl = compliant_loop(scen, r, b.G) if r.gains is not None else None
        if cl is not None and not cl[0].stable and not scen.allow_unstable_step:
            L, lam0 = cl
            raise _blame(scen.path, scen.overrides, "wall.stiffness",
                         f"run '{r.name}': the sliding PD's force loop on this compliant wall is unstable at "
                         f"lambda = {lam0:.6g} N (linearised: stiffness {L.k:.4g} N/m, damping {L.c:.4g} N s/m, "
                         f"effective mass {L.m:.5g} kg, loop gain {L.G:.6g} 1/s: Routh margin {L.margin:.3g} < 1, "
                         f"growth {max(x.real for x in L.roots):.4g} 1/s; docs/contact.md); use wall.mode = "
                         f"\"unilateral\" (the stabilised rigid constraint), a softer or more damped wall, or set "
                         f"experiment.allow_unstable_step = true to study it")
        loop = realistic_force_loop(scen, r, b.G)
        if loop is not None:
            # a system with the controller at its own step and/or thrusters and sensors: the generalised
            # bound (docs/force_loop_bound.md, "Generalised"); the controller FMU warns with the same text
            if not loop.stable and not scen.allow_unstable_step:
                raise _blame(scen.path, scen.overrides, "experiment.step",
                             f"run '{r.name}': {loop.describe()}; lower the gains or set "
                             f"experiment.allow_unstable_step = true to study it")
            continue
        if scen.step >= b.h_max and not scen.allow_unstable_step:
            raise _blame(scen.path, scen.overrides, "experiment.step",
                         f"{b.message(scen.step)} for run '{r.name}'; choose step < {b.h_max:.6g} s or set "
                         f"experiment.allow_unstable_step = true to study the instability")


def force_loop_inputs(scen: Scenario, run: RunSpec) -> dict | None:
    """What the generalised force loop of a run's system takes besides G and the base step: the controller's
    steps per sample ``n_c``, the thruster ``lag`` (s), the force sensor's steps per sample ``n_s`` and its
    ``delay`` (samples); None for the paper loop (the controller at the base step, no Thrusters or Sensors
    component: the closed-form bound applies)."""
    system = scen.system_of(run) if hasattr(scen, "system_of") else scen.system
    if system is None:
        return None
    ctrl = system.component("controller")
    thr = [c for c in system.components if c.fmu == "Thrusters"]
    sen = [c for c in system.components if c.fmu == "Sensors"]
    n_c = step_multiple(ctrl.step, scen.step) if ctrl is not None else 1
    if n_c == 1 and not thr and not sen:
        return None
    lag = 0.0
    for c in thr:
        Ts = [float(v) for k, v in c.parameters.items() if k.startswith("thruster") and k.endswith(".T")]
        lag = max(Ts) if Ts else 0.05          # the Thrusters FMU's default (RexROV, uuv_simulator)
    n_s, delay = 1, 0
    for c in sen:
        n_s = step_multiple(float(c.parameters.get("force.period", 0.01)) or None, scen.step) or 1
        delay = int(c.parameters.get("force.delay", 0))
    return {"n_c": n_c or 1, "lag": lag, "n_s": max(n_s, 1), "delay": delay}


def realistic_force_loop(scen: Scenario, run: RunSpec, G: float):
    """The generalised sampled force loop of a run whose system has the controller at its own step, a
    Thrusters or a Sensors component (None for the paper loop: the closed-form bound applies)."""
    from .core.stability import sampled_force_loop
    inp = force_loop_inputs(scen, run)
    if inp is None:
        return None
    return sampled_force_loop(G, scen.step, n_c=inp["n_c"], lag=inp["lag"], n_s=inp["n_s"],
                              sensor_delay=inp["delay"], extra_delay=1 if scen.algorithm == "jacobi" else 0)
