"""The study commands of the command line: ``subcontact sweep`` and ``subcontact score`` (each a thin layer over
:func:`subcontact.sweep.run_sweep` and :func:`subcontact.score.score_into`)."""

from __future__ import annotations

import math
import signal
from pathlib import Path

from .cli_common import Usage, fail, os_reason, timeout_option

__all__ = ["cmd_sweep", "cmd_score"]


def cmd_sweep(a) -> int:
    from .cosim.master import MasterError
    from .fmustore import FMUError
    from .resources import sweep_path
    from .sweep import SweepError, check_dask_address, format_report, load_sweep, run_sweep
    if a.workers is not None and a.workers < 1:
        raise Usage(f"--workers {a.workers}: must be >= 1")
    if a.workers is not None and a.dask is not None:
        raise Usage("--workers and --dask: give one executor (the Dask cluster has its own workers)")
    if a.dask is not None:
        try:
            check_dask_address(a.dask)
        except SweepError as exc:
            raise Usage(str(exc)) from None
    if not (a.checkpoint > 0.0 and math.isfinite(a.checkpoint)):
        raise Usage(f"--checkpoint {a.checkpoint}: must be a number of seconds > 0")
    timeout_option(a)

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
                           progress=not a.quiet, plots=not a.no_plots, checkpoint_s=a.checkpoint,
                           kind="python" if a.python else "standalone")
        import pandas as pd
        print(format_report(sw, report, pd.read_parquet(report["table"])))
        return 0
    except SweepError as exc:
        raise Usage(exc) from None
    except FMUError as exc:
        return fail(2, str(exc))
    except MasterError as exc:
        return fail(1, f"sweep failed: {exc}")
    except OSError as exc:
        return fail(2, f"sweep failed: {os_reason(exc)}")
    except KeyboardInterrupt:
        how = "terminated (SIGTERM)" if termed else "interrupted"
        return fail(128 + signal.SIGTERM if termed else 1,
                     f"{how}; the table holds every run finished so far; run the same command again to resume")
    finally:
        signal.signal(signal.SIGTERM, old_term)


def cmd_score(a) -> int:
    from .fmustore import FMUError
    from .results import ResultsDirError
    from .score import ControllerError, TaskError, score_into, summary_table
    from .sweep import SweepError, check_dask_address
    if a.workers is not None and (a.workers < 1 or a.dask is not None):
        raise Usage(f"--workers {a.workers}: must be >= 1" if a.workers < 1 else "--workers and --dask: give one")
    if a.timeout is not None and not (a.timeout > 0 and math.isfinite(a.timeout)):
        raise Usage(f"--timeout {a.timeout}: must be a number of seconds > 0")
    if a.engine != "subcontact" and a.dask is not None:
        raise Usage(f"--engine {a.engine} runs on this machine: give --workers, not --dask")
    try:
        if a.dask is not None:
            check_dask_address(a.dask)
        card, files = score_into(a.controller, Path(a.out) if a.out else Path("results") / "score" /
                                 Path(a.controller).stem, [t for t in (a.tasks or "").split(",") if t.strip()] or None,
                                 workers=a.workers, dask=a.dask, fmu_dir=Path(a.fmus) if a.fmus else None,
                                 progress=not a.quiet, timeout=a.timeout, engine=a.engine)
    except (ControllerError, TaskError, SweepError, ResultsDirError) as exc:
        raise Usage(exc) from None
    except (FMUError, OSError) as exc:
        return fail(2, f"score failed: {os_reason(exc) if isinstance(exc, OSError) else exc}")
    print(summary_table(card) + f"\nscorecard: {files['score']}\nreport: {files['report']}")
    return 0
