"""FloorReference: the ReferenceGenerator's interface (same variables, same shared glue), no profiles.

Benchmark floor (a) of benchmarks/README.md: ``_compute`` and ``_advance`` do nothing.
"""

import importlib

PACKAGE = "subcontact"  # rewritten by the builder to the FMU's private copy of the package

_reference = importlib.import_module(PACKAGE + ".core.reference")
_specs = importlib.import_module(PACKAGE + ".fmu_glue.specs")
_slave = importlib.import_module(PACKAGE + ".fmu_glue.slave")



class FloorReference(_slave.SubcontactSlave):
    """ReferenceGenerator's variables; steps do no work."""

    description = "Benchmark floor: ReferenceGenerator interface, no profiles"

    @classmethod
    def variables(cls, resources=None):
        return _specs.variable_table("FloorReference", lambda: _specs.reference_variables(_reference.Reference()))

    def _configure(self):
        pass

    def _compute(self):
        pass

    def _advance(self, t, h):
        pass
