"""SubmarinePlant FMU (FMI 2.0 co-simulation): the constrained vehicle of paper Sec. 2.

A thin pythonfmu shell: every formula lives in ``subcontact.core`` and the FMI mapping in
``subcontact.fmu_glue.plant_slave`` (bundled into the FMU under a private package name by
``subcontact build``). See README.md in this folder.
"""

import importlib

PACKAGE = "subcontact"  # rewritten by `subcontact build` to the FMU's private copy of the package

_vehicle = importlib.import_module(PACKAGE + ".core.vehicle")
_contact = importlib.import_module(PACKAGE + ".core.contact")
_specs = importlib.import_module(PACKAGE + ".fmu_glue.specs")
_pslave = importlib.import_module(PACKAGE + ".fmu_glue.plant_slave")


class SubmarinePlant(_pslave.PlantSlave):
    """Underwater vehicle in contact with a rigid wall (Olguin-Diaz & Parra-Vega, Sec. 2)."""

    description = ("6-DOF underwater vehicle (Fossen model, default RexROV) constrained by a rigid plane; "
                   "contact force by constraint stabilization, paper eqs. (1)-(19)")

    @classmethod
    def variables(cls, resources=None):
        return _specs.variable_table("SubmarinePlant", lambda: _specs.plant_variables(
            _vehicle.load_vehicle(_specs.default_vehicle_file(resources, PACKAGE)), _contact.Wall()))
