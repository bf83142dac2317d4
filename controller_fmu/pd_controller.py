"""PDController FMU: the PD baseline of paper Sec. 4, with the same interface as SlidingPDController.

A thin pythonfmu shell over ``subcontact.core.control.PD``. See README.md in this folder.
"""

import importlib

PACKAGE = "subcontact"  # rewritten by `subcontact build` to the FMU's private copy of the package

_vehicle = importlib.import_module(PACKAGE + ".core.vehicle")
_contact = importlib.import_module(PACKAGE + ".core.contact")
_control = importlib.import_module(PACKAGE + ".core.control")
_specs = importlib.import_module(PACKAGE + ".fmu_glue.specs")
_cslave = importlib.import_module(PACKAGE + ".fmu_glue.controller_slave")


_GAINS = ("k_p", "k_d", "sigma", "alpha")


class PDController(_cslave.ControllerSlave):
    """PD of Sec. 4: K_p = 100 M_hat, K_d = 20 M_hat; S_qp and S_qF as diagnostics."""

    description = "PD posture controller of the paper's Sec. 4 (baseline), u = J_v^-T (-K_p q~ - K_d q~dot)"

    @classmethod
    def variables(cls, resources=None):
        def make():
            veh = _vehicle.load_vehicle(_specs.default_vehicle_file(resources, PACKAGE))
            return _specs.pd_variables(veh, _contact.Wall(), _control.PDGains(M_hat=veh.M_hat()))
        return _specs.variable_table("PDController", make)

    def _make_law(self, wall, M_hat):
        gains = _control.PDGains(M_hat=M_hat, **{g: self.value(g) for g in _GAINS})
        return _control.PD(gains, wall)
