"""Command line: ``subcontact build | run | validate | list | plot | compare | sweep | export-ssp |
crosscheck | crosscheck-export | reference-files | bench`` (``subcontact COMMAND --help`` for each).

Exit status: 0 success, 1 failed run, 2 bad usage or bad scenario; always a one-line reason on stderr.
Each branch calls a library function; nothing here computes.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from .timegrid import grid_problem, whole_steps

__all__ = ["main"]


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # exit 2 with one line
        self.print_usage(sys.stderr)
        print(f"subcontact: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def _fail(code: int, msg: str) -> int:
    """Print the one-line reason (newlines folded, echoed values shortened) and return the exit status."""
    from .core.textfile import clip
    line = " | ".join(ln.strip() for ln in str(msg).splitlines() if ln.strip())
    print(f"subcontact: error: {clip(line, 2000)}", file=sys.stderr)
    return code


def _os_reason(exc: OSError) -> str:
    """'FILE: reason' of an OSError (the file it concerns, as the system reported it)."""
    where = f"{exc.filename}" + (f" -> {exc.filename2}" if exc.filename2 else "") if exc.filename else ""
    return f"{where}: {exc.strerror or exc}" if where else str(exc.strerror or exc)


class _Terminated(BaseException):
    """SIGTERM (what `timeout`, schedulers and `kill` send): unwind so that temporary files are removed."""


def _on_sigterm(signum, frame):
    raise _Terminated


class _Usage(Exception):
    """Bad usage or a bad scenario: main() prints the reason and exits 2."""


def _scenario(a):
    """The scenario of a command (``a.scenario`` with ``a.set`` overrides), with its --run and --stop
    options checked against it; raises _Usage."""
    from .resources import scenario_path
    from .scenario import ScenarioError, load_scenario
    try:
        if str(a.scenario).endswith(".ssp"):          # an SSP archive: its system, in our master
            import atexit
            import shutil
            import tempfile

            from .ssp import ssp_scenario
            work = tempfile.mkdtemp(prefix="subcontact-ssp-")
            atexit.register(shutil.rmtree, work, True)
            scen = ssp_scenario(a.scenario, work, scenario=getattr(a, "with_scenario", None), overrides=a.set,
                                tear=getattr(a, "tear", None) or ())
        else:
            if getattr(a, "with_scenario", None):
                raise _Usage("--scenario is for running an SSP archive: subcontact run SYSTEM.ssp --scenario FILE")
            if getattr(a, "tear", None):
                raise _Usage("--tear is for running an SSP archive (a scenario tears a loop with delayed = true "
                             "on the connection): subcontact run SYSTEM.ssp --tear FROM->TO")
            p = scenario_path(a.scenario)
            import os
            if not os.path.exists(p) and len(p.parts) == 1 and p.suffix == "":
                from .resources import shipped_scenarios
                raise _Usage(f"{a.scenario}: no such scenario file, and no shipped scenario of that name "
                             f"(shipped: {', '.join(q.stem for q in shipped_scenarios())})")
            scen = load_scenario(p, overrides=a.set)
    except ScenarioError as exc:
        raise _Usage(str(exc)) from None
    run = getattr(a, "run", None)
    if run and run not in {r.name for r in scen.runs}:
        raise _Usage(f"--run {run!r}: no such run in {a.scenario}; runs: {', '.join(r.name for r in scen.runs)}")
    stop = getattr(a, "stop", None)
    if stop is not None:
        if not (scen.start < stop <= scen.stop):
            longer = (f"; to run past the scenario's stop, set it: --set experiment.stop={stop:g}"
                      if stop > scen.stop else "")
            raise _Usage(f"--stop {stop:g} must be in ({scen.start:g}, {scen.stop:g}] (the scenario's "
                         f"experiment.start and experiment.stop){longer}")
        if whole_steps(scen.start, stop, scen.step) is None:
            raise _Usage(f"--stop {stop}: {grid_problem(scen.start, stop, scen.step)}")
    return scen


def _default_out(a, scen) -> Path:
    """The results directory when --out is not given, named after what the user ran: results/<scenario
    name> for a scenario, results/ssp/<file name without .ssp> for an SSP archive (never the name of the
    scenario the archive was exported from: that is the scenario's own directory)."""
    if str(a.scenario).endswith(".ssp"):
        stem = "".join(ch if ch.isalnum() or ch in "_-." else "_" for ch in Path(a.scenario).name[:-4])
        return Path("results") / "ssp" / (stem.lstrip(".") or "_")
    return Path("results") / scen.name


def _not_a_directory(path: Path, what: str):
    """_Usage unless path is a directory or does not exist yet."""
    if path.exists() and not path.is_dir():
        raise _Usage(f"{what} {path}: exists and is not a directory")


def _new_file(path: Path, what: str):
    """_Usage if path is an existing directory (or its parent is a file)."""
    if path.is_dir():
        raise _Usage(f"{what} {path}: is a directory; give a file name")
    if path.parent.exists() and not path.parent.is_dir():
        raise _Usage(f"{what} {path}: {path.parent} is not a directory")


def _cmd_build(a) -> int:
    from .accel import compiled_modules_in_fmu
    from .build import build_all
    from .build import fmi_layer
    _not_a_directory(Path(a.out), "--out")
    for model, path in build_all(Path(a.out), pure=a.pure, export=a.export).items():
        n = len(compiled_modules_in_fmu(path))
        layer = "our FMI layer" if fmi_layer(path) == "subcontact" else "pythonfmu 0.7.0's FMI binary"
        print(f"{model}: {path} ({f'{n} modules compiled with Cython' if n else 'pure Python'}) [{layer}]")
    return 0


def _timeout_option(a):
    """--timeout SECONDS as the override experiment.timeout (checked here, to name the option)."""
    t = getattr(a, "timeout", None)
    if t is None:
        return
    if not (t > 0.0 and math.isfinite(t)):
        raise _Usage(f"--timeout {t}: must be a number of seconds > 0")
    a.set = list(a.set) + [f"experiment.timeout={t!r}"]


def _cmd_run(a) -> int:
    from .cosim.master import MasterError
    from .cosim.system import InvalidSystem
    from .fmustore import FMUError
    from .pipeline import run_scenario
    from .report import failed_runs, format_summary, run_failures
    from .results import ResultsDirError

    _timeout_option(a)
    scen = _scenario(a)
    if a.run:
        scen = _only_run(scen, a.run)
    out = Path(a.out) if a.out else _default_out(a, scen)
    try:
        summaries = run_scenario(scen, out, fmu_dir=Path(a.fmus) if a.fmus else None, quiet=a.quiet,
                                 stop=a.stop, figures=(False if a.no_figures else None), mat=a.mat)
    except (FMUError, ResultsDirError, InvalidSystem) as exc:
        return _fail(2, str(exc))
    except MasterError as exc:
        return _fail(1, f"run failed: {exc}")
    except OSError as exc:
        return _fail(2, f"run failed: {_os_reason(exc)}")
    except KeyboardInterrupt:
        return _fail(1, "interrupted; no partial result file was written")
    except _Terminated:
        _fail(143, "terminated (SIGTERM); no partial result file was written")
        raise
    if not a.quiet:
        print(format_summary(summaries))
    figs = sorted(p.name for p in out.glob("fig*.png")) if scen.figures and not a.no_figures else []
    print(f"results: {out.resolve()} (CSV{' and .mat' if a.mat else ''} per run, summary.json, metadata.json"
          f"{', figures ' + ' '.join(figs) if figs else ''})")
    bad, failed = run_failures(summaries), failed_runs(summaries)
    if failed or (bad and not scen.allow_unstable_step):
        hint = ("" if not set(bad) - set(failed) else
                "; set experiment.allow_unstable_step = true to study an unstable run")
        return _fail(1, f"{'; '.join(bad)} (results written{', with the other runs' if failed else ''}{hint})")
    return 0


def _only_run(scen, name: str):
    """The scenario with only its run ``name`` (validated by _scenario), named explicitly so that its
    CSV keeps its name."""
    i = [r.name for r in scen.runs].index(name)
    raw = scen.raw.get("runs")
    if not isinstance(raw, list) or len(raw) != len(scen.runs):
        return scen
    from .scenario import ScenarioError, apply_overrides_dict, scenario_from_data
    entry = dict(raw[i])
    entry["name"] = name
    try:   # the file's other values and the --set overrides as they were; metadata.json lists the one run
        return scenario_from_data(apply_overrides_dict(scen.raw, {"runs": [entry]}), scen.path, scen.overrides)
    except ScenarioError as exc:
        raise _Usage(str(exc)) from None


def _print_validation(label: str, problems: list[str], warnings: list[str]) -> None:
    head = "OK" if not problems else f"{len(problems)} problem(s)"
    print(f"{label}: {head}{f', {len(warnings)} warning(s)' if warnings else ''}")
    for pr in problems:
        print(f"  {pr}")
    for w in warnings:
        print(f"  warning: {w}")


def _cmd_validate(a) -> int:
    """The checks `run` makes of each FMU, a child process loading its binary, and fmpy's validation;
    exit 1 when an FMU has a problem (warnings: what `run` accepts)."""
    from .build import FMUS
    from .fmucheck import validate_report
    from .fmustore import FMUError, ensure_fmus

    if a.paths:                     # any FMU, optionally against a role's contract (docs/interfaces.md)
        bad = 0
        for path in a.paths:
            try:
                problems, warnings = validate_report(Path(path), role=a.role,
                                                     fmu_dir=Path(a.fmus) if a.fmus else None)
            except FMUError as exc:
                return _fail(2, str(exc))
            _print_validation(f"{path}{f' (role {a.role})' if a.role else ''}", problems,
                              warnings + (["--strict: warnings count as problems"] if a.strict and warnings else []))
            bad += len(problems) + (len(warnings) if a.strict else 0)
        return 1 if bad else 0
    if a.role:
        return _fail(2, "--role needs an FMU to check: subcontact validate PATH.fmu --role controller")

    # validate what the user points at as it is; build the default directory when needed
    fmu_dir = Path(a.fmus) if a.fmus else ensure_fmus(None)
    if not fmu_dir.is_dir():
        raise _Usage(f"--fmus {fmu_dir}: not a directory of FMUs")
    bad = 0
    for d in FMUS:
        try:
            problems, warnings = validate_report(fmu_dir / f"{d.model}.fmu", model=d.model)
        except FMUError as exc:
            raise _Usage(str(exc)) from None
        _print_validation(d.model, problems, warnings)
        bad += len(problems) + (len(warnings) if a.strict else 0)
    return 1 if bad else 0


def _cmd_describe(a) -> int:
    """The system of each run: components (role, FMU, parameters set), the step order, the connection table."""
    from .cosim.master import Master
    from .cosim.system import InvalidSystem, model_info
    from .assembly import run_system
    from .fmustore import ensure_fmus

    scen = _scenario(a)
    fmu_dir = ensure_fmus(Path(a.fmus) if a.fmus else None)
    for run in scen.runs:
        if a.run and run.name != a.run:
            continue
        rs = run_system(scen, run, fmu_dir)
        m = Master(rs.instances, rs.connections, rs.record, algorithm=scen.algorithm,
                   allow_unconnected=rs.allow_unconnected)
        try:
            order = m.check()
        except InvalidSystem as exc:
            return _fail(2, f"{scen.path}: run '{run.name}': {exc}")
        roles = {v: k for k, v in rs.roles.items()}
        print(f"run {run.name} ({scen.algorithm}; order: {' -> '.join(order)})")
        # the scenario's values for each role (docs/interfaces.md) that its component has no variable for
        missed = {name: list(rs.not_taken.get(name, ())) for name in rs.roles.values()}
        for i in rs.instances:
            n_missed = len(missed.get(i.name, ()))
            untaken = f", {n_missed} role values not taken (--values lists them)" if n_missed and not a.values else ""
            print(f"  {i.name}: {roles.get(i.name, 'no role')}, {i.fmu} ({len(i.start_values)} values set{untaken})")
            if a.values:
                for k, v in i.start_values.items():
                    print(f"      {k} = {v!r}")
        if a.values:
            for name, keys in missed.items():
                if keys:
                    print(f"  not taken by {name} ({roles[name]}; its FMU has no such variable): {', '.join(keys)}")
        rows = [("source", "destination", "unit", "delayed")]
        for c in rs.connections:
            inst = next(x for x in rs.instances if x.name == c.split("src")[0])
            rows.append((c.src, c.dst, model_info(inst.fmu).unit_of(c.split("src")[1]) or "-",
                         "yes" if c.delayed else ""))
        w = [max(len(r[k]) for r in rows) for k in range(4)]
        for r in rows:
            print("    " + "  ".join(x.ljust(n) for x, n in zip(r, w)).rstrip())
    return 0


def _cmd_build_fmu(a) -> int:
    from .userfmu import UserFmuError, build_user_fmu
    try:
        path, problems = build_user_fmu(a.script, a.out, role=a.role, overwrite=a.overwrite,
                                        project_files=a.file)
    except UserFmuError as exc:
        return _fail(2, str(exc))
    role = f", role {a.role}" if a.role else ""
    print(f"{path}: {'valid (fmpy: 0 problems' + role + ')' if not problems else str(len(problems)) + ' problem(s)'}")
    for pr in problems:
        print(f"  {pr}")
    return 1 if problems else 0


def _cmd_list(a) -> int:
    from .build import FMUS
    from .resources import data_root, shipped_scenarios, shipped_sweeps
    from .scenario import ScenarioError, load_scenario

    print("scenarios (run one by name: subcontact run NAME):")
    for p in shipped_scenarios():
        try:
            s = load_scenario(p)
            print(f"  {p.stem}: {s.description}")
        except ScenarioError as exc:
            print(f"  {p.stem}: INVALID: {exc}")
    print(f"  (files in {data_root() / 'scenarios'})")
    from .sweep import SweepError, describe_sweep
    print("sweeps (run one by name: subcontact sweep NAME):")
    for p in shipped_sweeps():
        try:
            print(f"  {p.stem}: {describe_sweep(p)}")
        except SweepError as exc:
            print(f"  {p.stem}: INVALID: {exc}")
    print(f"  (files in {data_root() / 'sweeps'})")
    print("FMUs:")
    for d in FMUS:
        print(f"  {d.model} ({d.script})")
    return 0


def _cmd_plot(a) -> int:
    from .plots import plot_results
    from .results import ResultsReadError, marker_problem, read_marker, record_files
    d = Path(a.results_dir)
    if not (d / "metadata.json").is_file():
        return _fail(2, f"{d}: not a results directory (no metadata.json)")
    if read_marker(d) is None:
        return _fail(2, f"{d}: not a results directory that subcontact wrote ({marker_problem(d)}); "
                        f"refusing to write figures there")
    try:
        written = plot_results(d)
        record_files(d, written)
        for p in written:
            print(p)
    except ResultsReadError as exc:  # a damaged metadata.json or CSV
        return _fail(2, f"{d}: cannot read the results: {exc}")
    except OSError as exc:
        return _fail(2, f"{d}: cannot write the figures: {_os_reason(exc)}")
    return 0


def _cmd_compare(a) -> int:
    from .plots import compare_figure
    signals = [x.strip() for x in a.signals.split(",") if x.strip()]
    if not signals:
        return _fail(2, "--signals: give at least one column name, e.g. --signals lambda,q.z")
    out = Path(a.out)
    if out.suffix.lower() not in (".png", ".pdf", ".svg"):
        return _fail(2, f"--out {out}: the figure file must end in .png, .pdf or .svg")
    try:
        fig, drawn = compare_figure([Path(d) for d in a.results_dirs], signals,
                                    runs=[x.strip() for x in a.runs.split(",")] if a.runs else None)
    except ValueError as exc:
        return _fail(2, str(exc))
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        from .results import save_figure_atomic
        save_figure_atomic(fig, out)
    except OSError as exc:
        return _fail(2, f"cannot write {out}: {exc.strerror or exc}")
    print(f"{out} ({sum(len(v) for v in drawn.values())} lines in {len(signals)} panel(s))")
    return 0


def _cmd_sweep(a) -> int:
    from .cosim.master import MasterError
    from .fmustore import FMUError
    from .resources import sweep_path
    from .sweep import SweepError, check_dask_address, format_report, load_sweep, run_sweep
    if a.workers is not None and a.workers < 1:
        raise _Usage(f"--workers {a.workers}: must be >= 1")
    if a.workers is not None and a.dask is not None:
        raise _Usage("--workers and --dask: give one executor (the Dask cluster has its own workers)")
    if a.dask is not None:
        try:
            check_dask_address(a.dask)
        except SweepError as exc:
            raise _Usage(str(exc)) from None
    if not (a.checkpoint > 0.0 and math.isfinite(a.checkpoint)):
        raise _Usage(f"--checkpoint {a.checkpoint}: must be a number of seconds > 0")
    _timeout_option(a)
    import signal

    termed = []

    def _term(signum, frame):
        # SIGTERM ends a sweep like Ctrl-C (the master defers both to between steps, never raising inside
        # an FMU, then calls this): the table keeps the finished runs; exit 128 + SIGTERM as `run` does
        termed.append(signum)
        raise KeyboardInterrupt
    old_term = signal.signal(signal.SIGTERM, _term)
    try:
        sw = load_sweep(sweep_path(a.sweep), overrides=a.set)
        out = Path(a.out) if a.out else Path("results") / "sweeps" / sw.name
        report = run_sweep(sw, out, workers=a.workers, dask=a.dask, fmu_dir=Path(a.fmus) if a.fmus else None,
                           progress=not a.quiet, plots=not a.no_plots, checkpoint_s=a.checkpoint)
        import pandas as pd
        print(format_report(sw, report, pd.read_parquet(report["table"])))
        return 0
    except SweepError as exc:
        raise _Usage(str(exc)) from None
    except FMUError as exc:
        return _fail(2, str(exc))
    except MasterError as exc:
        return _fail(1, f"sweep failed: {exc}")
    except OSError as exc:
        return _fail(2, f"sweep failed: {_os_reason(exc)}")
    except KeyboardInterrupt:
        how = "terminated (SIGTERM)" if termed else "interrupted"
        return _fail(128 + signal.SIGTERM if termed else 1,
                     f"{how}; the table holds every run finished so far; run the same command again to resume")
    finally:
        signal.signal(signal.SIGTERM, old_term)


def _cmd_reffiles(a) -> int:
    from .reffiles import make_reference_files
    from .fmustore import FMUError, ensure_fmus
    try:
        for p in make_reference_files(ensure_fmus(Path(a.fmus) if a.fmus else None)):
            print(p)
    except FMUError as exc:
        return _fail(2, str(exc))
    return 0


def _cmd_export_ssp(a) -> int:
    from .ssp import export_ssp
    from .fmustore import FMUError
    scen = _scenario(a)
    if not str(a.out).endswith(".ssp"):
        return _fail(2, f"{a.out}: the output file must end in .ssp")
    _new_file(Path(a.out), "export-ssp:")
    try:
        print(export_ssp(scen, Path(a.out), run=a.run, fmu_dir=Path(a.fmus) if a.fmus else None))
    except FMUError as exc:
        return _fail(2, str(exc))
    except OSError as exc:
        return _fail(2, f"export-ssp failed: {_os_reason(exc)}")
    if a.run is None and len(scen.runs) > 1:
        print(f"note: exported run '{scen.runs[0].name}' only (the first of {len(scen.runs)}: "
              f"{', '.join(r.name for r in scen.runs)}); choose another with --run NAME", file=sys.stderr)
    return 0


def _cmd_crosscheck(a) -> int:
    from .crosscheck import TOOLS, crosscheck, format_table
    scen = _scenario(a)
    tools = [t.strip() for t in a.tools.split(",") if t.strip()]
    bad = [t for t in tools if t not in TOOLS]
    if bad or not tools:
        return _fail(2, f"--tools: unknown tool(s) {', '.join(bad) or '(none given)'}; known: {', '.join(TOOLS)}")
    if "jacobi" != scen.algorithm and not a.quiet:
        print(f"note: {scen.path} uses {scen.algorithm}; the cross-check runs every tool with Jacobi "
              "(libcosim's and ecos's only scheme)", file=sys.stderr)
    from .fmustore import FMUError
    out = Path(a.out) if a.out else _default_out(a, scen) / "crosscheck.json"
    _new_file(out, "--out")
    try:
        report = crosscheck(scen, tools=tools, run=a.run, stop=a.stop,
                            fmu_dir=Path(a.fmus) if a.fmus else None, out_json=out)
    except FMUError as exc:
        return _fail(2, str(exc))
    except (RuntimeError, ValueError) as exc:
        return _fail(1, f"cross-check failed: {exc}")
    except OSError as exc:
        return _fail(2, f"cross-check failed: {_os_reason(exc)}")
    print(format_table(report))
    worst = max((r["max_rel_error"] for sig in report["tools"].values() for r in sig.values()), default=0.0)
    print(f"worst relative difference {worst:.3e}; report: {out.resolve()}")
    return 0


def _cmd_crosscheck_export(a) -> int:
    from .reffiles import crosscheck_export
    from .fmustore import FMUError, ensure_fmus
    _not_a_directory(Path(a.dir), "crosscheck-export:")
    try:
        for p in crosscheck_export(Path(a.dir), ensure_fmus(Path(a.fmus) if a.fmus else None)):
            print(p)
    except FMUError as exc:
        return _fail(2, str(exc))
    except OSError as exc:
        return _fail(2, f"crosscheck-export failed: {_os_reason(exc)}")
    return 0


def _cmd_bench(a) -> int:
    import importlib.util

    from .build import repo_root
    path = repo_root() / "benchmarks" / "run.py"
    if not path.is_file():
        return _fail(2, f"{path} not found (the benchmarks live in the source tree)")
    spec = importlib.util.spec_from_file_location("subcontact_benchmarks_run", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.main(a.args)


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="subcontact", description="Co-simulate an underwater vehicle in contact with a wall "
                "(Olguin-Diaz & Parra-Vega) from scenario files, with FMI 2.0 FMUs.")
    from . import __version__
    p.add_argument("--version", action="version", version=f"subcontact {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    what = ("build our FMUs from the sources (the plant, the three controllers, the reference generator, "
            "thrusters, sensors: subcontact list names them)")
    b = sub.add_parser("build", help=what, description=what[0].upper() + what[1:] + ".")
    b.add_argument("--out", default="build/fmus", help="output directory (default: build/fmus)")
    b.add_argument("--pure", action="store_true",
                   help="do not compile the hot modules with Cython (same results, about 2x slower)")
    b.add_argument("--export", choices=("subcontact", "pythonfmu"), default="subcontact",
                   help="FMI layer of the Linux binary: ours (default) or pythonfmu 0.7.0's stock binary, for "
                        "comparison (it needs LD_PRELOAD in native hosts and can abort at exit)")
    b.set_defaults(func=_cmd_build)
    r = sub.add_parser("run", help="co-simulate a scenario file and write results and figures")
    r.add_argument("scenario", help="scenario TOML file (e.g. my_study.toml), the name of a shipped scenario "
                   "(e.g. paper_setpoint; see subcontact list) or an SSP 1.0 archive (SYSTEM.ssp)")
    r.add_argument("--scenario", dest="with_scenario", metavar="FILE",
                   help="with SYSTEM.ssp: a scenario adding what SSP does not carry (algorithm, decimation, "
                   "vehicle, wall, initial values, references, outputs)")
    r.add_argument("--tear", action="append", default=[], metavar="FROM->TO",
                   help="with SYSTEM.ssp: tear an algebraic loop at this connection (instance.variable ends, e.g. "
                   "plant.lambda->controller.lambda): read before its source's inputs are set at each step "
                   "(repeatable; the scenario's system's delayed connections are torn by role anyway)")
    r.add_argument("--out", help="results directory (default: results/<scenario name>, for SYSTEM.ssp "
                   "results/ssp/SYSTEM)")
    r.add_argument("--quiet", action="store_true", help="no progress bar and no summary table")
    r.add_argument("--stop", type=float, help="stop earlier than the scenario's experiment.stop (s)")
    r.add_argument("--fmus", help="directory of built FMUs (default: build/fmus, built when missing or stale)")
    r.add_argument("--no-figures", action="store_true", help="do not draw the figures")
    r.add_argument("--timeout", type=float, metavar="SECONDS",
                   help="wall-clock limit of each run (experiment.timeout): a run past it fails with "
                        "\"timeout after N s\" naming the instance it is in (docs/results.md)")
    r.add_argument("--run", metavar="NAME", help="run only this [[runs]] entry of the scenario (by its name)")
    r.add_argument("--mat", action="store_true", help="also write each run as a MATLAB file, <run>.mat beside its "
                   "CSV (scipy.io.savemat: one variable per column, names with '.' as '_', plus time, columns, units)")
    r.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario value, KEY=VALUE with a TOML value (repeatable), e.g. "
                   "--set experiment.step=1e-4 --set runs.0.gains.k_d=150 --set 'experiment.algorithm=\"jacobi\"'")
    r.set_defaults(func=_cmd_run)
    v = sub.add_parser("validate", help="check FMUs (ours, or the given files) as `run` does, load each binary in a "
                                        "child process, validate with fmpy, and check a role contract")
    v.add_argument("paths", nargs="*", metavar="PATH.fmu", help="FMU files to validate (default: ours, in --fmus)")
    v.add_argument("--role", choices=("plant", "controller", "reference"),
                   help="also check each FMU in this role of the default system, as `run` would, and against "
                        "the role's contract (docs/interfaces.md)")
    v.add_argument("--fmus", help="directory of built FMUs (default: build/fmus); with PATH.fmu: our FMUs for "
                                  "the other roles")
    v.add_argument("--strict", action="store_true",
                   help="count warnings (fmpy's findings that `run` accepts) as problems (exit 1)")
    v.set_defaults(func=_cmd_validate)
    ds = sub.add_parser("describe", help="show each run's system: components, step order, connection table")
    ds.add_argument("scenario", help="scenario file, shipped scenario name or SYSTEM.ssp")
    ds.add_argument("--run", help="only this [[runs]] entry")
    ds.add_argument("--scenario", dest="with_scenario", metavar="FILE", help="with SYSTEM.ssp: see run --scenario")
    ds.add_argument("--tear", action="append", default=[], metavar="FROM->TO", help="with SYSTEM.ssp: see run --tear")
    ds.add_argument("--fmus", help="directory of built FMUs (default: build/fmus)")
    ds.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a scenario value")
    ds.add_argument("--values", action="store_true",
                    help="list the values set on each component and the role values no component took")
    ds.set_defaults(func=_cmd_describe)
    bf = sub.add_parser("build-fmu", help="build your own pythonfmu script into a valid FMU (units, dependencies, "
                        "InitialUnknowns, our FMI layer) and check it against a role contract",
                        description="Build a pythonfmu script into an FMU that validates: the role contract's units, "
                        "InitialUnknowns, our FMI layer as its Linux binary, and each output's dependencies (the "
                        "inputs it depends on within a step). pythonfmu declares none, which FMI 2.0 reads as every "
                        "output depending on every input: a plant is then an algebraic loop with any controller. "
                        "Declare them in the script with the slave class attribute dependencies = {\"q.x\": [], "
                        "\"lambda\": [\"u.X\", ...]}, or give --role, which declares the role's for the outputs "
                        "the attribute does not name (plant: q, v, q_dot, varphi on no input, lambda on u.*). "
                        "docs/interfaces.md, \"Output dependencies\".")
    bf.add_argument("script", help="pythonfmu script, e.g. examples/controller_template/pdpi_controller.py or "
                    "examples/plant_template/simple_plant.py")
    bf.add_argument("--role", choices=("plant", "controller", "reference"),
                    help="the role it is made for (units and output dependencies from its contract; contract checked)")
    bf.add_argument("--out", default=".", help="output directory (default: the current directory)")
    bf.add_argument("--file", action="append", default=[], help="extra file or folder bundled in resources/")
    bf.add_argument("--overwrite", action="store_true", help="replace an existing <Model>.fmu in --out")
    bf.set_defaults(func=_cmd_build_fmu)
    ls = sub.add_parser("list", help="list the shipped scenarios and FMUs")
    ls.set_defaults(func=_cmd_list)
    pl = sub.add_parser("plot", help="(re)draw the figures of a results directory")
    pl.add_argument("results_dir", metavar="DIR", help="a results directory written by subcontact run (or its "
                    "--out); the figures fig*.png are written into it")
    pl.set_defaults(func=_cmd_plot)
    es = sub.add_parser("export-ssp", help="write an SSP 1.0 archive of a scenario's closed loop")
    es.add_argument("scenario", help="scenario file or shipped scenario name (e.g. paper_setpoint)")
    es.add_argument("out", help="output file, e.g. paper_setpoint.ssp")
    es.add_argument("--run", help="which [[runs]] entry (default: the first)")
    es.add_argument("--fmus", help="directory of built FMUs (default: build/fmus)")
    es.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario value, KEY=VALUE with a TOML value (repeatable), e.g. "
                   "--set experiment.step=1e-4 --set runs.0.gains.k_d=150 --set 'experiment.algorithm=\"jacobi\"'")
    es.set_defaults(func=_cmd_export_ssp)
    cc = sub.add_parser("crosscheck", help="run the same closed loop in fmpy (our master), libcosim and ecos, compare")
    cc.add_argument("scenario", help="scenario file, shipped scenario name (e.g. paper_setpoint) or SYSTEM.ssp")
    cc.add_argument("--tools", default="fmpy,libcosim,ecos", help="comma-separated subset of fmpy,libcosim,ecos")
    cc.add_argument("--run", help="which [[runs]] entry (default: the first)")
    cc.add_argument("--scenario", dest="with_scenario", metavar="FILE", help="with SYSTEM.ssp: see run --scenario")
    cc.add_argument("--stop", type=float, help="stop earlier than the scenario (s)")
    cc.add_argument("--out", help="JSON report (default: crosscheck.json in the directory `run` writes by "
                    "default: results/<scenario name>/, results/ssp/SYSTEM/)")
    cc.add_argument("--fmus", help="directory of built FMUs (default: build/fmus)")
    cc.add_argument("--quiet", action="store_true")
    cc.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario value, KEY=VALUE with a TOML value (repeatable), e.g. "
                   "--set experiment.step=1e-4 --set runs.0.gains.k_d=150 --set 'experiment.algorithm=\"jacobi\"'")
    cc.set_defaults(func=_cmd_crosscheck)
    ce = sub.add_parser("crosscheck-export", help="write the FMI cross-check layout (fmus/2.0/cs/linux64/...)")
    ce.add_argument("dir", metavar="DIR", help="output directory; the tree fmus/2.0/cs/linux64/subcontact/VERSION/MODEL/ is written under it")
    ce.add_argument("--fmus", help="directory of built FMUs (default: build/fmus)")
    ce.set_defaults(func=_cmd_crosscheck_export)
    bn = sub.add_parser("bench", help="run benchmarks/run.py (arguments after -- are passed on, e.g. -- --short)")
    bn.add_argument("args", nargs=argparse.REMAINDER, help="arguments for benchmarks/run.py, after --")
    bn.set_defaults(func=_cmd_bench)
    cm = sub.add_parser("compare", help="overlay signals of several results directories in one figure")
    cm.add_argument("results_dirs", nargs="+", metavar="DIR", help="results directories (of `subcontact run`) or sweep output directories with time series (one line per row)")
    cm.add_argument("--signals", default="lambda,q.z",
                    help="comma-separated result columns, one panel each (default: lambda,q.z; angles in deg)")
    cm.add_argument("--runs", help="comma-separated run names to show (default: all runs of each directory)")
    cm.add_argument("--out", default="compare.png", help="figure file (.png, .pdf, .svg; default: compare.png)")
    cm.set_defaults(func=_cmd_compare)
    sw = sub.add_parser("sweep", help="run a sweep file (grid and/or Monte Carlo over scenario keys) into one table")
    sw.add_argument("sweep", help="sweep TOML file, e.g. sweeps/example.toml, or a shipped sweep's name, e.g. "
                    "example (`subcontact list`; schema: docs/sweeps.md)")
    sw.add_argument("--out", help="output directory (default: results/sweeps/<sweep name>); an existing one "
                    "of the same sweep is resumed")
    sw.add_argument("--workers", type=int, help="local worker processes (default: the number of cores)")
    sw.add_argument("--dask", metavar="ADDRESS", help="run on a Dask cluster: a scheduler address "
                    "(tcp://host:8786) or local:N for a LocalCluster of N processes (pip install 'subcontact[dask]')")
    sw.add_argument("--fmus", help="directory of built FMUs (default: build/fmus, built when missing or stale)")
    sw.add_argument("--quiet", action="store_true", help="no progress bar")
    sw.add_argument("--no-plots", action="store_true", help="do not draw the sweep's [[plots]]")
    sw.add_argument("--timeout", type=float, metavar="SECONDS",
                    help="wall-clock limit of each run (experiment.timeout): a run past it is a failed row, "
                         "its worker process is replaced (docs/sweeps.md)")
    sw.add_argument("--checkpoint", type=float, default=5.0, metavar="SECONDS",
                    help="rewrite the table at most every SECONDS (default 5; rows.jsonl keeps every finished row "
                         "meanwhile, and a table that takes long to write is rewritten less often)")
    sw.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a value of the base scenario for every run (like run --set), e.g. experiment.stop=1.0")
    sw.set_defaults(func=_cmd_sweep)
    rf = sub.add_parser("reference-files", help="write <Model>_in.csv, _ref.csv, _ref.opt beside each FMU's sources")
    rf.add_argument("--fmus", help="directory of built FMUs (default: build/fmus)")
    rf.set_defaults(func=_cmd_reffiles)
    return p


def main(argv=None) -> int:
    import signal
    import threading

    from .core.errors import SubcontactError
    args = build_parser().parse_args(argv)
    from . import procs
    was_standalone, procs.standalone = procs.standalone, True   # a second Ctrl-C or a hung run past its
    old_term = None                                             # limit may end this process
    if threading.current_thread() is threading.main_thread():
        old_term = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        return args.func(args)
    except _Usage as exc:
        return _fail(2, str(exc))
    except SubcontactError as exc:      # what a command did not map itself: a failed run 1, bad input 2
        from .cosim.master import MasterError
        return _fail(1 if isinstance(exc, MasterError) else 2, str(exc))
    except KeyboardInterrupt:
        return _fail(1, "interrupted")
    except _Terminated:
        if args.func is not _cmd_run:
            _fail(143, "terminated (SIGTERM)")
        return 128 + signal.SIGTERM
    except BrokenPipeError:  # e.g. `subcontact list | head`: the reader left; not an error of ours
        import os
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    finally:
        procs.standalone = was_standalone
        if old_term is not None:
            signal.signal(signal.SIGTERM, old_term)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
