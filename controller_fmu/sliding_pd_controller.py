"""SlidingPDController FMU: the model-free second-order sliding-mode force/posture law (paper Sec. 3).

A thin pythonfmu shell over ``subcontact.core.control.SlidingPD``. See README.md in this folder.
"""

import importlib

PACKAGE = "subcontact"  # rewritten by `subcontact build` to the FMU's private copy of the package

_vehicle = importlib.import_module(PACKAGE + ".core.vehicle")
_contact = importlib.import_module(PACKAGE + ".core.contact")
_control = importlib.import_module(PACKAGE + ".core.control")
_specs = importlib.import_module(PACKAGE + ".fmu_glue.specs")
_cslave = importlib.import_module(PACKAGE + ".fmu_glue.controller_slave")


_GAINS = ("alpha", "beta", "gamma1", "gamma2", "k_d", "sigma", "eta", "mu")


class SlidingPDController(_cslave.ControllerSlave):
    """Sliding PD, eqs. (20)-(35); gains default to the paper's table, M_hat to RexROV."""

    description = "Model-free second-order sliding-mode force/posture controller (sliding PD), eqs. (20)-(35)"
    checks_force_bound = True

    @classmethod
    def variables(cls, resources=None):
        def make():
            veh = _vehicle.load_vehicle(_specs.default_vehicle_file(resources, PACKAGE))
            return _specs.sliding_pd_variables(veh, _contact.Wall(), _control.SlidingPDGains(M_hat=veh.M_hat()))
        return _specs.variable_table("SlidingPDController", make)

    def _make_law(self, wall, M_hat):
        gains = _control.SlidingPDGains(M_hat=M_hat, **{g: self.value(g) for g in _GAINS})
        return _control.SlidingPD(gains, wall)
