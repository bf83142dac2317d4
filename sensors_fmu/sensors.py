"""Sensors FMU (FMI 2.0 co-simulation): the plant's q, v, lambda as a real vehicle's sensors report them.

A thin pythonfmu shell: every formula lives in ``subcontact.core.sensors`` and the FMI mapping in
``subcontact.fmu_glue.sensors_slave``. See README.md in this folder.
"""

import importlib

PACKAGE = "subcontact"  # rewritten by `subcontact build` to the FMU's private copy of the package

_specs = importlib.import_module(PACKAGE + ".fmu_glue.specs")
_sslave = importlib.import_module(PACKAGE + ".fmu_glue.sensors_slave")


class Sensors(_sslave.SensorsSlave):
    """Position, attitude, velocity, rate and contact-force groups: rate, hold, delay, noise, bias, quantum."""

    description = ("Sensor models: per group sample period (multiple of the step), zero-order hold, delay in samples; "
                   "per channel Gaussian noise (seeded), bias, quantisation")

    @classmethod
    def variables(cls, resources=None):
        return _specs.variable_table("Sensors", _specs.sensors_variables)
