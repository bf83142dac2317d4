"""FloorPlant: the SubmarinePlant's interface (same variables, same shared glue), no physics.

Benchmark floor (a) of benchmarks/README.md: every FMI call goes through the same
``fmu_glue.slave.SubcontactSlave`` code path as the real plant; ``_compute`` and ``_advance`` do nothing.
"""

import importlib

PACKAGE = "subcontact"  # rewritten by the builder to the FMU's private copy of the package

_vehicle = importlib.import_module(PACKAGE + ".core.vehicle")
_contact = importlib.import_module(PACKAGE + ".core.contact")
_specs = importlib.import_module(PACKAGE + ".fmu_glue.specs")
_slave = importlib.import_module(PACKAGE + ".fmu_glue.slave")



class FloorPlant(_slave.SubcontactSlave):
    """SubmarinePlant's variables; steps do no work."""

    description = "Benchmark floor: SubmarinePlant interface, no physics"

    @classmethod
    def variables(cls, resources=None):
        return _specs.variable_table("FloorPlant", lambda: _specs.plant_variables(
            _vehicle.load_vehicle(_specs.default_vehicle_file(resources, PACKAGE)), _contact.Wall()))

    def _configure(self):
        pass

    def _compute(self):
        pass

    def _advance(self, t, h):
        return True   # as the real plant: the outputs are written by the step (here: nothing to write)
