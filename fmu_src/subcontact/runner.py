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
from pathlib import Path

import numpy as np

from . import __version__
from .accel import compiled_modules_in_fmu
from .build import FMUS, build_all, fmu_platform_problems, repo_root, source_digest
from .cosim.master import Connection, Instance, Master, MasterError
from .fmu_glue.specs import ALGORITHM_CODES, CONTACT_MODE_CODES, PROFILE_CODES, Q_NAMES, U_NAMES, V_NAMES, REFERENCE_CHANNELS
from .loop import COLUMNS
from .scenario import CONTROLLERS, Scenario

__all__ = ["run_scenario", "ensure_fmus", "closed_loop", "write_csv_atomic", "column_units", "summarize"]


def default_fmu_dir() -> Path:
    return repo_root() / "build" / "fmus"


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


def closed_loop(scen: Scenario, run, fmu_dir: Path):
    """(instances, connections, record) of the reference -> controller -> plant loop of one run."""
    fmu_dir = Path(fmu_dir)
    ref_start = {}
    for ch, p in zip(REFERENCE_CHANNELS, tuple(scen.reference.q) + (scen.reference.lam,)):
        ref_start[f"ref.{ch}.kind"] = PROFILE_CODES[p.kind]
        for f in ("value", "amplitude", "t0", "duration", "period", "phase"):
            ref_start[f"ref.{ch}.{f}"] = getattr(p, f)
    w = scen.wall
    geometry = {"wall.n.x": w.n[0], "wall.n.y": w.n[1], "wall.n.z": w.n[2], "wall.d": w.d,
                "wall.r_c.x": w.r_c[0], "wall.r_c.y": w.r_c[1], "wall.r_c.z": w.r_c[2]}
    g = run.gains
    ctrl_start = {k: v for k, v in g.__dict__.items() if k != "M_hat"}
    from .core.vehicle import DOF_NAMES
    ctrl_start.update({f"M_hat.{d}": m for d, m in zip(DOF_NAMES, g.M_hat)})
    ctrl_start.update(geometry)
    ctrl_start["expected_step"] = scen.step
    ctrl_start["expected_algorithm"] = ALGORITHM_CODES[scen.algorithm]
    plant_start = {f"vehicle.{k}": v for k, v in scen.vehicle.to_flat().items()}
    plant_start.update(geometry)
    plant_start.update({"wall.P": w.P, "wall.D": w.D, "wall.mode": CONTACT_MODE_CODES[w.mode]})
    plant_start.update({f"q0.{n}": x for n, x in zip(Q_NAMES, scen.q0)})
    plant_start.update({f"v0.{n}": x for n, x in zip(V_NAMES, scen.v0)})
    instances = [
        Instance("reference", fmu_dir / "ReferenceGenerator.fmu", ref_start),
        Instance("controller", fmu_dir / f"{CONTROLLERS[run.controller]}.fmu", ctrl_start),
        Instance("plant", fmu_dir / "SubmarinePlant.fmu", plant_start),
    ]
    con = []
    for n in Q_NAMES:
        con += [Connection(f"reference.q_d.{n}", f"controller.q_d.{n}"),
                Connection(f"reference.q_dot_d.{n}", f"controller.q_dot_d.{n}"),
                Connection(f"plant.q.{n}", f"controller.q.{n}")]
    con += [Connection(f"plant.v.{n}", f"controller.v.{n}") for n in V_NAMES]
    con += [Connection("plant.lambda", "controller.lambda"), Connection("reference.lambda_d", "controller.lambda_d")]
    con += [Connection(f"controller.u.{n}", f"plant.u.{n}") for n in U_NAMES]
    owner = {"q": "plant", "v": "plant", "q_dot": "plant", "lambda": "plant", "varphi": "plant",
             "u": "controller", "S_qp": "controller", "S_qF": "controller",
             "q_d": "reference", "q_dot_d": "reference", "lambda_d": "reference"}
    record = [(c, f"{owner[c.split('.')[0]]}.{c}") for c in COLUMNS[1:]]
    return instances, con, record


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
    fmu_dir = ensure_fmus(fmu_dir, quiet=quiet)
    t_stop = scen.stop if stop is None else stop
    transient = min(scen.transient, 0.5 * (t_stop - scen.start))
    stage = out_dir.parent / f".{out_dir.name}.partial-{os.getpid()}"
    shutil.rmtree(stage, ignore_errors=True)
    stage.mkdir(parents=True)
    try:
        summaries, files, fmus_used = {}, {}, {}
        for run in scen.runs:
            instances, con, record = closed_loop(scen, run, fmu_dir)
            master = Master(instances, con, record, algorithm=scen.algorithm, warn=warn)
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
                                            "compiled_modules": len(compiled_modules_in_fmu(i.fmu))}
                                   for i in instances}
        write_json_atomic(stage / "summary.json", summaries)
        meta = {"units": column_units(), "scenario": scen.resolved(), "stop_used": t_stop,
                "transient_used": transient, "versions": _versions(), "fmus": fmus_used, "files": files}
        write_json_atomic(stage / "metadata.json", meta)
        if (scen.figures if figures is None else figures):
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
