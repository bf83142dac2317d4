"""Studies at scale: ``subcontact sweep SWEEP.toml`` (schema and metrics: docs/sweeps.md, docs/metrics.md).

A sweep file names a base scenario and what varies: a ``[grid]`` (cartesian product of value lists)
and/or ``[montecarlo]`` (uniform, normal, log-uniform or relative +-x % around the base value, with a
seed and N samples) over any scenario key. Every sampled point becomes ``KEY=VALUE`` overrides applied
and validated exactly like ``--set`` (:func:`subcontact.scenario.load_scenario`), so a sweep accepts
precisely the keys and values a scenario accepts.

The result is one tidy table, one row per (point, run of the scenario): the varied values, the run's
metrics and its status (``completed`` / ``diverged`` at t / ``failed`` with the message), as Parquet and
CSV. A failed or diverged run is a row. Rows are keyed by a hash of the resolved scenario and the run,
so a sweep started again skips what its table already holds (resume).

Executors: local processes (default, one per core) or Dask distributed (``--dask ADDRESS`` or
``--dask local:N``; optional extra ``subcontact[dask]``). The client validates every point and ships the
resolved scenario; the FMUs travel to the Dask workers as bytes, extracted once per worker process.

The package: ``spec`` (the dataclasses, expansion, hashes), ``load`` (reading a sweep file with the one
input reader), ``rows`` (one run -> one row, by the one run path :func:`subcontact.pipeline.simulate_run`,
its metrics from :mod:`subcontact.metrics`), ``local`` and ``dask_executor`` (the
executors) with ``shipping`` (FMUs as bytes), ``table`` (table and journal), ``run`` (an invocation),
``plots`` (the figures of a table).
"""

from __future__ import annotations

from .. import pipeline as _pipeline  # noqa: F401 - the one run path every row takes: imported with this
from ..metrics import chattering_metrics, saturation_metrics
from ..metrics import sweep_metrics as metrics

# package (~30 ms), not inside run_sweep (benchmarks/sweep_scaling.py times run_sweep after the imports)
from ..reader import toml_value
from .dask_executor import DASK_DEFAULT_PORT, DASK_TIMEOUT_S, check_dask_address
from .load import describe_sweep, load_sweep
from .rows import resample, run_task, warm_up, worker_pool
from .run import default_workers, format_report, run_sweep, shared_interval
from .spec import (
                   DISTRIBUTIONS,
                   MAX_ROWS,
                   MAX_SERIES_SAMPLES,
                   METRICS,
                   TABLE,
                   Dist,
                   Plot,
                   Point,
                   Sweep,
                   SweepError,
                   base_value,
                   expand,
                   scenario_hash,
                   sweep_identity,
                   sweep_pins,
)

__all__ = ["SweepError", "Sweep", "Dist", "Plot", "Point", "load_sweep", "expand", "run_sweep", "metrics",
           "scenario_hash", "DISTRIBUTIONS", "TABLE", "METRICS", "MAX_ROWS", "MAX_SERIES_SAMPLES", "base_value",
           "describe_sweep", "sweep_pins", "sweep_identity", "saturation_metrics", "chattering_metrics", "resample",
           "run_task", "warm_up", "worker_pool", "check_dask_address", "format_report", "shared_interval",
           "default_workers", "DASK_TIMEOUT_S", "DASK_DEFAULT_PORT", "toml_value"]
