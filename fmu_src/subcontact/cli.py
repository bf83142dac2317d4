"""Command line: ``subcontact build | run | validate | list | plot | compare | sweep | score | export-ssp |
crosscheck | crosscheck-export | reference-files | bench`` (``subcontact COMMAND --help`` for each).

Exit status: 0 success, 1 failed run, 2 bad usage or bad scenario; always a one-line reason on stderr.
Each branch calls a library function; nothing here computes.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .cli_common import Terminated as _Terminated
from .cli_common import Usage as _Usage
from .cli_common import fail as _fail
from .cli_common import on_sigterm as _on_sigterm
from .cli_common import os_reason as _os_reason
from .cli_common import timeout_option as _timeout_option
from .cli_studies import cmd_score as _cmd_score
from .cli_studies import cmd_sweep as _cmd_sweep
from .timegrid import grid_problem, whole_steps

__all__ = ["main"]


def _scenario(a):
    """The scenario of a command (``a.scenario`` with ``a.set`` overrides), with its --run and --stop
    options checked against it; raises _Usage."""
    from .resources import scenario_path
    from .scenario import ScenarioError, check_figure_texts, load_scenario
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
        check_figure_texts(scen)
    except ScenarioError as exc:
        raise _Usage(exc) from None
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
    from .build import build_all, fmi_layer, fmu_kind, standalone_status
    if a.fmi == "3":
        return _cmd_build3(a)
    kind = "python" if a.python else "standalone"
    if not a.python and (a.pure or a.export != "subcontact"):
        raise _Usage(f"{'--pure' if a.pure else '--export ' + a.export} is an option of Python FMUs: add --python")
    a.out = a.out or ("build/fmus-python" if a.python else "build/fmus")
    _not_a_directory(Path(a.out), "--out")
    if kind == "standalone":
        for model, why in standalone_status().items():
            if why:
                print(f"{model}: no standalone build yet ({why}): building its Python FMU", file=sys.stderr)
    for model, path in build_all(Path(a.out), pure=a.pure, export=a.export, kind=kind).items():
        if fmu_kind(path) == "standalone":
            import zipfile
            with zipfile.ZipFile(path) as z:
                plats = sorted({n.split("/")[1] for n in z.namelist() if n.startswith("binaries/")})
            print(f"{model}: {path} (standalone C, no Python needed; binaries: {', '.join(plats)})")
            continue
        n = len(compiled_modules_in_fmu(path))
        layer = "our FMI layer" if fmi_layer(path) == "subcontact" else "pythonfmu 0.7.0's FMI binary"
        print(f"{model}: {path} ({f'{n} modules compiled with Cython' if n else 'pure Python'}) [{layer}]")
    return 0


def _cmd_build3(a) -> int:
    from .build_fmi3 import FMI3_DEFAULT_OUT, build_all3
    if a.python:
        return _cmd_build3_python(a)
    if a.pure or a.export != "subcontact":
        raise _Usage(f"{'--pure' if a.pure else '--export ' + a.export} is an option of Python FMUs: add --python")
    a.out = a.out or FMI3_DEFAULT_OUT
    _not_a_directory(Path(a.out), "--out")
    import zipfile
    for model, path in build_all3(Path(a.out)).items():
        with zipfile.ZipFile(path) as z:
            plats = sorted({n.split("/")[1] for n in z.namelist() if n.startswith("binaries/")})
        print(f"{model}: {path} (FMI 3.0, standalone C; binaries: {', '.join(plats)})")
    return 0


def _cmd_build3_python(a) -> int:
    from .accel import compiled_modules_in_fmu
    from .python_fmi3 import PLATFORM3, PYTHON3_DEFAULT_OUT, build_all_python3
    if a.pure or a.export != "subcontact":
        raise _Usage(f"--fmi 3 --python: {'--pure' if a.pure else '--export ' + a.export} applies to FMI 2.0 Python "
                     f"FMUs only (the FMI 3.0 ones carry our FMI 3 layer and the compiled glue)")
    a.out = a.out or PYTHON3_DEFAULT_OUT
    _not_a_directory(Path(a.out), "--out")
    for model, path in build_all_python3(Path(a.out)).items():
        n = len(compiled_modules_in_fmu(path))
        print(f"{model}: {path} (FMI 3.0, Python: {f'{n} modules compiled with Cython' if n else 'pure Python'}; "
              f"our FMI 3 layer; binaries: {PLATFORM3})")
    return 0


def _cmd_run(a) -> int:
    from .cosim.master import MasterError
    from .cosim.system import InvalidSystem
    from .fmustore import FMUError
    from .pipeline import run_and_publish
    from .report import format_summary
    from .results import ResultsDirError

    _timeout_option(a)
    scen = _scenario(a)
    if a.run:
        scen = _only_run(scen, a.run)
    out = Path(a.out) if a.out else _default_out(a, scen)
    try:
        res = run_and_publish(scen, out, Path(a.fmus) if a.fmus else None, quiet=a.quiet, stop=a.stop,
                              figures=(False if a.no_figures else None), mat=a.mat,
                              kind="python" if a.python else "standalone")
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
        print(format_summary(res.summaries(), res.statuses()))
    figs = sorted(p.name for p in out.glob("fig*.png")) if scen.figures and not a.no_figures else []
    print(f"results: {out.resolve()} (CSV{' and .mat' if a.mat else ''} per run, summary.json, metadata.json"
          f"{', figures ' + ' '.join(figs) if figs else ''})")
    bad, failed = res.failures(), res.failed()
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
        raise _Usage(exc) from None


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
    from .fmustore import FMUError, ensure_fmus
    from .validate import validate_report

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
    from .assembly import run_system
    from .cosim.master import Master
    from .cosim.system import InvalidSystem, model_info, resolve
    from .fmustore import ensure_fmus
    from .pipeline import ensure_fmi3_builds

    scen = _scenario(a)
    fmu_dir = ensure_fmus(Path(a.fmus) if a.fmus else None)
    ensure_fmi3_builds(scen, fmu_dir)          # the components with fmi = 3, as `run` builds them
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
            info = model_info(inst.fmu)
            found = resolve(info, c.split("src")[1])        # an FMI 3.0 element "u[1]": its array's unit
            rows.append((c.src, c.dst, (info.unit_of(found[2]) if found else None) or "-",
                         "yes" if c.delayed else ""))
        w = [max(len(r[k]) for r in rows) for k in range(4)]
        for r in rows:
            print("    " + "  ".join(x.ljust(n) for x, n in zip(r, w)).rstrip())
    return 0


def _cmd_build_fmu(a) -> int:
    from .userfmu import UserFmuError, build_user_fmu
    try:
        path, problems = build_user_fmu(a.script, a.out, role=a.role, overwrite=a.overwrite,
                                        project_files=a.file, fmi=int(a.fmi))
    except UserFmuError as exc:
        return _fail(2, str(exc))
    role = f", role {a.role}" if a.role else ""
    version = ", FMI 3.0" if a.fmi == "3" else ""
    ok = f"valid (fmpy: 0 problems{role}{version})"
    print(f"{path}: {ok if not problems else str(len(problems)) + ' problem(s)'}")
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


def _cmd_reffiles(a) -> int:
    from .fmustore import FMUError, ensure_fmus
    from .reffiles import make_reference_files
    try:
        for p in make_reference_files(ensure_fmus(Path(a.fmus) if a.fmus else None)):
            print(p)
    except FMUError as exc:
        return _fail(2, str(exc))
    return 0


def _cmd_export_ssp(a) -> int:
    from .fmustore import FMUError
    from .ssp import export_ssp
    scen = _scenario(a)
    if not str(a.out).endswith(".ssp"):
        return _fail(2, f"{a.out}: the output file must end in .ssp")
    _new_file(Path(a.out), "export-ssp:")
    try:
        print(export_ssp(scen, Path(a.out), run=a.run, fmu_dir=Path(a.fmus) if a.fmus else None,
                         version=f"{a.ssp}.0"))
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
    from .reader import InputError
    out = Path(a.out) if a.out else _default_out(a, scen) / "crosscheck.json"
    _new_file(out, "--out")
    try:
        report = crosscheck(scen, tools=tools, run=a.run, stop=a.stop,
                            fmu_dir=Path(a.fmus) if a.fmus else None, out_json=out,
                            kind="python" if a.python else "standalone")
    except (FMUError, InputError) as exc:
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
    from .fmustore import FMUError, ensure_fmus
    from .reffiles import crosscheck_export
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
    if spec is None or spec.loader is None:
        return _fail(2, f"{path}: cannot be imported as a Python module")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.main(a.args)


#: the handler of each command, by the name the parser knows it under (cli_parser.build_parser)
_HANDLERS = {"bench": _cmd_bench, "build": _cmd_build, "build_fmu": _cmd_build_fmu, "compare": _cmd_compare,
             "crosscheck": _cmd_crosscheck, "crosscheck_export": _cmd_crosscheck_export,
             "describe": _cmd_describe, "export_ssp": _cmd_export_ssp, "list": _cmd_list, "plot": _cmd_plot,
             "reffiles": _cmd_reffiles, "run": _cmd_run, "score": _cmd_score,
             "sweep": _cmd_sweep, "validate": _cmd_validate}


def build_parser() -> argparse.ArgumentParser:
    """The command line's parser (:mod:`subcontact.cli_parser`) with this module's handlers."""
    from .cli_parser import build_parser as parser_of
    return parser_of(_HANDLERS)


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
        return _fail(2, exc.args[0] if exc.args else "")
    except SubcontactError as exc:      # what a command did not map itself: a failed run 1, bad input 2
        from .cosim.master import MasterError
        return _fail(1 if isinstance(exc, MasterError) else 2, exc)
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
