"""Reading a scenario: a file (or parsed data) with its overrides in, a validated :class:`Scenario` out.

Each table of the file is one section of the reader (:class:`subcontact.reader.Reader`): a problem in
one does not hide the problems of the others, and every problem is reported at once (one line each).
A section that needs another's values (the runs need the vehicle, the wall and the system) is read only
when those were read without a problem, so one mistake is reported once.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ..core.contact import CONTACT_MODES, SURFACES, Wall, WallError
from ..core.control import GainError, PDGains, SlidingPDGains
from ..core.current import Current, CurrentError
from ..core.reference import PROFILE_KINDS, Profile, ProfileError, Reference
from ..core.supervisor import SUPERVISOR_PARAMETERS, ApproachPushGains
from ..core.textfile import InputFileError, clip, load_toml
from ..core.vehicle import VehicleError, load_vehicle
from ..reader import Reader, finite, override_source
from ..timegrid import grid_problem, whole_steps
from .model import (
    ALGORITHMS,
    ANGLES,
    BUILDING,
    CHANNELS,
    CONTROLLERS,
    MAX_DESCRIPTION,
    MAX_LABEL,
    MAX_NAME,
    MAX_RESULT_BYTES,
    PD_GAINS,
    PITCH_LIMIT,
    SLIDING_GAINS,
    ComponentSpec,
    DictOverride,
    RunSpec,
    Scenario,
    ScenarioError,
)
from .overrides import apply_overrides
from .stability import check_step
from .systems import default_system, role_component, scenario_system

__all__ = ["load_scenario", "scenario_from_data", "check_text"]

_TOP = {"scenario", "experiment", "vehicle", "wall", "current", "initial", "reference", "runs", "outputs", "system"}


def load_scenario(path: str | Path, fmu_check=None, overrides=()) -> Scenario:
    """Read and validate a scenario file (with optional ``KEY=VALUE`` overrides, see
    :func:`apply_overrides`); raise ScenarioError listing every problem (file, key, problem)."""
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
    and is the base of relative paths (vehicle files, FMUs). Raises ScenarioError listing every problem."""
    path = Path(path)
    rd = Reader(path, set_values, error=ScenarioError)
    if not isinstance(data, dict):
        raise ScenarioError(f"{path}: a scenario must be a table (dict), got {type(data).__name__}")
    rd.section(rd.no_unknown, data, "", _TOP)
    meta = rd.section(_meta, rd, data, path)
    ex = rd.section(_experiment, rd, data)
    veh = rd.section(_vehicle, rd, data, path, set_values)
    wall = rd.section(_wall, rd, data)
    current = rd.section(_current, rd, data, ex["start"] if ex else None)
    initial = rd.section(_initial, rd, data)
    reference = _reference(rd, data, initial[0]) if initial else None
    system = rd.section(_system, rd, data, path, ex)
    runs = _runs(rd, data, path, system[0], veh[0] if veh else None, wall) if system else None
    outputs = rd.section(_outputs, rd, data, ex)
    if wall is not None and initial is not None:
        rd.section(_on_the_wall, rd, wall, *initial)
    rd.done()
    # a section returns None only when it recorded a problem, and done() raised then
    assert (meta is not None and ex is not None and veh is not None and wall is not None and current is not None
            and initial is not None and reference is not None and system is not None and runs is not None
            and outputs is not None)
    BUILDING.active = True
    try:
        scen = Scenario(path=path, name=meta[0], description=meta[1], **ex, vehicle=veh[0], vehicle_preset=veh[1],
                        vehicle_overrides=dict(veh[2]), wall=wall, q0=initial[0], v0=initial[1],
                        reference=reference, runs=tuple(runs), transient=outputs[0], figures=outputs[1],
                        overrides=set_values, current=current, raw=data, system=system[0])
    finally:
        BUILDING.active = False
    check_step(scen)
    return scen


def check_text(rd: Reader, key: str, text: str, limit: int) -> None:
    """A text that ends up in figures and tables: bounded length, no NUL (its mathtext, when it has a
    '$', is checked where figures are made: :func:`subcontact.scenario.texts.check_figure_texts`)."""
    if len(text) > limit:
        raise rd.err(key, f"at most {limit} characters, got {len(text)}")
    if "\x00" in text:
        raise rd.err(key, "must not contain a NUL character")


def _meta(rd: Reader, data: dict, path: Path) -> tuple[str, str]:
    sc = rd.table(data, "scenario", {"name", "description"})
    name = rd.string(sc, "name", "scenario", default=path.stem if path.suffix == ".toml" else "scenario")
    if (not name or not name.replace("_", "").replace("-", "").replace(".", "").isalnum() or name.startswith(".")
            or not name.isascii() or len(name) > MAX_NAME):
        raise rd.err("scenario.name", f"must be at most {MAX_NAME} ASCII letters, digits, '_', '-' or '.' (it "
                                      f"names the results directory), got {clip(repr(name))}")
    description = rd.string(sc, "description", "scenario", default="")
    check_text(rd, "scenario.description", description, MAX_DESCRIPTION)
    return name, description


def _experiment(rd: Reader, data: dict) -> dict:
    """The experiment's fields of a Scenario (start, stop, step, algorithm, decimation, ...)."""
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
    assert n is not None                # whole_steps is None only on a grid problem
    algorithm = rd.string(ex, "algorithm", "experiment", default="gauss-seidel", choices=ALGORITHMS)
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
    allow = rd.boolean(ex, "allow_unstable_step", "experiment")
    timeout = rd.number(ex, "timeout", "experiment", positive=True) if "timeout" in ex else None
    rows = n // dec + 2
    if rows * 64 * 8 > MAX_RESULT_BYTES:
        raise rd.err("experiment.stop", f"{n} steps with decimation {dec} would record {rows} rows "
                                        f"(~{rows * 64 * 8 / 2**30:.1f} GiB per run); raise experiment.decimation "
                                        f"or shorten the run (limit {MAX_RESULT_BYTES / 2**30:.0f} GiB)")
    return {"start": start, "stop": stop, "step": step, "algorithm": algorithm, "decimation": dec,
            "allow_unstable_step": allow, "timeout": timeout}


def _vehicle(rd: Reader, data: dict, path: Path, set_values: tuple):
    """(vehicle parameters, preset, overrides) of the [vehicle] table."""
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
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not finite(v):
                raise rd.err(f"vehicle.overrides.{k}", f"must be a finite number, got {clip(repr(v))}")
        try:
            by_set = [i for i in set_values if i.partition("=")[0].strip().startswith("vehicle")]
            src = (f"{', '.join(override_source(i) for i in by_set)} (scenario {path}): vehicle.overrides" if by_set
                   else f"{path}: vehicle.overrides")
            veh = veh.with_flat(overrides, source=src)
        except VehicleError as exc:
            raise ScenarioError(str(exc)) from None
    return veh, preset, overrides


def _wall(rd: Reader, data: dict) -> Wall:
    wt = rd.table(data, "wall", {"normal", "offset", "contact_point", "P", "D", "mode", "mu_s", "mu_d", "v_eps",
                                 "v_stribeck", "stiffness", "exponent", "restitution", "surface", "center", "axis",
                                 "radius", "semi_axes"})
    defaults = Wall()
    mu_s = rd.number(wt, "mu_s", "wall", default=defaults.mu_s, nonneg=True)
    if "semi_axes" in wt and wt.get("surface", "plane") != "hull":
        raise rd.err("wall.semi_axes", f"only a hull (surface = \"hull\") has semi-axes; the surface is "
                                       f"{clip(repr(wt.get('surface', 'plane')))}")
    try:
        return Wall(n=rd.vector3(wt, "normal", "wall", default=(1.0, 0.0, 0.0)),
                    d=rd.number(wt, "offset", "wall", default=2.0),
                    r_c=rd.vector3(wt, "contact_point", "wall", default=(0.0, 0.0, 0.0)),
                    P=rd.number(wt, "P", "wall", default=9e6),
                    D=rd.number(wt, "D", "wall", default=36e3),
                    mode=rd.string(wt, "mode", "wall", default="bilateral", choices=CONTACT_MODES),
                    mu_s=mu_s, mu_d=rd.number(wt, "mu_d", "wall", default=mu_s, nonneg=True),
                    v_eps=rd.number(wt, "v_eps", "wall", default=defaults.v_eps, positive=True),
                    v_stribeck=rd.number(wt, "v_stribeck", "wall", default=defaults.v_stribeck, positive=True),
                    k=rd.number(wt, "stiffness", "wall", default=defaults.k, positive=True),
                    exponent=rd.number(wt, "exponent", "wall", default=defaults.exponent),
                    restitution=rd.number(wt, "restitution", "wall", default=defaults.restitution),
                    surface=rd.string(wt, "surface", "wall", default="plane", choices=SURFACES),
                    center=rd.vector3(wt, "center", "wall", default=defaults.center),
                    axis=rd.vector3(wt, "axis", "wall", default=defaults.axis),
                    radius=rd.number(wt, "radius", "wall", default=defaults.radius, positive=True),
                    semi_axes=rd.vector3(wt, "semi_axes", "wall", default=defaults.semi_axes))
    except WallError as exc:
        raise rd.err("wall", str(exc)) from None


def _current(rd: Reader, data: dict, start: float | None) -> Current:
    ct = rd.table(data, "current", {"velocity", "tau", "sigma", "seed", "interval"})
    seed = ct.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**31:
        raise rd.err("current.seed", f"must be an integer within 0..2147483647, got {clip(repr(seed))}")
    try:
        current = Current(velocity=rd.vector3(ct, "velocity", "current", default=(0.0, 0.0, 0.0)),
                          tau=rd.number(ct, "tau", "current", default=60.0, positive=True),
                          sigma=rd.number(ct, "sigma", "current", default=0.0, nonneg=True), seed=seed,
                          interval=rd.number(ct, "interval", "current", default=1.0, positive=True))
    except CurrentError as exc:
        raise rd.err("current", str(exc)) from None
    if current.sigma > 0.0 and start is not None and start < 0.0:
        raise rd.err("experiment.start", f"must be >= 0 with a Gauss-Markov current (current.sigma > 0: its "
                                         f"knots start at t = 0), got {start!r}")
    return current


def _initial(rd: Reader, data: dict) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """(q0, v0) of the [initial] table."""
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
    return pos + att, v0


def _reference(rd: Reader, data: dict, q0) -> Reference | None:
    """The [reference] table: each channel's profile is a section of its own."""
    rt = rd.section(rd.table, data, "reference", set(CHANNELS))
    if rt is None:
        return None
    sections = [rd.section(_profile, rd, rt.get(ch), ch, q0[CHANNELS.index(ch)] if ch != "lambda" else 0.0)
                for ch in CHANNELS]
    profiles = [p for p in sections if p is not None]
    if len(profiles) < len(sections):
        return None
    th = profiles[CHANNELS.index("theta")]
    if abs(th.value) + abs(th.amplitude) >= PITCH_LIMIT:
        rd.add(rd.err("reference.theta", "the pitch reference must stay within +-89 deg (roll-pitch-yaw "
                                         "singularity at 90 deg)"))
        return None
    return Reference(q=tuple(profiles[:6]), lam=profiles[6])


def _profile(rd: Reader, t, ch: str, default_value: float) -> Profile:
    where = f"reference.{ch}"
    if t is None:
        return Profile(value=default_value)
    if not isinstance(t, dict):
        raise rd.err(where, "must be a table like { kind = \"constant\", value = 1.0 }")
    base = {"kind", "t0", "duration", "period", "phase", "phase_deg"}
    vals = {"value", "amplitude"}
    allowed = base | vals | ({"value_deg", "amplitude_deg"} if ch in ANGLES else set())
    rd.no_unknown(t, where, allowed)
    kw: dict[str, Any] = {"kind": rd.string(t, "kind", where, default="constant", choices=PROFILE_KINDS)}
    for key in ("value", "amplitude", "phase"):
        deg = key + "_deg"
        if deg in t and key in t:
            raise rd.err(f"{where}.{key}", f"give either {key} or {deg}, not both")
        if deg in t:
            kw[key] = math.radians(rd.number(t, deg, where))
        elif key in t:
            angle = key == "phase" or ch in ANGLES
            kw[key] = rd.radians(t, key, where) if angle else rd.number(t, key, where)
    if "value" not in kw:
        kw["value"] = default_value
    for key in ("t0", "duration", "period"):
        if key in t:
            kw[key] = rd.number(t, key, where)
    try:
        return Profile(**kw)
    except ProfileError as exc:
        raise rd.err(where, str(exc)) from None


def _system(rd: Reader, data: dict, path: Path, ex: dict | None) -> tuple:
    """(the [system] of the scenario, or None for the default), its components' steps checked against
    the experiment's (when that was read)."""
    system = scenario_system(rd, data, path.parent)
    if system is None or ex is None:
        return (system,)
    for i, c in enumerate(system.components):
        if c.step is not None:
            from .stability import step_multiple
            start, stop, step = ex["start"], ex["stop"], ex["step"]
            m = step_multiple(c.step, step)
            if m is None or whole_steps(start, stop, c.step) is None:
                raise rd.err(f"system.components[{i}].step",
                             f"{c.step!r} s must be an integer multiple of experiment.step = {step!r} s that divides "
                             f"stop - start = {stop - start!r} s (docs/multirate.md)")
    return (system,)


def _runs(rd: Reader, data: dict, path: Path, system, veh, wall) -> list[RunSpec] | None:
    """The [[runs]]: each run is a section of its own; None when one of them has a problem. ``veh`` and
    ``wall`` are None when they have a problem: what depends on them is then not checked."""
    runs_raw = data.get("runs")
    if not isinstance(runs_raw, list) or not runs_raw:
        rd.add(rd.err("runs", "missing: give at least one [[runs]] table (controller = \"sliding_pd\" or \"pd\")"))
        return None
    names: set[str] = set()
    sections = [rd.section(_run, rd, r, i, path, system, veh, wall, names) for i, r in enumerate(runs_raw)]
    runs = [r for r in sections if r is not None]
    return runs if len(runs) == len(sections) else None


def _run_controller(rd: Reader, r: dict, i: int, path: Path, system, replace: list):
    """(controller kind, default run name) of a run; the replacement of its controller appended to ``replace``."""
    where = f"runs[{i}]"
    sys_for_roles = system or default_system()
    ctrl_raw = r.get("controller")
    if ctrl_raw is None and system is None:
        raise rd.err(f"{where}.controller", "missing key (\"sliding_pd\", \"pd\" or { fmu = \"my/Controller.fmu\" })")
    if isinstance(ctrl_raw, dict):
        replace.append(role_component(rd, ctrl_raw, f"{where}.controller", path.parent, "controller"))
        return "fmu", (Path(replace[-1].fmu).stem if not replace[-1].builtin else replace[-1].fmu)
    if ctrl_raw is None:
        comp = sys_for_roles.component("controller")
        return "fmu", (f"run{i}" if comp is None else (comp.fmu if comp.builtin else Path(comp.fmu).stem))
    ctrl = rd.string(r, "controller", where, choices=tuple(CONTROLLERS))
    if sys_for_roles.component("controller") is None:
        raise rd.err(f"{where}.controller", "the system has no component with role \"controller\"")
    replace.append(ComponentSpec("controller", CONTROLLERS[ctrl], "controller"))
    return ctrl, ctrl


def _run(rd: Reader, r, i: int, path: Path, system, veh, wall, names: set) -> RunSpec:
    where = f"runs[{i}]"
    if not isinstance(r, dict):
        raise rd.err(where, "must be a table")
    rd.no_unknown(r, where, {"name", "controller", "label", "gains", "plant", "reference"})
    replace: list[ComponentSpec] = []
    ctrl, default_name = _run_controller(rd, r, i, path, system, replace)
    sys_for_roles = system or default_system()
    for key in ("plant", "reference"):
        if key in r:
            replace.append(role_component(rd, r[key], f"{where}.{key}", path.parent, key))
    for rep in replace:
        assert rep.role is not None         # a replacement has the role it replaces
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
    check_text(rd, f"{where}.label", label, MAX_LABEL)
    style = {"sliding_pd": "-", "pd": ":"}.get(ctrl, "--")   # the paper's convention (plots.py), not a key
    gains = _gains(rd, r, where, ctrl, veh, wall)
    return RunSpec(rname, ctrl, label, gains, style, tuple(replace))


def _gains(rd: Reader, r: dict, where: str, ctrl: str, veh, wall):
    """The gains of one of our controllers (None for a user's controller FMU)."""
    gt = r.get("gains", {})
    if not isinstance(gt, dict):
        raise rd.err(f"{where}.gains", "must be a table")
    if ctrl not in CONTROLLERS:
        if gt:
            raise rd.err(f"{where}.gains", "gains are for our controllers (sliding_pd, pd, approach_push); give a "
                                           "user FMU's values in controller.parameters")
        return None
    allowed = {"sliding_pd": SLIDING_GAINS, "pd": PD_GAINS,
               "approach_push": SLIDING_GAINS + SUPERVISOR_PARAMETERS}[ctrl] + ("M_hat",)
    rd.no_unknown(gt, f"{where}.gains", allowed)
    kw = {k: rd.number(gt, k, f"{where}.gains") for k in gt if k != "M_hat"}
    if veh is None and "M_hat" not in gt:
        return None             # the default M_hat is the vehicle's, which has a problem (reported)
    # M_hat: the controller's only model knowledge (diag of M_v, scales the gains); default from the
    # scenario's vehicle. A sweep over the vehicle pins it at the nominal vehicle (docs/sweeps.md).
    m_hat = rd.vector(gt, "M_hat", f"{where}.gains", 6, default=veh.M_hat() if veh is not None else None)
    try:
        gains = {"sliding_pd": SlidingPDGains, "pd": PDGains,
                 "approach_push": ApproachPushGains}[ctrl](M_hat=m_hat, **kw)
        if ctrl == "approach_push" and wall is not None:     # (a wall with a problem is reported)
            from ..core.supervisor import ApproachPush
            ApproachPush(gains, wall)           # the contact threshold against the approach's push
    except GainError as exc:
        raise rd.err(f"{where}.gains", str(exc)) from None
    return gains


def _outputs(rd: Reader, data: dict, ex: dict | None) -> tuple[float, bool]:
    """(transient, figures) of the [outputs] table (the default transient needs the experiment's span)."""
    ot = rd.table(data, "outputs", {"transient", "figures"})
    span = (ex["stop"] - ex["start"]) if ex is not None else math.inf
    transient = rd.number(ot, "transient", "outputs", default=min(0.5, 0.2 * span), nonneg=True)
    figures = rd.boolean(ot, "figures", "outputs", default=True)
    return transient, figures


def _on_the_wall(rd: Reader, wall: Wall, q0, v0) -> None:
    """The bilateral wall (the paper's constraint, always active) needs the vehicle on it at t0 (on the
    surface: a plane, pipe or hull)."""
    if wall.mode == "bilateral":
        from ..core.contact import surface_geometry
        phi, phid, _, _, _ = surface_geometry(wall, q0, v0)
        if abs(phi) > 1e-6 or abs(phid) > 1e-6:
            raise rd.err("initial.position", f"the bilateral wall (the paper's constraint, always active) needs "
                                             f"the vehicle on it: varphi(q0) = {phi:.6g} m, varphi_dot = "
                                             f"{phid:.6g} m/s; start on the wall or use wall.mode = \"unilateral\"")


def with_overrides(scen: Scenario, overrides: Mapping[str, Any]) -> Scenario:
    """A new scenario with ``{"experiment.step": 1e-4, "runs.0.gains.k_d": 150.0}`` applied to ``scen``'s
    data, validated like a file (ScenarioError naming the key otherwise)."""
    from .overrides import apply_overrides_dict
    data = apply_overrides_dict(scen.raw, overrides)
    items = tuple(DictOverride(f"{k}={v!r}") for k, v in overrides.items())
    return scenario_from_data(data, scen.path, tuple(scen.overrides) + items)
