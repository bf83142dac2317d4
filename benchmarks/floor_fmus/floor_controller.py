"""FloorController: the SlidingPDController's interface (same variables, same shared glue), no law.

Benchmark floor (a) of benchmarks/README.md. Like every sampled controller it holds its outputs over a
step (``outputs_change_on_step = False``); ``_compute`` and ``_advance`` do nothing.
"""

import importlib

PACKAGE = "subcontact"  # rewritten by the builder to the FMU's private copy of the package

_vehicle = importlib.import_module(PACKAGE + ".core.vehicle")
_contact = importlib.import_module(PACKAGE + ".core.contact")
_control = importlib.import_module(PACKAGE + ".core.control")
_specs = importlib.import_module(PACKAGE + ".fmu_glue.specs")
_slave = importlib.import_module(PACKAGE + ".fmu_glue.slave")



class FloorController(_slave.SubcontactSlave):
    """SlidingPDController's variables; steps do no work."""

    description = "Benchmark floor: SlidingPDController interface, no control law"
    outputs_change_on_step = False

    @classmethod
    def variables(cls, resources=None):
        def make():
            veh = _vehicle.load_vehicle(_specs.default_vehicle_file(resources, PACKAGE))
            return _specs.sliding_pd_variables(veh, _contact.Wall(), _control.SlidingPDGains(M_hat=veh.M_hat()))
        return _specs.variable_table("FloorController", make)

    def _configure(self):
        pass

    def _compute(self):
        pass

    def _advance(self, t, h):
        pass
