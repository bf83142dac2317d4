"""From a scenario's run to one checked, immutable system the master runs.

:func:`run_system` lays the system out (components with their role's values as start values, base-name
connections expanded over the FMUs' variables, the recorded columns); :func:`assemble` checks it whole
(the master's system check, users' FMU files, overrides that no component takes) and returns a
:class:`CheckedSystem`, the only thing :func:`subcontact.pipeline.simulate_run` hands to the master.
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass, field
from pathlib import Path

from .columns import COLUMNS, OWNER
from .cosim.master import Connection, Instance, Master
from .cosim.system import FLOAT_TYPES, InvalidSystem, ModelInfo, resolve
from .fmu_glue.specs import (
    ALGORITHM_CODES,
    CONTACT_MODE_CODES,
    N_NAMES,
    PROFILE_CODES,
    Q_NAMES,
    REFERENCE_CHANNELS,
    SURFACE_CODES,
    V_NAMES,
)
from .fmustore import FMUError, check_fmu
from .scenario import Scenario, force_loop_inputs, step_multiple

__all__ = ["CheckedSystem", "RunSystem", "FrozenDict", "assemble", "run_system", "role_parameters", "given_values",
           "expand_connection", "fmu_path", "closed_loop", "record_units", "fmi3_dir", "fmi3_name"]


class FrozenDict(dict):
    """A dict that refuses changes (and still pickles and prints as a dict)."""

    def _refuse(self, *args, **kwargs):
        raise TypeError("a checked system is immutable")

    __setitem__ = __delitem__ = update = pop = popitem = clear = setdefault = _refuse  # type: ignore[assignment]

    def __reduce__(self):
        return (FrozenDict, (dict(self),))


@dataclass(frozen=True)
class RunSystem:
    """One run's system laid out for the master (not yet checked): instances with start values,
    connections, record."""

    instances: list
    connections: list
    record: list
    allow_unconnected: tuple
    roles: dict                     # role -> instance name
    user_fmus: frozenset            # instance names whose FMU the user named
    #: instance name -> the role's values (role_parameters) its FMU has no parameter or input for
    not_taken: dict = field(default_factory=dict)


@dataclass(frozen=True)
class CheckedSystem:
    """One run's system, checked whole (:func:`assemble`): what the master runs, nothing else to look up.

    ``instances``, ``connections``, ``record`` as the master takes them; ``algorithm``; ``order``: the
    step order the check found; ``infos``: each instance's modelDescription as read by the check;
    ``roles`` (role -> instance), ``user_fmus`` (instances whose FMU the user named), ``not_taken``
    (instance -> the role's values its FMU has no variable for); ``where``: the scenario and run, for
    messages."""

    instances: tuple
    connections: tuple
    record: tuple
    allow_unconnected: tuple
    algorithm: str
    order: tuple
    infos: FrozenDict
    roles: FrozenDict
    user_fmus: frozenset
    not_taken: FrozenDict
    where: str

    def master(self, warn=None, pool=None) -> Master:
        """A master for this system (its check already done: it is not repeated)."""
        m = Master(list(self.instances), list(self.connections), list(self.record), algorithm=self.algorithm,
                   warn=warn, allow_unconnected=self.allow_unconnected, pool=pool, where=self.where)
        m.adopt_check(dict(self.infos), list(self.order))
        return m

    def units(self) -> dict[str, str]:
        """The unit of every recorded column from the FMUs' own modelDescriptions ("" when none declared)."""
        return record_units(self.instances, self.record)


def role_parameters(scen: Scenario, run, role: str) -> dict:
    """The scenario's values for a component of ``role`` (docs/interfaces.md); the runner sets each one
    only when the FMU has a variable of that name."""
    w = scen.wall
    geometry = {"wall.n.x": w.n[0], "wall.n.y": w.n[1], "wall.n.z": w.n[2], "wall.d": w.d,
                "wall.r_c.x": w.r_c[0], "wall.r_c.y": w.r_c[1], "wall.r_c.z": w.r_c[2]}
    out: dict[str, float]
    if role == "reference":
        out = {}
        for ch, p in zip(REFERENCE_CHANNELS, tuple(scen.reference.q) + (scen.reference.lam,)):
            out[f"ref.{ch}.kind"] = PROFILE_CODES[p.kind]
            for f in ("value", "amplitude", "t0", "duration", "period", "phase"):
                out[f"ref.{ch}.{f}"] = getattr(p, f)
        return out
    if role == "controller":
        from .core.vehicle import DOF_NAMES
        out = {}
        if run.gains is not None:
            out.update({k: v for k, v in run.gains.__dict__.items() if k != "M_hat"})
            out.update({f"M_hat.{d}": m for d, m in zip(DOF_NAMES, run.gains.M_hat)})
        else:
            out.update({f"M_hat.{d}": m for d, m in zip(DOF_NAMES, scen.vehicle.M_hat())})
        out.update(geometry)
        out["expected_step"] = scen.step
        out["expected_algorithm"] = ALGORITHM_CODES[scen.algorithm]
        return out
    if role == "plant":
        out = {f"vehicle.{k}": v for k, v in scen.vehicle.to_flat().items()}
        out.update(geometry)
        out.update({"wall.P": w.P, "wall.D": w.D, "wall.mode": CONTACT_MODE_CODES[w.mode]})
        # friction, compliant contact and current
        out.update({"wall.mu_s": w.mu_s, "wall.mu_d": w.mu_d, "wall.v_eps": w.v_eps, "wall.v_stribeck": w.v_stribeck,
                    "wall.k": w.k, "wall.exponent": w.exponent, "wall.restitution": w.restitution})
        if w.surface != "plane":    # a pipe or hull (docs/physics.md, "Curved contact surfaces")
            out["wall.surface"] = SURFACE_CODES[w.surface]
            out.update({f"wall.c.{a}": x for a, x in zip("xyz", w.center)})
            out.update({f"wall.axis.{a}": x for a, x in zip("xyz", w.axis)})
            out["wall.radius"] = w.radius
            if w.surface == "hull":
                out.update({f"wall.semi.{a}": x for a, x in zip("xyz", w.semi_axes)})
        c = scen.current
        out.update({"current.n": c.velocity[0], "current.e": c.velocity[1], "current.d": c.velocity[2],
                    "current.tau": c.tau, "current.sigma": c.sigma, "current.seed": c.seed,
                    "current.interval": c.interval})
        out.update({f"q0.{n}": x for n, x in zip(Q_NAMES, scen.q0)})
        out.update({f"v0.{n}": x for n, x in zip(V_NAMES, scen.v0)})
        return out
    return {}


_WALL_KEYS = {"normal": ("wall.n.x", "wall.n.y", "wall.n.z"), "offset": ("wall.d",),
              "contact_point": ("wall.r_c.x", "wall.r_c.y", "wall.r_c.z"), "stiffness": ("wall.k",),
              "center": ("wall.c.x", "wall.c.y", "wall.c.z"), "axis": ("wall.axis.x", "wall.axis.y", "wall.axis.z"),
              "semi_axes": ("wall.semi.x", "wall.semi.y", "wall.semi.z")}
_INITIAL_KEYS = {"position": tuple(f"q0.{n}" for n in Q_NAMES[:3]),
                 "attitude": tuple(f"q0.{n}" for n in Q_NAMES[3:]),
                 "attitude_deg": tuple(f"q0.{n}" for n in Q_NAMES[3:]),
                 "velocity": tuple(f"v0.{n}" for n in V_NAMES)}


def _overridden(scen: Scenario, key: str) -> bool:
    """True if an override (``--set KEY=VALUE``, :meth:`Scenario.with_overrides`) gave scenario key ``key``
    (the key itself, a table above it or a key inside it)."""
    for item in scen.overrides:
        k = str(item).partition("=")[0].strip()
        if k == key or key.startswith(k + ".") or k.startswith(key + "."):
            return True
    return False


def given_values(scen: Scenario, run) -> dict[str, tuple[str, ...]]:
    """The values the scenario file or its overrides give explicitly for one run, as {scenario key: the
    component variables that take it} (defaults and a preset's values are not listed)."""
    raw = scen.raw if isinstance(scen.raw, dict) else {}

    def table(*keys):
        t = raw
        for k in keys:
            t = t.get(k) if isinstance(t, dict) else None
        return t if isinstance(t, dict) else {}

    out: dict[str, tuple[str, ...]] = {}
    for k in table("vehicle", "overrides"):
        out[f"vehicle.overrides.{k}"] = (f"vehicle.{k}",)
    for k in table("wall"):
        out[f"wall.{k}"] = _WALL_KEYS.get(k, (f"wall.{k}",))
    for k in table("current"):
        out[f"current.{k}"] = ("current.n", "current.e", "current.d") if k == "velocity" else (f"current.{k}",)
    for k in table("initial"):
        if k in _INITIAL_KEYS:
            out[f"initial.{k}"] = _INITIAL_KEYS[k]
    for ch, prof in table("reference").items():
        if isinstance(prof, dict):
            out[f"reference.{ch}"] = tuple(f"ref.{ch}.{f}" for f in
                                           ("kind", "value", "amplitude", "t0", "duration", "period", "phase"))
    runs = raw.get("runs")
    index = next((i for i, r in enumerate(scen.runs) if r.name == run.name), None)
    if run.gains is not None and isinstance(runs, list) and index is not None and index < len(runs) \
            and isinstance(runs[index], dict) and isinstance(runs[index].get("gains"), dict):
        from .core.vehicle import DOF_NAMES
        for k in runs[index]["gains"]:
            out[f"runs.{index}.gains.{k}"] = tuple(f"M_hat.{d}" for d in DOF_NAMES) if k == "M_hat" else (k,)
    return out


def _scalars(info, base: str) -> list[str]:
    """The FMI 2.0 scalars "base.<suffix>" of an FMU, in value-reference order (an FMI 3.0 array's order)."""
    names = [n for n in info.variables if n.startswith(base + ".")]
    return sorted(names, key=lambda n: info.variables[n].valueReference)


def _array_size(info, name: str) -> int | None:
    """The number of elements of an FMI 3.0 array variable, None if ``name`` is no array."""
    if info is None or getattr(info, "fmi", 2) != 3 or name not in info.variables:
        return None
    return info.size(name) if getattr(info.variables[name], "shape", None) else None


def _element_sets():
    from .core.vehicle import DOF_NAMES
    from .fmu_glue.specs import U_NAMES
    return (tuple(Q_NAMES), tuple(V_NAMES), tuple(U_NAMES), ("x", "y", "z"), tuple(DOF_NAMES),
            ("fx", "fy", "fz", "mx", "my", "mz"))


def fmi3_name(info, name: str) -> str:
    """An FMI 2.0 scalar name of our variable tables ("q.x", "M_hat.y", "f.3") as the FMU ``info`` names
    it: itself, or for an FMI 3.0 FMU that holds ``base`` as one array (FMI3.md: the group of scalars
    ``base.<elem>`` is the array ``base``, the elements in the table's order), "base[i]"."""
    if info is None or name in info.variables or getattr(info, "fmi", 2) != 3:
        return name
    base, _, elem = name.rpartition(".")
    size = _array_size(info, base)
    if not base or size is None:
        return name
    if elem.isdigit() and int(elem) < size:
        return f"{base}[{int(elem) + 1}]"
    for names in _element_sets():
        if len(names) == size and elem in names:
            return f"{base}[{names.index(elem) + 1}]"
    return name


def _period_zero_as_step(info, start: dict, step: float) -> None:
    """Our FMI 3.0 Sensors: a group's ``<group>.period`` = 0 ("every step" of the FMI 2.0 FMU, which samples on
    its own communication grid) becomes the component's step (the base step without one): the same samples,
    and a clock needs its interval in seconds (the FMU refuses 0)."""
    clocked_periods = {n for n in info.variables if n.endswith(".period")
                       and f"{n.rpartition('.')[0]}.sample" in info.clocks}
    for name in clocked_periods:
        if name in start and float(start[name]) == 0.0:
            start[name] = step


def expand_connection(spec, src_info, dst_info) -> list[Connection]:
    """A connection spec as master connections: a base name ("plant.q") expands over the source's
    variables "q.<suffix>"; optional connections whose ends are missing are dropped. An FMI 3.0 array
    connects whole to an array ("plant.q" -> "controller.q"), and element by element to the FMI 2.0
    scalars of the same base name (in value-reference order: "q.x" is "q[1]", ..., "q.psi" is "q[6]");
    InvalidSystem when the two sides do not hold the same number of values."""
    si, _, sv = spec.src.partition(".")
    di, _, dv = spec.dst.partition(".")
    src_vars = src_info.variables if src_info is not None else {}
    dst_vars = dst_info.variables if dst_info is not None else {}
    n_src, n_dst = _array_size(src_info, sv), _array_size(dst_info, dv)
    if (n_src is None) != (n_dst is None) and src_info is not None and dst_info is not None:
        # an FMI 3.0 array on one side, FMI 2.0 scalars "base.<suffix>" on the other
        if n_dst is not None:
            scalars = [sv] if sv in src_vars else _scalars(src_info, sv)
            pairs = [(a, f"{dv}[{i}]") for i, a in enumerate(scalars, 1)]
            n_other, where = len(scalars), spec.src
        else:
            scalars = [dv] if dv in dst_vars else _scalars(dst_info, dv)
            pairs = [(f"{sv}[{i}]", b) for i, b in enumerate(scalars, 1)]
            n_other, where = len(scalars), spec.dst
        n_arr = n_dst if n_dst is not None else n_src
        if n_other != n_arr and not (spec.optional and n_other == 0):
            arr = spec.dst if n_dst is not None else spec.src
            raise InvalidSystem([f"connection {spec.src} -> {spec.dst}: size mismatch, {arr} is an FMI 3.0 array "
                                 f"of {n_arr} values and {where} {n_other} FMI 2.0 scalar"
                                 f"{'s' if n_other != 1 else ''} ({', '.join(scalars[:8]) or 'none'})"])
        return [Connection(f"{si}.{a}", f"{di}.{b}", delayed=spec.delayed) for a, b in pairs]
    if sv in src_vars or src_info is None:
        pairs = [(sv, dv)]
    else:
        pairs = [(n, dv + n[len(sv):]) for n in src_vars if n.startswith(sv + ".")]
        if not pairs:
            pairs = [(sv, dv)]
    out = []
    for a, b in pairs:
        if spec.optional and (a not in src_vars or b not in dst_vars):
            continue
        out.append(Connection(f"{si}.{a}", f"{di}.{b}", delayed=spec.delayed))
    return out


def fmi3_dir(fmu_dir: Path) -> Path:
    """Where our FMI 3.0 FMUs are beside the FMI 2.0 ones: ``build/fmus`` -> ``build/fmus3`` (the directory
    ``subcontact build --fmi 3`` writes by default)."""
    p = Path(fmu_dir)
    return p.parent / f"{p.name}3"


def fmu_path(comp, fmu_dir: Path, remap=None) -> Path:
    """The FMU file of a component: ours from ``fmu_dir`` (``fmi = 3``: from :func:`fmi3_dir`), a user's
    from its path, or from ``remap`` ({the scenario's path: a local copy}, e.g. a Dask worker's copy of the
    client's file)."""
    if comp.builtin:
        if getattr(comp, "fmi", 2) == 3:
            return fmi3_dir(fmu_dir) / f"{comp.fmu}.fmu"
        return Path(fmu_dir) / f"{comp.fmu}.fmu"
    return Path(remap[comp.fmu]) if remap and comp.fmu in remap else Path(comp.fmu)


def run_system(scen: Scenario, run, fmu_dir: Path, fmu_remap=None) -> RunSystem:
    """The system of one run as master data (instances with start values, connections, record).

    Role components get the scenario's values that their FMU has (role_parameters), then the
    component's own ``parameters`` (which must exist: the master's check says so otherwise).
    ``fmu_remap``: local copies of users' FMU files (see fmu_path).
    """
    from .cosim.system import InvalidSystem, model_info

    system = scen.system_of(run)
    infos: dict[str, ModelInfo | None] = {}
    for c in system.components:
        try:
            infos[c.name] = model_info(fmu_path(c, fmu_dir, fmu_remap))
        except InvalidSystem:
            infos[c.name] = None            # the master's check reports it with the component's name
    instances = []
    roles = {}
    not_taken = {}
    for c in system.components:
        info = infos[c.name]
        start = {}
        if c.role:
            roles[c.role] = c.name
            if info is not None:
                offered = role_parameters(scen, run, c.role)
                if info.fmi == 3:         # our FMI 3.0 FMUs hold the groups of scalars as arrays
                    named = {k: fmi3_name(info, k) for k in offered}
                    start = {named[k]: v for k, v in offered.items()
                             if (resolve(info, named[k]) or (None,))[0] is not None
                             and resolve(info, named[k])[0].causality in ("parameter", "input")}
                    offered = {named[k]: v for k, v in offered.items()}
                else:
                    start = {k: v for k, v in offered.items()
                             if k in info.variables and info.variables[k].causality in ("parameter", "input")}
                if len(start) < len(offered):
                    not_taken[c.name] = tuple(k for k in offered if k not in start)
        if c.step is not None and info is not None and "expected_step" in info.variables:
            start["expected_step"] = c.step          # the controller's own step (bound check at initialization)
        if c.role == "controller" and info is not None:
            # the rest of the loop, for the controller FMU's generalised bound check (the scenario's check
            # uses the same numbers: scenario.force_loop_inputs)
            loop = force_loop_inputs(scen, run)
            if loop is not None:
                extra = {"expected_plant_step": scen.step, "expected_thruster_lag": loop["lag"],
                         "expected_sensor_period": loop["n_s"] * scen.step, "expected_sensor_delay": loop["delay"]}
                start.update({k: v for k, v in extra.items() if k in info.variables})
        start.update(c.parameters)
        if c.builtin and info is not None and info.fmi == 3 and info.clocks:
            _period_zero_as_step(info, start, c.step if c.step is not None else scen.step)
        # a component with input clocks is scheduled by them (its step, if given, is its clock's interval:
        # our controllers take it as expected_step above), not by a step multiple
        clocked = info is not None and bool(info.clocks)
        instances.append(Instance(c.name, fmu_path(c, fmu_dir, fmu_remap), start,
                                  step_multiple=1 if clocked else step_multiple(c.step, scen.step) or 1))
    connections = []
    for spec in system.connections:
        connections += expand_connection(spec, infos[spec.src.partition(".")[0]], infos[spec.dst.partition(".")[0]])
    record = []
    for col in COLUMNS[1:]:
        role = OWNER[col.split(".")[0]]
        name = roles.get(role)
        info = infos[name] if name is not None else None
        if info is not None:
            var = fmi3_name(info, col)
            if resolve(info, var) is not None:
                record.append((col, f"{name}.{var}"))
    ctrl = roles.get("controller")
    info = infos[ctrl] if ctrl is not None else None
    if info is not None and "mode" in info.variables and info.variables["mode"].causality == "output":
        record.append(("mode", f"{ctrl}.mode"))      # the approach-and-push supervisor's mode
    for c in system.components:
        info = infos[c.name]
        if not c.role and info is not None:
            for v in info.md.modelVariables:
                if v.causality != "output" or v.type not in FLOAT_TYPES:
                    continue
                if info.fmi == 3 and getattr(v, "shape", None):
                    record += [(f"{c.name}.{v.name}[{i}]", f"{c.name}.{v.name}[{i}]")
                               for i in range(1, info.size(v.name) + 1)]
                else:
                    record.append((f"{c.name}.{v.name}", f"{c.name}.{v.name}"))
    # the controller's contact-normal inputs n.* mean "not connected" at their start value 0 (the wall's
    # normal is used): left unconnected (a plant without n.*, a system without the connection) they are allowed
    allowed = tuple(system.unconnected)
    ctrl_info = infos[ctrl] if ctrl is not None else None
    if ctrl_info is not None:
        fed = {c.dst for c in connections}
        allowed += tuple(f"{ctrl}.{n}" for n in N_NAMES + ("n",)     # "n": the FMI 3 array
                         if n in ctrl_info.variables and ctrl_info.variables[n].causality == "input"
                         and f"{ctrl}.{n}" not in fed)
    return RunSystem(instances, connections, record, allowed, roles,
                     frozenset(c.name for c in system.components if not c.builtin), not_taken)


def closed_loop(scen: Scenario, run, fmu_dir: Path):
    """(instances, connections, record) of one run's system (see run_system)."""
    rs = run_system(scen, run, fmu_dir)
    return list(rs.instances), list(rs.connections), list(rs.record)


def record_units(instances, record) -> dict[str, str]:
    """Unit of every recorded column from the FMUs' modelDescriptions ("" when an FMU declares none)."""
    from .cosim.system import model_info
    by_name = {i.name: i for i in instances}
    out = {"time": "s"}
    for col, ref in record:
        inst, _, var = ref.partition(".")
        info = model_info(by_name[inst].fmu)
        found = resolve(info, var)
        out[col] = (info.unit_of(found[2]) if found is not None else None) or ""
    return out


def _checked(problems: list, rs: RunSystem, scen: Scenario, run) -> None:
    """Add to ``problems`` users' FMU files that fail our checks and overrides that no component takes."""
    for inst in rs.instances:
        if inst.name in rs.user_fmus and not any(p.startswith(f"component '{inst.name}': ") for p in problems):
            try:
                check_fmu(inst.fmu, binaries=True)
            except FMUError as exc:
                problems.append(f"component '{inst.name}': {exc}")
    taken = {k for inst in rs.instances for k in inst.start_values}
    names = {i.name: i for i in rs.instances}
    for key, targets in given_values(scen, run).items():
        if targets and _overridden(scen, key) and not any(t in taken for t in targets):
            owners = [f"'{n}' ({Path(names[n].fmu).name})" for n in rs.not_taken
                      if any(t in rs.not_taken[n] for t in targets)]
            if owners:
                problems.append(f"{key} is taken by no component: {', '.join(owners)} "
                                f"{'has' if len(owners) == 1 else 'have'} no parameter {targets[0]}"
                                f"{' ...' if len(targets) > 1 else ''}; remove the value or use an FMU that takes it")


def assemble(scen: Scenario, run, fmu_dir: Path, *, warn=None, fmu_remap=None,
             algorithm: str | None = None) -> CheckedSystem:
    """The checked system of one run (InvalidSystem names the scenario, the run and every problem).

    Users' FMU files are checked as ours are (a damaged binary is refused before anything loads it). An
    override (``--set``, :meth:`Scenario.with_overrides`) of a value that no component takes is an error;
    the scenario's values that a user's FMU has no variable for (its model may not need them: a simple
    plant without the paper's wall.P) are listed through ``warn``; our FMUs take every value of their
    role (their identity is checked). ``fmu_remap``: see :func:`fmu_path`; ``algorithm``: instead of the
    scenario's (the cross-check runs the Jacobi scheme of the tools it compares with)."""
    rs = run_system(scen, run, fmu_dir, fmu_remap)
    where = f"{scen.path}: run '{run.name}'"
    algorithm = scen.algorithm if algorithm is None else algorithm
    m = Master(list(rs.instances), list(rs.connections), list(rs.record), algorithm=algorithm,
               allow_unconnected=rs.allow_unconnected, where=where)
    problems: list = []
    order: list = []
    try:
        order = m.check()
    except InvalidSystem as exc:
        problems += exc.problems
    _checked(problems, rs, scen, run)
    comps = {c.name: c for c in scen.system_of(run).components}
    for j, prob in enumerate(problems):      # our FMI 3.0 FMUs are built on request only: say how
        name = prob.partition("'")[2].partition("'")[0] if prob.startswith("component '") else ""
        c = comps.get(name)
        if c is not None and c.builtin and c.fmi == 3 and "not found" in prob:
            from .resources import default_fmu_dir
            python = os.path.realpath(fmu_dir) == os.path.realpath(default_fmu_dir("python"))
            problems[j] = (f"{prob}; the scenario asks for our FMI 3.0 {c.fmu} (fmi = 3): build it with "
                           f"subcontact build --fmi 3{' --python' if python else ''} --out {fmi3_dir(fmu_dir)}")
    if problems:
        raise InvalidSystem(problems, where=where)
    say = warn or (lambda msg: print(msg, file=sys.stderr))
    roles = {v: k for k, v in rs.roles.items()}
    names = {i.name: i for i in rs.instances}
    for n, keys in rs.not_taken.items():
        if n in rs.user_fmus:
            say(f"{where}: component '{n}' ({names[n].fmu}) does not take {len(keys)} of the scenario's values "
                f"for the {roles.get(n)} role (it has no variable of that name; they have no effect): "
                f"{', '.join(keys[:12])}{' ...' if len(keys) > 12 else ''}")
    return CheckedSystem(tuple(rs.instances), tuple(rs.connections), tuple(rs.record), tuple(rs.allow_unconnected),
                         algorithm,
                         tuple(order), FrozenDict(m.infos()), FrozenDict(rs.roles), rs.user_fmus,
                         FrozenDict(rs.not_taken), where)
