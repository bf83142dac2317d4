"""Run a scenario: co-simulate each run's FMUs with the fmpy master, write results atomically.

Results under ``out_dir``: ``<run>.csv`` per run, ``summary.json``, ``metadata.json``, figures.
"""

from __future__ import annotations

import hashlib
import math
import os
import platform
import stat
import sys
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import __version__
from .accel import compiled_modules_in_fmu
from .build import FMUS, build_all, source_digest
from .core.textfile import FMU_LIMIT, clip
from .cosim.master import Connection, Instance, Master, MasterError, RunTimeout
from .cosim.system import InvalidSystem
from .fmu_glue.specs import (ALGORITHM_CODES, CONTACT_MODE_CODES, PROFILE_CODES, Q_NAMES, REFERENCE_CHANNELS,
                             U_NAMES, V_NAMES)
from .loop import COLUMNS
from .results import (ResultsDirError, ResultsTarget, atomic_write, save_figure_atomic, write_csv_atomic,
                      write_json_atomic)
from .scenario import Scenario, force_loop_inputs, step_multiple
from .core.errors import SubcontactError

__all__ = ["run_scenario", "ensure_fmus", "check_fmu", "FMUError", "closed_loop", "run_system", "RunSystem",
           "role_parameters", "simulate_run", "prepare_run", "RunOutcome", "write_csv_atomic", "write_json_atomic", "save_figure_atomic", "column_units",
           "summarize", "ResultsDirError", "run_failures", "failed_runs"]


class FMUError(SubcontactError, ValueError):
    """An FMU file that cannot be used (missing, not a regular file, damaged, or not built from these
    sources): the message names the file."""


#: an FMU of ours is a few MB; a zip's central directory is read from its end, so this only bounds hashing
FMU_SIZE_LIMIT = FMU_LIMIT


def default_fmu_dir() -> Path:
    from .resources import default_fmu_dir as _default
    return _default()


#: check_fmu results by file version and check: a sweep's runs, or a scenario's, check each file once
_CHECKED: dict[tuple, str | None] = {}


def check_fmu(path: Path, digest: str | None = None, binaries: bool = True, model: str | None = None) -> None:
    """Raise FMUError (naming the file) unless ``path`` is a regular file holding a readable FMU 2.0
    archive (with a complete Linux binary exporting the FMI 2.0 functions, read but never loaded, if
    ``binaries``), built from the current sources (``digest``; None: any build) and, with ``model``,
    our FMU of that model: its modelDescription as our builder writes it (model name, GUID, variables
    with value references, causality, variability, types, units; :func:`.fmucheck.identity_problems`)."""
    path = Path(path)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise FMUError(f"{path}: FMU file not found") from None
    except (OSError, ValueError) as exc:
        raise FMUError(f"{path}: cannot read the FMU: {getattr(exc, 'strerror', None) or exc}") from None
    if stat.S_ISDIR(st.st_mode):
        raise FMUError(f"{path}: is a directory, not an FMU file")
    if not stat.S_ISREG(st.st_mode):
        raise FMUError(f"{path}: is not a regular file (a FIFO or device?), not an FMU")
    if st.st_size > FMU_SIZE_LIMIT:
        raise FMUError(f"{path}: {st.st_size} bytes, larger than any FMU of ours (limit {FMU_SIZE_LIMIT})")
    key = (os.path.realpath(path), st.st_size, st.st_mtime_ns, st.st_ino, digest, binaries, model)
    if key in _CHECKED:
        if _CHECKED[key] is not None:
            raise FMUError(_CHECKED[key])
        return
    try:
        _check_fmu_file(path, digest, binaries, model)
    except FMUError as exc:
        _CHECKED[key] = str(exc)
        raise
    _CHECKED[key] = None


def _identity(z, md: bytes, path: Path, model: str, digest: str | None) -> list[str]:
    from lxml import etree

    from .fmucheck import identity_problems
    try:
        root = etree.fromstring(md, parser=etree.XMLParser(resolve_entities=False, no_network=True))
    except etree.XMLSyntaxError:
        return []                       # reported as such below
    return identity_problems(root, model, digest or source_digest(), z)


def _check_fmu_file(path: Path, digest, binaries, model) -> None:
    from .fmucheck import binary_problems
    try:
        with zipfile.ZipFile(path) as z:
            info = z.getinfo("modelDescription.xml")
            if info.file_size > 64 << 20:
                raise FMUError(f"{path}: modelDescription.xml is {info.file_size} bytes; not an FMU of ours")
            md = z.read(info)
            linux = binary_problems(path, z) if binaries else []
            identity = _identity(z, md, path, model, digest) if model is not None else []
    except KeyError:
        raise FMUError(f"{path}: not an FMU (no modelDescription.xml in the archive)") from None
    except (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError, NotImplementedError, ValueError) as exc:
        raise FMUError(f"{path}: not an FMU (damaged or not a zip archive: {exc})") from None
    except OSError as exc:
        raise FMUError(f"{path}: cannot read the FMU: {exc.strerror or exc}") from None
    from lxml import etree
    try:
        root = etree.fromstring(md, parser=etree.XMLParser(resolve_entities=False, no_network=True))
    except etree.XMLSyntaxError as exc:
        raise FMUError(f"{path}: modelDescription.xml is not well-formed XML: {exc}") from None
    if root.tag != "fmiModelDescription" or root.get("fmiVersion") != "2.0" or root.find("CoSimulation") is None:
        raise FMUError(f"{path}: not an FMI 2.0 co-simulation FMU")
    if digest is not None and not root.get("version", "").endswith(f"+{digest}"):
        raise FMUError(f"{path}: not an FMU built from these sources (its version is "
                       f"{clip(root.get('version'), 60)!r}, these sources are {__version__}+{digest}; "
                       f"model {clip(root.get('modelName'), 60)!r}); rebuild with `subcontact build --out DIR`")
    if identity:
        raise FMUError(f"{path}: not the {model} FMU these sources build (modelDescription.xml or resources "
                       f"edited, or another FMU under this name): {'; '.join(clip(p, 200) for p in identity)}; "
                       f"rebuild with `subcontact build --out DIR`")
    if linux:
        raise FMUError(f"{path}: {linux[0]}")


def ensure_fmus(fmu_dir: Path | None = None, quiet: bool = True) -> Path:
    """The directory of our FMUs (build.FMUS).

    Without ``fmu_dir`` (or with the default build/fmus), the FMUs are (re)built there unless they exist
    and were built from the current sources. A directory the user gives is never written to: each FMU
    must be present and built from the current sources, otherwise FMUError names the file."""
    default = default_fmu_dir()
    if fmu_dir is not None and os.path.realpath(fmu_dir) != os.path.realpath(default):
        fmu_dir = Path(fmu_dir)
        if not fmu_dir.is_dir():
            raise FMUError(f"--fmus {fmu_dir}: not a directory of FMUs")
        digest = source_digest()
        for d in FMUS:
            check_fmu(fmu_dir / f"{d.model}.fmu", digest, model=d.model)
        return fmu_dir
    fmu_dir = default
    digest = source_digest()
    stale = []
    for d in FMUS:
        try:
            check_fmu(fmu_dir / f"{d.model}.fmu", digest, model=d.model)
        except FMUError:
            stale.append(d.model)
    if stale:
        if not quiet:
            print(f"building FMUs into {fmu_dir} ({', '.join(stale)})", file=sys.stderr)
        build_all(fmu_dir, models=stale)
    return fmu_dir


def column_units() -> dict[str, str]:
    lin = ("m", "m", "m", "rad", "rad", "rad")
    vel = ("m/s", "m/s", "m/s", "rad/s", "rad/s", "rad/s")
    frc = ("N", "N", "N", "N.m", "N.m", "N.m")
    u = {"time": "s", "lambda": "N", "varphi": "m", "S_qF": "N.s", "lambda_d": "N"}
    for i, n in enumerate(Q_NAMES):
        u[f"q.{n}"] = lin[i]
        u[f"q_dot.{n}"] = vel[i]
        u[f"S_qp.{n}"] = vel[i]
        u[f"q_d.{n}"] = lin[i]
        u[f"q_dot_d.{n}"] = vel[i]
    for i, n in enumerate(V_NAMES):
        u[f"v.{n}"] = vel[i]
    for i, n in enumerate(U_NAMES):
        u[f"u.{n}"] = frc[i]
    return u


#: which role owns each recorded column of the paper loop (the CSV columns, in loop.COLUMNS order)
_OWNER = {"q": "plant", "v": "plant", "q_dot": "plant", "lambda": "plant", "varphi": "plant",
          "u": "controller", "S_qp": "controller", "S_qF": "controller",
          "q_d": "reference", "q_dot_d": "reference", "lambda_d": "reference"}


@dataclass(frozen=True)
class RunSystem:
    """One run's system, ready for the master: instances with start values, connections, record."""

    instances: list
    connections: list
    record: list
    allow_unconnected: tuple
    roles: dict                     # role -> instance name
    user_fmus: frozenset            # instance names whose FMU the user named
    #: instance name -> the role's values (role_parameters) its FMU has no parameter or input for
    not_taken: dict = field(default_factory=dict)


def role_parameters(scen: Scenario, run, role: str) -> dict:
    """The scenario's values for a component of ``role`` (docs/interfaces.md); the runner sets each one
    only when the FMU has a variable of that name."""
    w = scen.wall
    geometry = {"wall.n.x": w.n[0], "wall.n.y": w.n[1], "wall.n.z": w.n[2], "wall.d": w.d,
                "wall.r_c.x": w.r_c[0], "wall.r_c.y": w.r_c[1], "wall.r_c.z": w.r_c[2]}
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
        # friction, compliant contact and current (issue 14)
        out.update({"wall.mu_s": w.mu_s, "wall.mu_d": w.mu_d, "wall.v_eps": w.v_eps, "wall.v_stribeck": w.v_stribeck,
                    "wall.k": w.k, "wall.exponent": w.exponent, "wall.restitution": w.restitution})
        c = scen.current
        out.update({"current.n": c.velocity[0], "current.e": c.velocity[1], "current.d": c.velocity[2],
                    "current.tau": c.tau, "current.sigma": c.sigma, "current.seed": c.seed,
                    "current.interval": c.interval})
        out.update({f"q0.{n}": x for n, x in zip(Q_NAMES, scen.q0)})
        out.update({f"v0.{n}": x for n, x in zip(V_NAMES, scen.v0)})
        return out
    return {}


_WALL_KEYS = {"normal": ("wall.n.x", "wall.n.y", "wall.n.z"), "offset": ("wall.d",),
              "contact_point": ("wall.r_c.x", "wall.r_c.y", "wall.r_c.z"), "stiffness": ("wall.k",)}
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

    out = {}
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


def _expand(spec, src_info, dst_info) -> list[Connection]:
    """A connection spec as master connections: a base name ("plant.q") expands over the source's
    variables "q.<suffix>"; optional connections whose ends are missing are dropped."""
    si, _, sv = spec.src.partition(".")
    di, _, dv = spec.dst.partition(".")
    src_vars = src_info.variables if src_info is not None else {}
    dst_vars = dst_info.variables if dst_info is not None else {}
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


def fmu_path(comp, fmu_dir: Path, remap=None) -> Path:
    """The FMU file of a component: ours from ``fmu_dir``, a user's from its path, or from ``remap``
    ({the scenario's path: a local copy}, e.g. a Dask worker's copy of the client's file)."""
    if comp.builtin:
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
    infos = {}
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
        instances.append(Instance(c.name, fmu_path(c, fmu_dir, fmu_remap), start,
                                  step_multiple=step_multiple(c.step, scen.step) or 1))
    connections = []
    for spec in system.connections:
        connections += _expand(spec, infos[spec.src.partition(".")[0]], infos[spec.dst.partition(".")[0]])
    record = []
    for col in COLUMNS[1:]:
        role = _OWNER[col.split(".")[0]]
        name = roles.get(role)
        if name is not None and infos[name] is not None and col in infos[name].variables:
            record.append((col, f"{name}.{col}"))
    ctrl = roles.get("controller")
    if ctrl is not None and infos[ctrl] is not None and "mode" in infos[ctrl].variables \
            and infos[ctrl].variables["mode"].causality == "output":
        record.append(("mode", f"{ctrl}.mode"))      # the approach-and-push supervisor's mode
    for c in system.components:
        if not c.role and infos[c.name] is not None:
            record += [(f"{c.name}.{v.name}", f"{c.name}.{v.name}") for v in infos[c.name].md.modelVariables
                       if v.causality == "output" and v.type == "Real"]
    return RunSystem(instances, connections, record, system.unconnected, roles,
                     frozenset(c.name for c in system.components if not c.builtin), not_taken)


def closed_loop(scen: Scenario, run, fmu_dir: Path):
    """(instances, connections, record) of one run's system (see run_system)."""
    rs = run_system(scen, run, fmu_dir)
    return rs.instances, rs.connections, rs.record


def record_units(instances, record) -> dict[str, str]:
    """Unit of every recorded column from the FMUs' modelDescriptions ("" when an FMU declares none)."""
    from .cosim.system import model_info
    by_name = {i.name: i for i in instances}
    out = {"time": "s"}
    for col, ref in record:
        inst, _, var = ref.partition(".")
        out[col] = model_info(by_name[inst].fmu).unit_of(var) or ""
    return out


def _settling_time(t, e, band):
    """First time after which |e| <= band for the rest of the record (nan if never)."""
    outside = np.nonzero(np.abs(e) > band)[0]
    if len(outside) == 0:
        return float(t[0])
    if outside[-1] == len(t) - 1:
        return float("nan")
    return float(t[outside[-1] + 1])


def summarize(columns, data, transient: float) -> dict:
    """Final errors, 2% settling times, max |lambda~| after the transient, RMS errors."""
    if len(data) == 0:   # a run that diverged before its first sample
        nan = float("nan")
        return {"final_error": {**{f"q.{n}": nan for n in Q_NAMES}, "lambda": nan}, "settling_time_2pct": {},
                "rms_error": {**{f"q.{n}": nan for n in Q_NAMES}, "lambda": nan}, "transient": transient,
                "max_abs_lambda_error_after_transient": nan, "max_abs_lambda_after_transient": nan}
    col = {c: data[:, i] for i, c in enumerate(columns)}
    need = [f"q.{n}" for n in Q_NAMES] + [f"q_d.{n}" for n in Q_NAMES] + ["lambda", "lambda_d"]
    missing = [c for c in need if c not in col]
    if missing:
        # a system without the plant and reference roles (e.g. an SSP without role annotations)
        return {"final_error": {}, "settling_time_2pct": {}, "rms_error": {}, "transient": transient,
                "note": f"no tracking summary: the recorded signals lack {', '.join(missing[:4])}"
                        f"{' ...' if len(missing) > 4 else ''} (components with the plant and reference roles)"}
    t = col["time"]
    after = t >= t[0] + transient
    if "mode" in col and np.any(col["mode"] == 1.0):
        # the approach-and-push supervisor: the transient counts from its switch to push (docs/metrics.md)
        after = t >= t[int(np.argmax(col["mode"] == 1.0))] + transient
    out = {"final_error": {}, "settling_time_2pct": {}, "rms_error": {}}
    for n in Q_NAMES:
        e = col[f"q.{n}"] - col[f"q_d.{n}"]
        out["final_error"][f"q.{n}"] = float(e[-1])
        out["rms_error"][f"q.{n}"] = float(np.sqrt(np.mean(e ** 2)))
        e0 = abs(e[0])
        if e0 > 1e-9:
            out["settling_time_2pct"][f"q.{n}"] = _settling_time(t, e, 0.02 * e0)
    el = col["lambda"] - col["lambda_d"]
    out["final_error"]["lambda"] = float(el[-1])
    out["rms_error"]["lambda"] = float(np.sqrt(np.mean(el ** 2)))
    lam_scale = float(np.max(np.abs(col["lambda_d"])))
    if lam_scale > 1e-9:  # undefined (absent) when no force is commanded
        out["settling_time_2pct"]["lambda"] = _settling_time(t, el, 0.02 * lam_scale)
    out["transient"] = transient
    out["max_abs_lambda_error_after_transient"] = float(np.max(np.abs(el[after]))) if after.any() else float("nan")
    out["max_abs_lambda_after_transient"] = float(np.max(np.abs(col["lambda"][after]))) if after.any() else float("nan")
    return out


def thruster_summary(columns, data, transient: float) -> dict:
    """Saturation and chattering of the thrusters when the system has a Thrusters component (the sweep's
    metric functions, docs/metrics.md): {} otherwise."""
    from .sweep import chattering_metrics, saturation_metrics
    if len(data) < 2 or not any(c.endswith(".saturated_fraction") for c in columns):
        return {}
    col = {c: data[:, i] for i, c in enumerate(columns)}
    after = col["time"] >= col["time"][0] + transient
    if "mode" in col and np.any(col["mode"] == 1.0):
        after = col["time"] >= col["time"][int(np.argmax(col["mode"] == 1.0))] + transient
    return {**saturation_metrics(col, after), **chattering_metrics(col)}


def _sha256(p: Path) -> str:
    return hashlib.sha256(Path(p).read_bytes()).hexdigest()


def _versions() -> dict:
    import fmpy
    import scipy
    out = {"subcontact": __version__, "fmpy": fmpy.__version__, "numpy": np.__version__,
           "scipy": scipy.__version__, "python": platform.python_version(), "platform": platform.platform()}
    try:
        import pythonfmu
        out["pythonfmu"] = pythonfmu.__version__
    except ImportError:  # pragma: no cover
        pass
    return out


#: a run is flagged unstable when |lambda| after the transient exceeds this many times the larger of the
#: force reference's peak and the vehicle's weight (the paper's runs stay within 1.1 x max(lambda_d))
UNSTABLE_FORCE_FACTOR = 100.0


def assess(scen: Scenario, run, summary: dict, columns, data) -> str | None:
    """Why a finite run is unstable (None if it is not): the step breaks the sampled force-loop bound
    of a sliding-PD run, or the contact force blows up after the transient."""
    from .scenario import force_bound
    b = force_bound(scen, run) if scen.wall.mode != "none" else None
    if b is not None:
        if scen.step >= b.h_max:
            return f"unstable: step {scen.step:.6g} s >= the force-loop bound {b.h_max:.6g} s"
    if len(data) and "lambda" in columns and "lambda_d" in columns:
        col = {c: data[:, i] for i, c in enumerate(columns)}
        after = col["time"] >= col["time"][0] + summary.get("transient", 0.0)
        if "mode" in col:
            # the approach-and-push supervisor: the impact on a rigid wall is one sample of ~m v0 D (N) while
            # it still approaches (docs/contact.md); a blow-up is judged in push mode
            after &= col["mode"] == 1.0
        if after.any():
            scale = max(float(np.max(np.abs(col["lambda_d"]))), scen.vehicle.weight, 1.0)
            peak = float(np.max(np.abs(col["lambda"][after])))
            if peak > UNSTABLE_FORCE_FACTOR * scale:
                return (f"unstable: |lambda| reaches {peak:.3g} N after the transient, more than "
                        f"{UNSTABLE_FORCE_FACTOR:g} x {scale:.4g} N")
    return None


def run_failures(summaries: dict) -> list[str]:
    """'name: status' of every run that did not complete normally."""
    return [f"{n}: {s['status']}" for n, s in summaries.items() if s.get("status", "completed") != "completed"]


def failed_runs(summaries: dict) -> list[str]:
    """'name: status' of every run that failed (an FMU error; exit 1 whatever allow_unstable_step says)."""
    return [f"{n}: {s['status']}" for n, s in summaries.items() if str(s.get("status", "")).startswith("failed")]


def _failed_run(exc, rs: RunSystem, transient: float):
    """(samples before the failure, summary) of a run that ended with MasterError ``exc``."""
    from .cosim.master import CosimResult
    part = exc.partial
    if part is None:                       # it failed before its first step (instantiation, initialization)
        part = CosimResult(columns=["time"] + [c for c, _ in rs.record],
                           data=np.empty((0, 1 + len(rs.record))), wall_time=0.0, steps=0)
    summary = summarize(part.columns, part.data, transient)
    at = f" at t = {exc.time:.9g} s" if exc.time is not None else ""
    summary["status"] = f"failed{at}: {exc}"
    summary["samples"] = int(len(part.data))
    summary["performance"] = {"steps": part.steps, "wall_time_s": part.wall_time, "us_per_step": None,
                              "real_time_factor": None}
    return part, summary


def run_scenario(scen: Scenario, out_dir: Path, fmu_dir: Path | None = None, quiet: bool = False,
                 stop: float | None = None, figures: bool | None = None, warn=None, mat: bool = False) -> dict:
    """Run every run of the scenario; returns {run name: summary}.

    The results directory is locked for the whole run and published all-or-nothing when every run has
    finished (:mod:`subcontact.results`), so an interrupted run leaves the previous results as they were
    (never a mixture). A run that diverges keeps its samples up to the divergence with
    ``allow_unstable_step = true`` and its summary says ``"status": "diverged ..."``. A run that fails
    otherwise (an FMU error, or a divergence without ``allow_unstable_step``) does not take the other
    runs with it: its summary says ``"status": "failed ...: <reason>"``, its CSV holds the samples
    before the failure, and the set is published with the other runs' results; only when every run
    failed is nothing published (MasterError, naming each run). A finite run that is unstable
    (:func:`assess`) says ``"status": "unstable: ..."``; the caller decides the exit status
    (:func:`run_failures`, :func:`failed_runs`). ``mat``: also write each run as ``<run>.mat``
    (:func:`write_mat`), published with the other files.
    """
    target = ResultsTarget(Path(out_dir))
    target.check()                       # a foreign or unusable --out is refused before any work
    out_dir = target.requested
    if any(c.builtin for r in scen.runs for c in scen.system_of(r).components):
        fmu_dir = ensure_fmus(fmu_dir, quiet=quiet)
    else:                        # only the user's FMUs: build nothing
        fmu_dir = Path(fmu_dir) if fmu_dir is not None else default_fmu_dir()
    t_stop = scen.stop if stop is None else stop
    transient = min(scen.transient, 0.5 * (t_stop - scen.start))
    from . import procs
    procs.remove_stale()
    # a second SIGINT/SIGTERM, or a run past experiment.timeout that never returns from an FMU's call,
    # ends the process at once: the stage goes, nothing is published (docs/results.md)
    watch = procs.Watchdog(kept=f"the previous results in {out_dir} are untouched")
    with watch, target.locked():
        stage = target.new_stage()
        try:
            with procs.removing(stage):
                summaries = _run_all(scen, stage, out_dir, fmu_dir, quiet, t_stop, transient, warn, mat, watch)
                plottable = not any("note" in s for s in summaries.values())   # the figures need the roles' signals
                if (scen.figures if figures is None else figures) and plottable:
                    from .plots import plot_results
                    plot_results(stage)
                with procs.critical():
                    target.publish(stage)
        finally:
            procs.remove_tree(stage)
    return summaries


@dataclass(frozen=True)
class RunOutcome:
    """One run co-simulated by :func:`simulate_run`: its samples (``result``), ``status``
    (``completed``, ``diverged at t = ... s: <reason>`` or ``unstable: <reason>``), ``summary``
    (summary.json's entry, with status, samples and performance), the divergence time (None if it did
    not diverge) and the system it ran."""

    result: object                  # cosim.master.CosimResult
    status: str
    summary: dict
    diverged_at: float | None
    system: RunSystem


def prepare_run(scen: Scenario, run, fmu_dir: Path, warn=None, pool=None, fmu_remap=None):
    """(RunSystem, Master) of one run, its system checked (InvalidSystem names the scenario and run).

    Users' FMU files are checked as ours are (a damaged binary is refused before anything loads it). An
    override (``--set``, :meth:`Scenario.with_overrides`) of a value that no component takes is an error;
    the scenario's values that a user's FMU has no variable for (its model may not need them: a simple
    plant without the paper's wall.P) are listed through ``warn``; our FMUs take every value of their
    role (their identity is checked)."""
    rs = run_system(scen, run, fmu_dir, fmu_remap)
    where = f"{scen.path}: run '{run.name}'"
    m = Master(rs.instances, rs.connections, rs.record, algorithm=scen.algorithm, warn=warn,
               allow_unconnected=rs.allow_unconnected, pool=pool, where=where)
    problems = []
    try:
        m.check()
    except InvalidSystem as exc:
        problems += exc.problems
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
    if problems:
        raise InvalidSystem(problems, where=where)
    say = warn or (lambda msg: print(msg, file=sys.stderr))
    roles = {v: k for k, v in rs.roles.items()}
    for n, keys in rs.not_taken.items():
        if n in rs.user_fmus:
            say(f"{where}: component '{n}' ({names[n].fmu}) does not take {len(keys)} of the scenario's values "
                f"for the {roles.get(n)} role (it has no variable of that name; they have no effect): "
                f"{', '.join(keys[:12])}{' ...' if len(keys) > 12 else ''}")
    return rs, m


def simulate_run(scen: Scenario, run, fmu_dir: Path, *, stop: float | None = None, warn=None, pool=None,
                 keep_diverged: bool | None = None, progress: bool = False, prepared=None,
                 quiet: bool = True, fmu_remap=None) -> RunOutcome:
    """Co-simulate one run of a scenario through its system (any ``[system]``: the paper loop, thrusters
    and sensors, multi-rate components) and summarize it: the one path of ``subcontact run``,
    :func:`subcontact.run` and every run of ``subcontact sweep``.

    ``pool``: a :class:`~subcontact.cosim.master.InstancePool` (a sweep worker's: instances reused with
    fmi2Reset). ``keep_diverged`` (default: the scenario's ``allow_unstable_step``): a divergence keeps
    the samples before it and gives status ``diverged at ...``; otherwise MasterError propagates.
    ``prepared``: (RunSystem, Master) from :func:`prepare_run`; ``fmu_remap``: see :func:`fmu_path`."""
    t_stop = scen.stop if stop is None else stop
    transient = min(scen.transient, 0.5 * (t_stop - scen.start))
    rs, master = (prepared if prepared is not None
                  else prepare_run(scen, run, fmu_dir, warn=warn, pool=pool, fmu_remap=fmu_remap))
    keep = scen.allow_unstable_step if keep_diverged is None else keep_diverged
    status, t_div = "completed", None
    try:
        res = master.run(scen.start, t_stop, scen.step, decimation=scen.decimation, progress=progress,
                         progress_desc=f"{scen.name}/{run.name}")
    except MasterError as exc:
        part = exc.partial
        if not (keep and part is not None) or isinstance(exc, RunTimeout):
            raise
        res = part
        t_div = float(exc.time) if exc.time is not None else math.nan
        status = f"diverged at t = {exc.time:.9g} s: {exc}"
        if not quiet:   # the reason: the FMU's own [Error] line, printed as it came
            print(f"{scen.name}/{run.name}: diverged at t = {exc.time:.9g} s; keeping the {len(part.data)} "
                  f"samples before it", file=sys.stderr)
    summary = summarize(res.columns, res.data, transient)
    thr = thruster_summary(res.columns, res.data, transient)
    if thr:
        summary["thrusters"] = thr
    if status == "completed":
        status = assess(scen, run, summary, res.columns, res.data) or status
    summary["status"] = status
    summary["samples"] = int(len(res.data))
    if res.notes:
        summary["notes"] = list(res.notes)       # e.g. a fresh instance where an FMU refused fmi2Reset
    summary["performance"] = {
        "steps": res.steps, "wall_time_s": res.wall_time,
        "us_per_step": 1e6 * res.wall_time / res.steps if res.steps else None,
        "real_time_factor": (res.steps * scen.step) / res.wall_time if res.wall_time else None,
        "step_loop": master.executor}          # "compiled" (the default) or "python" (cosim/_executor.py)
    if master.executor_reason:
        summary["performance"]["step_loop_reason"] = master.executor_reason
    return RunOutcome(res, status, summary, t_div, rs)


def mat_name(column: str) -> str:
    """The MATLAB variable name of a result column: ``q.z`` -> ``q_z`` (letters, digits, ``_``)."""
    import re
    name = re.sub(r"\W", "_", column, flags=re.ASCII)
    return name if name[:1].isalpha() else f"v_{name}"


def write_mat(path: Path, columns, data: np.ndarray, units: dict) -> None:
    """One run as a MATLAB file (scipy.io.savemat, format 5): a column vector per signal under
    :func:`mat_name` of its column (``time`` first), plus ``columns`` (the CSV's column names, a cell
    array), ``units`` (their units, in the same order) and ``variables`` (the MATLAB names)."""
    from scipy.io import savemat
    names = [mat_name(c) for c in columns]
    if len(set(names)) != len(names):
        raise ValueError(f"{path.name}: two columns map to one MATLAB name: {sorted(names)}")
    content = {n: np.ascontiguousarray(data[:, i], dtype=float).reshape(-1, 1) for i, n in enumerate(names)}
    content["columns"] = np.array(list(columns), dtype=object)
    content["units"] = np.array([units.get(c, "") for c in columns], dtype=object)
    content["variables"] = np.array(names, dtype=object)
    atomic_write(path, lambda fh: savemat(fh, content, format="5", oned_as="column"), mode="wb")


def _run_all(scen, stage, out_dir, fmu_dir, quiet, t_stop, transient, warn, mat=False, watch=None) -> dict:
    summaries, files, fmus_used, units, failed = {}, {}, {}, {}, {}
    prepared = {run.name: prepare_run(scen, run, fmu_dir, warn=warn)   # every run's system is checked
                for run in scen.runs}                                 # before the first one starts
    for run in scen.runs:
        rs = prepared[run.name][0]
        instances, record = rs.instances, rs.record
        est = (t_stop - scen.start) / scen.step * 1.5e-4
        if watch is not None:
            watch.limit(scen.timeout, f"run '{run.name}' of {scen.path}")
        try:
            out = simulate_run(scen, run, fmu_dir, stop=t_stop, prepared=prepared[run.name],
                               progress=(not quiet and est > 2.0), quiet=quiet)
            res, summary = out.result, out.summary
        except MasterError as exc:
            # this run's FMU failed, it diverged without allow_unstable_step, or it ran past experiment.timeout:
            # the other runs go on
            failed[run.name] = exc
            res, summary = _failed_run(exc, rs, transient)
            if not quiet:
                print(f"{scen.name}/{run.name}: {summary['status']}; going on with the other runs", file=sys.stderr)
        finally:
            if watch is not None:
                watch.limit(None)
        write_csv_atomic(stage / f"{run.name}.csv", res.columns, res.data)
        summaries[run.name] = summary
        files[run.name] = str(Path(out_dir) / f"{run.name}.csv")
        fmus_used[run.name] = {i.name: {"file": str(i.fmu), "sha256": _sha256(i.fmu),
                                        "user_fmu": i.name in rs.user_fmus,
                                        "compiled_modules": len(compiled_modules_in_fmu(i.fmu))}
                               for i in instances}
        units.update(record_units(instances, record))
        if mat:
            write_mat(stage / f"{run.name}.mat", res.columns, res.data, units)
    if failed and len(failed) == len(scen.runs):     # nothing to keep: the previous results stay
        if len(failed) == 1:
            raise next(iter(failed.values()))
        raise MasterError("; ".join(f"run '{n}': {e}" for n, e in failed.items()))
    write_json_atomic(stage / "summary.json", summaries)
    meta = {"units": units, "scenario": scen.resolved(), "stop_used": t_stop,
            "transient_used": transient, "versions": _versions(), "fmus": fmus_used, "files": files}
    write_json_atomic(stage / "metadata.json", meta)
    return summaries


def _g(x) -> str:
    """A settling time for the table: "n/a" where it is undefined (no initial error to settle from, key
    absent), "not settled" where the error was still outside the band at the end (nan), docs/metrics.md."""
    if x is None:
        return "n/a"
    if isinstance(x, float) and not math.isfinite(x):
        return "not settled"
    return f"{x:.4g}"


def _n(x, fmt) -> str:
    return "n/a" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, fmt)


def format_summary(summaries: dict) -> str:
    """The summary table; a run that did not complete normally is marked (status column, and a
    '!' after its name) and its values are the last finite ones."""
    rows = [("run", "status", "lambda err end [N]", "max|lambda err| after transient [N]", "t_s lambda 2% [s]",
             "z err end [m]", "theta err end [deg]", "t_s z 2% [s]", "RMS z err [m]", "us/step")]
    thr = any("thrusters" in s for s in summaries.values())
    if thr:      # saturation and chattering of the thrusters (the sweep's metrics)
        rows[0] = rows[0][:-1] + ("saturated [% time]", "thrust TV [kN/s]", rows[0][-1])

    def thr_cells(s):
        if not thr:
            return ()
        m = s.get("thrusters", {})
        sat = m.get("saturation_fraction")
        tv = m.get("thrust_tv")
        return (_n(None if sat is None else 100.0 * sat, ".3g"), _n(None if tv is None else tv / 1e3, ".3g"))
    for name, s in summaries.items():
        if "note" in s:
            rows.append((name,) + ("-",) * (len(rows[0]) - 2 - 2 * thr) + thr_cells(s)
                        + (_n(s.get('performance', {}).get('us_per_step'), ".1f"),))
            continue
        st = s.get("status", "completed")
        ok = st == "completed"
        rows.append((
            name if ok else f"{name}!",
            "completed" if ok else st.split(":")[0].split(" at ")[0].upper(),
            _n(s['final_error']['lambda'], ".4g"),
            _n(s['max_abs_lambda_error_after_transient'], ".4g"),
            _g(s['settling_time_2pct'].get('lambda')),
            _n(s['final_error']['q.z'], ".3g"),
            _n(math.degrees(s['final_error']['q.theta']) if s['final_error']['q.theta'] is not None else None, ".3g"),
            _g(s['settling_time_2pct'].get('q.z')),
            _n(s['rms_error']['q.z'], ".3g"),
            *thr_cells(s),
            _n(s.get('performance', {}).get('us_per_step'), ".1f"),
        ))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    table = "\n".join("  ".join(c.rjust(w) for c, w in zip(r, widths)) for r in rows)
    # a divergence's reason was printed when the FMU logged it, and summary.json keeps it: not again here
    bad = [b.split(" s: ", 1)[0] + " s (reason: the FMU's message above; summary.json)" if ": diverged at t = " in b
           else b for b in run_failures(summaries)]
    return table + "".join(f"\n! {b}" for b in bad)
