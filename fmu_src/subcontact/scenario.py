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

from .core.contact import CONTACT_MODES, Wall, WallError
from .core.control import GainError, PDGains, SlidingPDGains
from .core.reference import PROFILE_KINDS, Profile, Reference, ReferenceError_
from .core.stability import force_loop_bound
from .core.vehicle import VehicleError, VehicleParams, load_vehicle
from .timegrid import whole_steps

__all__ = ["Scenario", "RunSpec", "ScenarioError", "load_scenario", "CONTROLLERS"]

CONTROLLERS = {"sliding_pd": "SlidingPDController", "pd": "PDController"}
_SLIDING_GAINS = ("alpha", "beta", "gamma1", "gamma2", "k_d", "sigma", "eta", "mu")
_PD_GAINS = ("k_p", "k_d", "sigma", "alpha")
CHANNELS = ("x", "y", "z", "phi", "theta", "psi", "lambda")
_ANGLES = ("phi", "theta", "psi")
_ALGORITHMS = ("gauss-seidel", "jacobi")


class ScenarioError(ValueError):
    """Invalid scenario: the message names the file, key and problem."""


@dataclass(frozen=True)
class RunSpec:
    name: str
    controller: str                 # "sliding_pd" | "pd"
    label: str
    gains: object                   # SlidingPDGains | PDGains
    style: str = "-"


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
    raw: dict = field(default_factory=dict, compare=False)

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
                           "allow_unstable_step": self.allow_unstable_step},
            "vehicle": {"preset": self.vehicle_preset, "overrides": self.vehicle_overrides,
                        "parameters": self.vehicle.to_flat()},
            "wall": {"n": self.wall.n, "d": self.wall.d, "r_c": self.wall.r_c, "P": self.wall.P,
                     "D": self.wall.D, "mode": self.wall.mode},
            "initial": {"q": self.q0, "v": self.v0},
            "reference": {ch: prof(p) for ch, p in zip(CHANNELS, tuple(self.reference.q) + (self.reference.lam,))},
            "runs": [{"name": r.name, "controller": r.controller, "label": r.label,
                      "gains": {k: v for k, v in r.gains.__dict__.items()}} for r in self.runs],
            "outputs": {"transient": self.transient, "figures": self.figures},
        }


def _blame(path: Path, overrides, key: str, problem: str) -> ScenarioError:
    """The error of ``key``, attributed to the ``--set KEY=VALUE`` that gave the value when one did
    (same key, a table above it, or a key inside it), else to the scenario file."""
    dotted = key.replace("[", ".").replace("]", "")
    for exact in (True, False):
        for item in overrides:
            k = item.partition("=")[0].strip()
            hit = (dotted == k or dotted.startswith(k + ".")) if exact else k.startswith(dotted + ".")
            if hit:
                return ScenarioError(f"--set {item}: {key}: {problem} (scenario {path})")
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
            raise self.err(f"{where}.{key}", f"must be a number, got {v!r}")
        v = float(v)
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
            raise self.err(f"{where}.{key}", f"must be a list of {n} numbers, got {v!r}")
        if not all(math.isfinite(float(x)) for x in v):
            raise self.err(f"{where}.{key}", f"must be finite numbers, got {v!r}")
        return tuple(float(x) for x in v)

    def string(self, d, key, where, default=None, choices=None):
        if key not in d:
            if default is None:
                raise self.err(f"{where}.{key}", "missing key")
            return default
        v = d[key]
        if not isinstance(v, str):
            raise self.err(f"{where}.{key}", f"must be a string, got {v!r}")
        if choices and v not in choices:
            raise self.err(f"{where}.{key}", f"must be one of {', '.join(choices)}, got {v!r}")
        return v


_TOP = {"scenario", "experiment", "vehicle", "wall", "initial", "reference", "runs", "outputs"}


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
        if not sep or not key:
            raise ScenarioError(f"{source} {item!r}: expected KEY=VALUE, e.g. experiment.step=1e-4")
        try:
            value = tomllib.loads(f"v = {text.strip()}")["v"]
        except tomllib.TOMLDecodeError as exc:
            raise ScenarioError(f"{source} {item!r}: the value is not a TOML value ({exc}); strings need "
                                f"quotes, e.g. experiment.algorithm=\"jacobi\"") from None
        node = data
        parts = _key_parts(key)
        for i, part in enumerate(parts):
            last = i == len(parts) - 1
            where = ".".join(parts[: i + 1])
            if isinstance(node, list):
                if not part.isdigit() or int(part) >= len(node):
                    raise ScenarioError(f"{source} {item!r}: '{where}': index {part!r} is not one of 0..{len(node) - 1}")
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
                raise ScenarioError(f"{source} {item!r}: '{'.'.join(parts[:i])}' is a value, not a table")
    return data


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
    rd = _Reader(path, set_values)
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError:
        raise ScenarioError(f"{path}: scenario file not found") from None
    except IsADirectoryError:
        raise ScenarioError(f"{path}: is a directory, not a scenario file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: not valid TOML: {exc}") from None
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{path}: not a UTF-8 text file ({exc.reason} at byte {exc.start})") from None
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read: {exc.strerror}") from None
    if set_values:
        data = apply_overrides(data, set_values)
    rd.no_unknown(data, "", _TOP)
    sc = rd.table(data, "scenario", {"name", "description"})
    name = rd.string(sc, "name", "scenario", default=path.stem)
    if not name or not name.replace("_", "").replace("-", "").replace(".", "").isalnum() or name.startswith("."):
        raise rd.err("scenario.name", f"must be letters, digits, '_', '-' or '.' (it names the results "
                                      f"directory), got {name!r}")
    description = rd.string(sc, "description", "scenario", default="")

    ex = rd.table(data, "experiment", {"start", "stop", "step", "algorithm", "decimation", "allow_unstable_step"},
                  required=("stop", "step"))
    start = rd.number(ex, "start", "experiment", default=0.0)
    stop = rd.number(ex, "stop", "experiment")
    step = rd.number(ex, "step", "experiment", positive=True)
    if not stop > start:
        raise rd.err("experiment.stop", f"must be > experiment.start ({start}), got {stop}")
    n = whole_steps(start, stop, step)
    if n is None:
        raise rd.err("experiment.step", f"(stop - start) = {stop - start} s is not a whole number of steps of {step} s")
    algorithm = rd.string(ex, "algorithm", "experiment", default="gauss-seidel", choices=_ALGORITHMS)
    dec = ex.get("decimation", 1)
    if isinstance(dec, bool) or not isinstance(dec, int) or dec < 1:
        raise rd.err("experiment.decimation", f"must be an integer >= 1, got {dec!r}")
    allow = ex.get("allow_unstable_step", False)
    if not isinstance(allow, bool):
        raise rd.err("experiment.allow_unstable_step", f"must be true or false, got {allow!r}")
    rows = n // dec + 1
    if rows * 64 * 8 > MAX_RESULT_BYTES:
        raise rd.err("experiment.stop", f"{n} steps with decimation {dec} would record {rows} rows "
                                        f"(~{rows * 64 * 8 / 2**30:.1f} GiB per run); raise experiment.decimation "
                                        f"or shorten the run (limit {MAX_RESULT_BYTES / 2**30:.0f} GiB)")

    vt = rd.table(data, "vehicle", {"preset", "overrides"})
    preset = rd.string(vt, "preset", "vehicle", default="rexrov")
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
                raise rd.err(f"vehicle.overrides.{k}", f"unknown vehicle parameter; known: {', '.join(flat)}")
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise rd.err(f"vehicle.overrides.{k}", f"must be a number, got {v!r}")
        try:
            by_set = [i for i in set_values if i.partition("=")[0].strip().startswith("vehicle")]
            src = (f"--set {', '.join(by_set)} (scenario {path}): vehicle.overrides" if by_set
                   else f"{path}: vehicle.overrides")
            veh = veh.with_flat(overrides, source=src)
        except VehicleError as exc:
            raise ScenarioError(str(exc)) from None

    wt = rd.table(data, "wall", {"normal", "offset", "contact_point", "P", "D", "mode"})
    try:
        wall = Wall(n=rd.vector(wt, "normal", "wall", 3, default=(1.0, 0.0, 0.0)),
                    d=rd.number(wt, "offset", "wall", default=2.0),
                    r_c=rd.vector(wt, "contact_point", "wall", 3, default=(0.0, 0.0, 0.0)),
                    P=rd.number(wt, "P", "wall", default=9e6),
                    D=rd.number(wt, "D", "wall", default=36e3),
                    mode=rd.string(wt, "mode", "wall", default="bilateral", choices=CONTACT_MODES))
    except WallError as exc:
        raise rd.err("wall", str(exc)) from None

    it = rd.table(data, "initial", {"position", "attitude_deg", "attitude", "velocity"})
    pos = rd.vector(it, "position", "initial", 3, default=(2.0, 0.0, 1.0))
    if "attitude_deg" in it and "attitude" in it:
        raise rd.err("initial.attitude", "give either attitude (rad) or attitude_deg (deg), not both")
    if "attitude_deg" in it:
        att = tuple(math.radians(a) for a in rd.vector(it, "attitude_deg", "initial", 3))
    else:
        att = rd.vector(it, "attitude", "initial", 3, default=(0.0, 0.0, 0.0))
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

    runs_raw = data.get("runs")
    if not isinstance(runs_raw, list) or not runs_raw:
        raise rd.err("runs", "missing: give at least one [[runs]] table (controller = \"sliding_pd\" or \"pd\")")
    runs = []
    names = set()
    for i, r in enumerate(runs_raw):
        where = f"runs[{i}]"
        if not isinstance(r, dict):
            raise rd.err(where, "must be a table")
        rd.no_unknown(r, where, {"name", "controller", "label", "gains", "style"})
        ctrl = rd.string(r, "controller", where, choices=tuple(CONTROLLERS))
        rname = rd.string(r, "name", where, default=ctrl)
        if not rname.replace("_", "").replace("-", "").isalnum():
            raise rd.err(f"{where}.name", f"must be letters, digits, '_' or '-', got {rname!r}")
        if rname in names:
            raise rd.err(f"{where}.name", f"duplicate run name {rname!r}")
        names.add(rname)
        label = rd.string(r, "label", where, default={"sliding_pd": "sliding PD", "pd": "PD"}[ctrl])
        style = rd.string(r, "style", where, default={"sliding_pd": "-", "pd": ":"}[ctrl])
        gt = r.get("gains", {})
        if not isinstance(gt, dict):
            raise rd.err(f"{where}.gains", "must be a table")
        allowed = (_SLIDING_GAINS if ctrl == "sliding_pd" else _PD_GAINS) + ("M_hat",)
        rd.no_unknown(gt, f"{where}.gains", allowed)
        kw = {k: rd.number(gt, k, f"{where}.gains") for k in gt if k != "M_hat"}
        # M_hat: the controller's only model knowledge (diag of M_v, scales the gains); default from the
        # scenario's vehicle. A sweep over the vehicle pins it at the nominal vehicle (docs/sweeps.md).
        m_hat = rd.vector(gt, "M_hat", f"{where}.gains", 6, default=veh.M_hat())
        try:
            gains = (SlidingPDGains if ctrl == "sliding_pd" else PDGains)(M_hat=m_hat, **kw)
        except GainError as exc:
            raise rd.err(f"{where}.gains", str(exc)) from None
        runs.append(RunSpec(rname, ctrl, label, gains, style))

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
    scen = Scenario(path=path, name=name, description=description, start=start, stop=stop, step=step,
                    algorithm=algorithm, decimation=dec, allow_unstable_step=allow, vehicle=veh,
                    vehicle_preset=preset, vehicle_overrides=dict(overrides), wall=wall, q0=q0, v0=v0,
                    reference=reference, runs=tuple(runs), transient=transient, figures=figures,
                    overrides=set_values, raw=data)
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
            kw[key] = rd.number(t, key, where)
    if "value" not in kw:
        kw["value"] = default_value
    for key in ("t0", "duration", "period"):
        if key in t:
            kw[key] = rd.number(t, key, where)
    try:
        return Profile(**kw)
    except ReferenceError_ as exc:
        raise rd.err(where, str(exc)) from None


def force_bound(scen: Scenario, run: RunSpec):
    return force_loop_bound(run.gains, scen.vehicle, scen.wall, scen.q0, scen.algorithm)


def check_step(scen: Scenario):
    """Refuse a step that breaks the sampled force-loop bound, unless allow_unstable_step = true."""
    for r in scen.runs:
        if r.controller != "sliding_pd" or scen.wall.mode == "none":
            continue
        b = force_bound(scen, r)
        if scen.step >= b.h_max and not scen.allow_unstable_step:
            raise _blame(scen.path, scen.overrides, "experiment.step",
                         f"{b.message(scen.step)} for run '{r.name}'; choose step < {b.h_max:.6g} s or set "
                         f"experiment.allow_unstable_step = true to study the instability")
