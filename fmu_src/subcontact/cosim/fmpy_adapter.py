"""The one place that touches fmpy beyond its documented API.

The master's step loop calls fmi2GetReal/fmi2SetReal/fmi2DoStep straight through the ctypes function
pointers fmpy's ``FMU2Slave`` loaded (its private ``_functions`` table): one C call per FMI call, no
Python wrapper in between (the compiled step loop takes the same pointers). Should a future fmpy drop
that table, :func:`step_functions` returns None and the master says why it runs its Python loop on
fmpy's public methods instead.
"""

from __future__ import annotations

__all__ = ["new_slave", "step_functions", "extract"]


def new_slave(md, unzip_dir: str, instance_name: str):
    """An fmpy FMU2Slave of the unzipped FMU (its binary loaded, not instantiated)."""
    from fmpy.fmi2 import FMU2Slave
    return FMU2Slave(guid=md.guid, unzipDirectory=unzip_dir, modelIdentifier=md.coSimulation.modelIdentifier,
                     instanceName=instance_name)


def step_functions(slave):
    """(fmi2GetReal, fmi2SetReal, fmi2DoStep) ctypes functions of ``slave``'s binary, or None when this fmpy
    does not expose them."""
    f = getattr(slave, "_functions", None)
    if not f:
        return None
    return f["fmi2GetReal"], f["fmi2SetReal"], f["fmi2DoStep"]


def extract(path, unzipdir: str) -> None:
    """Unzip an FMU into ``unzipdir`` (fmpy's extraction: it refuses members outside the directory)."""
    from fmpy import extract as _fmpy_extract
    _fmpy_extract(str(path), unzipdir=unzipdir)
