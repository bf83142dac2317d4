"""The command line's parser: every command, its arguments and their help (the handlers are
:mod:`subcontact.cli`'s)."""

from __future__ import annotations

import argparse
import sys

__all__ = ["Parser", "build_parser"]


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr and exit status 2."""

    def error(self, message):  # exit 2 with one line
        self.print_usage(sys.stderr)
        print(f"subcontact: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def _add_run_commands(sub, handlers) -> None:
    """build, run."""
    what = ("build our FMUs from the sources (the plant, the three controllers, the reference generator, "
            "thrusters, sensors: subcontact list names them)")
    b = sub.add_parser("build", help=what, description=what[0].upper() + what[1:] + ".")
    b.add_argument("--out", default=None,
                   help="output directory (default: build/fmus, with --python build/fmus-python, --fmi 3 build/fmus3, "
                        "--fmi 3 --python build/fmus-python3)")
    b.add_argument("--fmi", choices=("2", "3"), default="2",
                   help="FMI version of the FMUs: 2 (default) or 3 (FMI 3.0 co-simulation with event mode: arrays, "
                        "the controllers' sample clocks; standalone, or with --python Python FMUs)")
    b.add_argument("--python", action="store_true",
                   help="build Python FMUs (pythonfmu + our FMI layer; they need Python with numpy on the host) "
                        "instead of the default standalone ones (C, no Python on the host; every platform zig "
                        "builds, linux64 only without zig)")
    b.add_argument("--pure", action="store_true",
                   help="Python FMUs: do not compile the hot modules with Cython (same results, about 2x slower)")
    b.add_argument("--export", choices=("subcontact", "pythonfmu"), default="subcontact",
                   help="Python FMUs: FMI layer of the Linux binary: ours (default) or pythonfmu 0.7.0's stock "
                        "binary, for comparison (it needs LD_PRELOAD in native hosts and can abort at exit)")
    b.set_defaults(func=handlers["build"])
    r = sub.add_parser("run", help="co-simulate a scenario file and write results and figures")
    r.add_argument("scenario", help="scenario TOML file (e.g. my_study.toml), the name of a shipped scenario "
                   "(e.g. paper_setpoint; see subcontact list) or an SSP 1.0 or 2.0 archive (SYSTEM.ssp)")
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
    r.add_argument("--fmus", help="directory of built FMUs (default: build/fmus, built when missing or stale: "
                   "standalone FMUs for this machine's platform)")
    r.add_argument("--python", action="store_true", help="use Python FMUs (pythonfmu + our FMI layer, default directory build/fmus-python) instead of the "
                   "default standalone ones (C, no Python on the host; build/fmus)")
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
    r.set_defaults(func=handlers["run"])


def _add_check_commands(sub, handlers) -> None:
    """validate, describe, build-fmu."""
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
    v.set_defaults(func=handlers["validate"])
    ds = sub.add_parser("describe", help="show each run's system: components, step order, connection table")
    ds.add_argument("scenario", help="scenario file, shipped scenario name or SYSTEM.ssp")
    ds.add_argument("--run", help="only this [[runs]] entry")
    ds.add_argument("--scenario", dest="with_scenario", metavar="FILE", help="with SYSTEM.ssp: see run --scenario")
    ds.add_argument("--tear", action="append", default=[], metavar="FROM->TO", help="with SYSTEM.ssp: see run --tear")
    ds.add_argument("--fmus", help="directory of built FMUs (default: build/fmus)")
    ds.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a scenario value")
    ds.add_argument("--values", action="store_true",
                    help="list the values set on each component and the role values no component took")
    ds.set_defaults(func=handlers["describe"])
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
    bf.add_argument("--fmi", choices=("2", "3"), default="2",
                    help="FMI version of the FMU: 2 (default) or 3 (FMI 3.0 co-simulation: groups base.x..psi as "
                         "fmi3Float64 arrays, our FMI 3 layer for Python slaves; docs/fmi3.md)")
    bf.set_defaults(func=handlers["build_fmu"])


def _add_file_commands(sub, handlers) -> None:
    """list, plot, export-ssp."""
    ls = sub.add_parser("list", help="list the shipped scenarios and FMUs")
    ls.set_defaults(func=handlers["list"])
    pl = sub.add_parser("plot", help="(re)draw the figures of a results directory")
    pl.add_argument("results_dir", metavar="DIR", help="a results directory written by subcontact run (or its "
                    "--out); the figures fig*.png are written into it")
    pl.set_defaults(func=handlers["plot"])
    es = sub.add_parser("export-ssp", help="write an SSP archive (1.0, or 2.0 for FMI 3.0 components) of a "
                        "scenario's closed loop")
    es.add_argument("scenario", help="scenario file or shipped scenario name (e.g. paper_setpoint)")
    es.add_argument("out", help="output file, e.g. paper_setpoint.ssp")
    es.add_argument("--run", help="which [[runs]] entry (default: the first)")
    es.add_argument("--fmus", help="directory of built FMUs (default: build/fmus; FMI 3.0 ones beside it, "
                    "build/fmus3)")
    es.add_argument("--ssp", choices=("1", "2"), default="1",
                    help="SSP version: 1 (SSP 1.0, FMI 2.0 components; the default) or 2 (SSP 2.0: FMI 3.0 "
                    "components with their arrays and clocks, beside FMI 2.0 ones)")
    es.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario value, KEY=VALUE with a TOML value (repeatable), e.g. "
                   "--set experiment.step=1e-4 --set runs.0.gains.k_d=150 --set 'experiment.algorithm=\"jacobi\"'")
    es.set_defaults(func=handlers["export_ssp"])


def _add_tool_commands(sub, handlers) -> None:
    """crosscheck, crosscheck-export, bench, compare."""
    cc = sub.add_parser("crosscheck", help="run the same closed loop in fmpy (our master), libcosim and ecos, compare")
    cc.add_argument("scenario", help="scenario file, shipped scenario name (e.g. paper_setpoint) or SYSTEM.ssp")
    cc.add_argument("--tools", default="fmpy,libcosim,ecos", help="comma-separated subset of fmpy,libcosim,ecos")
    cc.add_argument("--run", help="which [[runs]] entry (default: the first)")
    cc.add_argument("--scenario", dest="with_scenario", metavar="FILE", help="with SYSTEM.ssp: see run --scenario")
    cc.add_argument("--stop", type=float, help="stop earlier than the scenario (s)")
    cc.add_argument("--out", help="JSON report (default: crosscheck.json in the directory `run` writes by "
                    "default: results/<scenario name>/, results/ssp/SYSTEM/)")
    cc.add_argument("--fmus", help="directory of built FMUs (default: build/fmus)")
    cc.add_argument("--python", action="store_true", help="use Python FMUs (pythonfmu + our FMI layer, default directory build/fmus-python) instead of the "
                   "default standalone ones (C, no Python on the host; build/fmus)")
    cc.add_argument("--quiet", action="store_true")
    cc.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario value, KEY=VALUE with a TOML value (repeatable), e.g. "
                   "--set experiment.step=1e-4 --set runs.0.gains.k_d=150 --set 'experiment.algorithm=\"jacobi\"'")
    cc.set_defaults(func=handlers["crosscheck"])
    ce = sub.add_parser("crosscheck-export", help="write the FMI cross-check layout (fmus/2.0/cs/linux64/...)")
    ce.add_argument("dir", metavar="DIR", help="output directory; the tree fmus/2.0/cs/linux64/subcontact/VERSION/MODEL/ is written under it")
    ce.add_argument("--fmus", help="directory of built FMUs (default: build/fmus)")
    ce.set_defaults(func=handlers["crosscheck_export"])
    bn = sub.add_parser("bench", help="run benchmarks/run.py (arguments after -- are passed on, e.g. -- --short)")
    bn.add_argument("args", nargs=argparse.REMAINDER, help="arguments for benchmarks/run.py, after --")
    bn.set_defaults(func=handlers["bench"])
    cm = sub.add_parser("compare", help="overlay signals of several results directories in one figure")
    cm.add_argument("results_dirs", nargs="+", metavar="DIR", help="results directories (of `subcontact run`) or sweep output directories with time series (one line per row)")
    cm.add_argument("--signals", default="lambda,q.z",
                    help="comma-separated result columns, one panel each (default: lambda,q.z; angles in deg)")
    cm.add_argument("--runs", help="comma-separated run names to show (default: all runs of each directory)")
    cm.add_argument("--out", default="compare.png", help="figure file (.png, .pdf, .svg; default: compare.png)")
    cm.set_defaults(func=handlers["compare"])


def _add_sweep_command(sub, handlers) -> None:
    """sweep."""
    sw = sub.add_parser("sweep", help="run a sweep file (grid and/or Monte Carlo over scenario keys) into one table")
    sw.add_argument("sweep", help="sweep TOML file, e.g. sweeps/example.toml, or a shipped sweep's name, e.g. "
                    "example (`subcontact list`; schema: docs/sweeps.md)")
    sw.add_argument("--out", help="output directory (default: results/sweeps/<sweep name>); an existing one "
                    "of the same sweep is resumed")
    sw.add_argument("--workers", type=int, help="local worker processes (default: the number of cores)")
    sw.add_argument("--dask", metavar="ADDRESS", help="run on a Dask cluster: a scheduler address "
                    "(tcp://host:8786) or local:N for a LocalCluster of N processes (pip install 'subcontact[dask]')")
    sw.add_argument("--fmus", help="directory of built FMUs (default: build/fmus, built when missing or stale)")
    sw.add_argument("--python", action="store_true", help="use Python FMUs (pythonfmu + our FMI layer, default directory build/fmus-python) instead of the "
                    "default standalone ones (C, no Python on the host; build/fmus)")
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
    sw.set_defaults(func=handlers["sweep"])


def _add_score_command(sub, handlers) -> None:
    """score."""
    sc = sub.add_parser("score", help="score a controller FMU on the benchmark's task battery against the baselines "
                        "(docs/benchmark.md)")
    sc.add_argument("controller", metavar="CONTROLLER.fmu", help="an FMI 2.0 co-simulation FMU in the controller role "
                    "(docs/interfaces.md)")
    sc.add_argument("--tasks", help="comma-separated task names (tasks/*.toml) or task files (default: the whole battery)")
    sc.add_argument("--workers", type=int, help="local worker processes (default: the number of cores)")
    sc.add_argument("--dask", metavar="ADDRESS", help="run on a Dask cluster: a scheduler address (tcp://host:8786) "
                    "or local:N for a LocalCluster of N processes")
    sc.add_argument("--out", help="output directory for score.json and report.html (default: results/score/<FMU name>)")
    sc.add_argument("--fmus", help="directory of built FMUs (default: build/fmus, built when missing or stale)")
    sc.add_argument("--timeout", type=float, metavar="SECONDS", help="wall-clock limit of each run (a run past it is "
                    "a failed row)")
    sc.add_argument("--engine", choices=("subcontact", "libcosim", "ecos"), default="subcontact",
                    help="co-simulation engine of the runs (default: ours; libcosim or ecos run the tasks their "
                    "features allow in their Jacobi scheme, the others are skipped rows with the reason)")
    sc.add_argument("--quiet", action="store_true", help="no progress bar")
    sc.set_defaults(func=handlers["score"])


def _add_reffiles_command(sub, handlers) -> None:
    """reference-files."""
    rf = sub.add_parser("reference-files", help="write <Model>_in.csv, _ref.csv, _ref.opt beside each FMU's sources")
    rf.add_argument("--fmus", help="directory of built FMUs (default: build/fmus)")
    rf.set_defaults(func=handlers["reffiles"])


def build_parser(handlers: dict) -> argparse.ArgumentParser:
    """The parser of ``subcontact``; ``handlers``: {command's handler name: function(args) -> exit status}."""
    p = Parser(prog="subcontact", description="Co-simulate an underwater vehicle in contact with a wall "
                "(Olguin-Diaz & Parra-Vega) from scenario files, with FMI 2.0 FMUs.")
    from . import __version__
    p.add_argument("--version", action="version", version=f"subcontact {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=Parser)
    for add in (_add_run_commands, _add_check_commands, _add_file_commands, _add_tool_commands, _add_sweep_command,
                _add_score_command, _add_reffiles_command):
        add(sub, handlers)
    return p
