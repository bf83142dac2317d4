"""The one place that touches fmpy beyond its documented API.

The master's step loop calls fmi2GetReal/fmi2SetReal/fmi2DoStep straight through the ctypes function
pointers fmpy's ``FMU2Slave`` loaded (its private ``_functions`` table): one C call per FMI call, no
Python wrapper in between (the compiled step loop takes the same pointers). Should a future fmpy drop
that table, :func:`step_functions` returns None and the master says why it runs its Python loop on
fmpy's public methods instead. FMI 3.0 FMUs are loaded with fmpy's ``FMU3Slave`` in the same way
(:func:`new_slave3`, :func:`step_functions3`); :func:`instantiate3` calls fmi3InstantiateCoSimulation
itself so that the log callback gets an instance environment (fmpy's ``instantiate`` passes none).
"""

from __future__ import annotations

__all__ = ["new_slave", "step_functions", "extract", "new_slave3", "instantiate3", "step_functions3",
           "FMI3_STEP_FUNCTIONS"]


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


def new_slave3(md, unzip_dir: str, instance_name: str):
    """An fmpy FMU3Slave of the unzipped FMI 3.0 FMU (its binary loaded, not instantiated)."""
    from fmpy.fmi3 import FMU3Slave
    return FMU3Slave(guid=md.guid, unzipDirectory=unzip_dir, modelIdentifier=md.coSimulation.modelIdentifier,
                     instanceName=instance_name)


def instantiate3(slave, *, logging_on: bool, event_mode_used: bool, environment: int, log_message) -> None:
    """fmi3InstantiateCoSimulation of ``slave`` with the log callback ``log_message`` (an
    fmi3LogMessageCallback the caller keeps alive) and ``environment`` passed back to it."""
    import os

    from fmpy.fmi3 import fmi3Boolean, fmi3InstanceEnvironment, fmi3IntermediateUpdateCallback, fmi3ValueReference
    resource_path = os.path.join(slave.unzipDirectory, "resources") + os.path.sep
    slave.intermediateUpdate = fmi3IntermediateUpdateCallback()
    slave.logMessage = log_message
    slave.component = slave.fmi3InstantiateCoSimulation(
        slave.instanceName.encode("utf-8"), slave.guid.encode("utf-8"), resource_path.encode("utf-8"),
        fmi3Boolean(False), fmi3Boolean(logging_on), fmi3Boolean(event_mode_used), fmi3Boolean(False),
        (fmi3ValueReference * 0)(), 0, fmi3InstanceEnvironment(environment), log_message, slave.intermediateUpdate)
    if not slave.component:
        raise RuntimeError("fmi3InstantiateCoSimulation returned NULL")


#: the FMI 3.0 functions the step loop calls, in the order step_functions3 returns them
FMI3_STEP_FUNCTIONS = ("fmi3GetFloat64", "fmi3SetFloat64", "fmi3DoStep", "fmi3EnterEventMode", "fmi3SetClock",
                       "fmi3UpdateDiscreteStates", "fmi3EnterStepMode")


def step_functions3(slave):
    """The ctypes functions of FMI3_STEP_FUNCTIONS of an FMU3Slave's binary, or None when this fmpy does not
    expose them."""
    f = getattr(slave, "_functions", None)
    if not f or any(n not in f for n in FMI3_STEP_FUNCTIONS):
        return None
    return tuple(f[n] for n in FMI3_STEP_FUNCTIONS)
