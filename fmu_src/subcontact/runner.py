"""Run a scenario: co-simulate each run's FMUs with the fmpy master, write results atomically.

Results under ``out_dir``: ``<run>.csv`` per run, ``summary.json``, ``metadata.json``, figures.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import platform
import shutil
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import __version__
from .accel import compiled_modules_in_fmu
from .build import FMUS, build_all, fmu_platform_problems, source_digest
from .cosim.master import Connection, Instance, Master, MasterError
from .cosim.system import InvalidSystem
from .fmu_glue.specs import (ALGORITHM_CODES, CONTACT_MODE_CODES, PROFILE_CODES, Q_NAMES, REFERENCE_CHANNELS,
                             U_NAMES, V_NAMES)
from .loop import COLUMNS
from .scenario import Scenario, step_multiple

__all__ = ["run_scenario", "ensure_fmus", "closed_loop", "run_system", "RunSystem", "role_parameters",
           "write_csv_atomic", "column_units", "summarize"]


def default_fmu_dir() -> Path:
    from .resources import default_fmu_dir as _default
    return _default()


def ensure_fmus(fmu_dir: Path | None = None, quiet: bool = True) -> Path:
    """Build the FMUs into fmu_dir unless they exist and were built from the current sources."""
    import zipfile
    fmu_dir = Path(fmu_dir or default_fmu_dir())
    digest = source_digest()
    stale = []
    for d in FMUS:
        p = fmu_dir / f"{d.model}.fmu"
        try:
            with zipfile.ZipFile(p) as z:
                md = z.read("modelDescription.xml").decode()
            if f"+{digest}" not in md or fmu_platform_problems(p):
                stale.append(d.model)
        except (FileNotFoundError, zipfile.BadZipFile, KeyError):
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
        out.update({f"q0.{n}": x for n, x in zip(Q_NAMES, scen.q0)})
        out.update({f"v0.{n}": x for n, x in zip(V_NAMES, scen.v0)})
        return out
    return {}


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


def fmu_path(comp, fmu_dir: Path) -> Path:
    return Path(fmu_dir) / f"{comp.fmu}.fmu" if comp.builtin else Path(comp.fmu)


def run_system(scen: Scenario, run, fmu_dir: Path) -> RunSystem:
    """The system of one run as master data (instances with start values, connections, record).

    Role components get the scenario's values that their FMU has (role_parameters), then the
    component's own ``parameters`` (which must exist: the master's check says so otherwise).
    """
    from .cosim.system import InvalidSystem, model_info

    system = scen.system_of(run)
    infos = {}
    for c in system.components:
        try:
            infos[c.name] = model_info(fmu_path(c, fmu_dir))
        except InvalidSystem:
            infos[c.name] = None            # the master's check reports it with the component's name
    instances = []
    roles = {}
    for c in system.components:
        info = infos[c.name]
        start = {}
        if c.role:
            roles[c.role] = c.name
            if info is not None:
                start = {k: v for k, v in role_parameters(scen, run, c.role).items()
                         if k in info.variables and info.variables[k].causality in ("parameter", "input")}
        if c.step is not None and info is not None and "expected_step" in info.variables:
            start["expected_step"] = c.step          # the controller's own step (bound check at initialization)
        start.update(c.parameters)
        instances.append(Instance(c.name, fmu_path(c, fmu_dir), start,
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
    for c in system.components:
        if not c.role and infos[c.name] is not None:
            record += [(f"{c.name}.{v.name}", f"{c.name}.{v.name}") for v in infos[c.name].md.modelVariables
                       if v.causality == "output" and v.type == "Real"]
    return RunSystem(instances, connections, record, system.unconnected, roles,
                     frozenset(c.name for c in system.components if not c.builtin))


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


def _atomic_write(path: Path, write):
    """Write through a temporary file in the same directory and rename it into place, so a failure or
    an interrupt never leaves a truncated file where a good one was (or none was)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as fh:
            write(fh)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes files private (0600); results are ordinary files
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def write_csv_atomic(path: Path, columns, data: np.ndarray):
    """CSV with a header row, written atomically."""
    def write(fh):
        fh.write(",".join(columns) + "\n")
        np.savetxt(fh, data, delimiter=",", fmt="%.17g")
    _atomic_write(path, write)


def save_figure_atomic(fig, path: Path, dpi: int = 150):
    """Save a matplotlib figure atomically (the format from the file's suffix) and close it."""
    import matplotlib.pyplot as plt
    path = Path(path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp" + path.suffix, dir=path.parent)
        os.close(fd)
        try:
            fig.savefig(tmp, dpi=dpi, format=path.suffix.lstrip(".").lower() or "png")
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(tmp, 0o666 & ~umask)
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
    finally:
        plt.close(fig)


def write_json_atomic(path: Path, obj):
    """Strict JSON (NaN -> null), written atomically."""
    def write(fh):
        json.dump(_no_nan(obj), fh, indent=2, default=_jsonable, allow_nan=False)
        fh.write("\n")
    _atomic_write(path, write)


def _no_nan(o):
    """Strict JSON: NaN/inf (e.g. a settling time never reached) become null."""
    if isinstance(o, dict):
        return {k: _no_nan(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_no_nan(v) for v in o]
    if isinstance(o, (float, np.floating)) and not math.isfinite(o):
        return None
    return o


def _jsonable(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, (tuple, set)):
        return list(o)
    if isinstance(o, Path):
        return str(o)
    return str(o)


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


def run_scenario(scen: Scenario, out_dir: Path, fmu_dir: Path | None = None, quiet: bool = False,
                 stop: float | None = None, figures: bool | None = None, warn=None) -> dict:
    """Run every run of the scenario; returns {run name: summary}.

    All files are written to a staging directory beside ``out_dir`` and moved into ``out_dir`` only when
    every run has finished, so a failed or interrupted run leaves the previous results as they were
    (never a mixture). A run that diverges is an error, except with ``allow_unstable_step = true``: then
    its samples up to the divergence are kept and its summary says ``"status": "diverged"``.
    """
    out_dir = Path(out_dir)
    if any(c.builtin for r in scen.runs for c in scen.system_of(r).components):
        fmu_dir = ensure_fmus(fmu_dir, quiet=quiet)
    else:                        # only the user's FMUs: build nothing
        fmu_dir = Path(fmu_dir) if fmu_dir is not None else default_fmu_dir()
    t_stop = scen.stop if stop is None else stop
    transient = min(scen.transient, 0.5 * (t_stop - scen.start))
    stage = out_dir.parent / f".{out_dir.name}.partial-{os.getpid()}"
    shutil.rmtree(stage, ignore_errors=True)
    stage.mkdir(parents=True)
    try:
        summaries, files, fmus_used, units = {}, {}, {}, {}
        masters = {}
        for run in scen.runs:      # every run's system is checked before the first one starts
            rs = run_system(scen, run, fmu_dir)
            m = Master(rs.instances, rs.connections, rs.record, algorithm=scen.algorithm, warn=warn,
                       allow_unconnected=rs.allow_unconnected)
            try:
                m.check()
            except InvalidSystem as exc:
                raise InvalidSystem(exc.problems, where=f"{scen.path}: run '{run.name}'") from None
            masters[run.name] = (rs, m)
        for run in scen.runs:
            rs, master = masters[run.name]
            instances, record = rs.instances, rs.record
            est = (t_stop - scen.start) / scen.step * 1.5e-4
            status = "completed"
            try:
                res = master.run(scen.start, t_stop, scen.step, decimation=scen.decimation,
                                 progress=(not quiet and est > 2.0), progress_desc=f"{scen.name}/{run.name}")
            except MasterError as exc:
                part = exc.partial
                if not (scen.allow_unstable_step and part is not None and len(part.data) > 1):
                    raise
                res = part
                status = f"diverged at t = {exc.time:.9g} s: {exc}"
                if not quiet:
                    print(f"{scen.name}/{run.name}: {status}; keeping the {len(part.data)} samples before it",
                          file=sys.stderr)
            write_csv_atomic(stage / f"{run.name}.csv", res.columns, res.data)
            summary = summarize(res.columns, res.data, transient)
            summary["status"] = status
            summary["performance"] = {
                "steps": res.steps, "wall_time_s": res.wall_time,
                "us_per_step": 1e6 * res.wall_time / res.steps if res.steps else None,
                "real_time_factor": (res.steps * scen.step) / res.wall_time if res.wall_time else None}
            summaries[run.name] = summary
            files[run.name] = str(out_dir / f"{run.name}.csv")
            fmus_used[run.name] = {i.name: {"file": str(i.fmu), "sha256": _sha256(i.fmu),
                                            "user_fmu": i.name in rs.user_fmus,
                                            "compiled_modules": len(compiled_modules_in_fmu(i.fmu))}
                                   for i in instances}
            units.update(record_units(instances, record))
        write_json_atomic(stage / "summary.json", summaries)
        meta = {"units": units, "scenario": scen.resolved(), "stop_used": t_stop,
                "transient_used": transient, "versions": _versions(), "fmus": fmus_used, "files": files}
        write_json_atomic(stage / "metadata.json", meta)
        plottable = not any("note" in s for s in summaries.values())   # the figures need the roles' signals
        if (scen.figures if figures is None else figures) and plottable:
            from .plots import plot_results
            plot_results(stage)
        _publish(stage, out_dir)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    return summaries


def _publish(stage: Path, out_dir: Path):
    """Move the staged results into out_dir, removing the files of an earlier run there first."""
    out_dir.mkdir(parents=True, exist_ok=True)
    old = set()
    meta = out_dir / "metadata.json"
    if meta.is_file():
        try:
            old |= {Path(f).name for f in json.loads(meta.read_text()).get("files", {}).values()}
        except (ValueError, OSError, AttributeError):
            pass
    old |= {p.name for p in out_dir.glob("fig*.png")} | {"summary.json", "metadata.json"}
    if _is_our_crosscheck(out_dir / "crosscheck.json"):  # compared the old results: stale now
        old.add("crosscheck.json")
    for name in old:
        (out_dir / name).unlink(missing_ok=True)
    for p in sorted(stage.iterdir()):
        os.replace(p, out_dir / p.name)


def _is_our_crosscheck(p: Path) -> bool:
    """True if p is a cross-check report written by `subcontact crosscheck` (never remove a user's file)."""
    try:
        d = json.loads(p.read_text())
    except (OSError, ValueError):
        return False
    return isinstance(d, dict) and "tools" in d and "scenario" in d


def _g(x) -> str:
    """A settling time for the table: "n/a" where it is undefined (no initial error to settle from, key
    absent), "not settled" where the error was still outside the band at the end (nan), docs/metrics.md."""
    if x is None:
        return "n/a"
    if isinstance(x, float) and not math.isfinite(x):
        return "not settled"
    return f"{x:.4g}"


def format_summary(summaries: dict) -> str:
    rows = [("run", "lambda err end [N]", "max|lambda err| after transient [N]", "t_s lambda 2% [s]",
             "z err end [m]", "theta err end [deg]", "t_s z 2% [s]", "RMS z err [m]", "us/step")]
    for name, s in summaries.items():
        if "note" in s:
            rows.append((name,) + ("-",) * (len(rows[0]) - 2)
                        + (f"{s.get('performance', {}).get('us_per_step', float('nan')):.1f}",))
            continue
        rows.append((
            name,
            f"{s['final_error']['lambda']:.4g}",
            f"{s['max_abs_lambda_error_after_transient']:.4g}",
            _g(s['settling_time_2pct'].get('lambda')),
            f"{s['final_error']['q.z']:.3g}",
            f"{math.degrees(s['final_error']['q.theta']):.3g}",
            _g(s['settling_time_2pct'].get('q.z')),
            f"{s['rms_error']['q.z']:.3g}",
            f"{s.get('performance', {}).get('us_per_step', float('nan')):.1f}",
        ))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    return "\n".join("  ".join(c.rjust(w) for c, w in zip(r, widths)) for r in rows)
