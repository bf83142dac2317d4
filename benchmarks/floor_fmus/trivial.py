"""Trivial: one input u, one output y, steps do no work (benchmark (a0), for scale).

Same shared glue as the real FMUs (``fmu_glue.slave.SubcontactSlave``). Two instances of this FMU are
wired y -> u both ways.
"""

import importlib

PACKAGE = "subcontact"  # rewritten by the builder to the FMU's private copy of the package

_specs = importlib.import_module(PACKAGE + ".fmu_glue.specs")
_slave = importlib.import_module(PACKAGE + ".fmu_glue.slave")


class Trivial(_slave.SubcontactSlave):
    """u -> nothing; y stays at its start value."""

    description = "Benchmark (a0): one input, one output, no work"

    @classmethod
    def variables(cls, resources=None):
        return [_specs.Var("u", "input", "1", 0.0, "Input"), _specs.Var("y", "output", "1", 0.0, "Output")]

    def _configure(self):
        pass

    def _compute(self):
        pass

    def _advance(self, t, h):
        pass
