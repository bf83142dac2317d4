"""ApproachPushController FMU: approach the wall, detect the contact, hand over to the sliding PD without a
bump, back off on a loss of contact (core/supervisor.py).

A thin pythonfmu shell over ``subcontact.core.supervisor.ApproachPush``, with the sliding PD's interface
plus the output ``mode``. See README.md in this folder.
"""

import importlib

PACKAGE = "subcontact"  # rewritten by `subcontact build` to the FMU's private copy of the package

_vehicle = importlib.import_module(PACKAGE + ".core.vehicle")
_contact = importlib.import_module(PACKAGE + ".core.contact")
_supervisor = importlib.import_module(PACKAGE + ".core.supervisor")
_specs = importlib.import_module(PACKAGE + ".fmu_glue.specs")
_cslave = importlib.import_module(PACKAGE + ".fmu_glue.controller_slave")


_GAINS = ("alpha", "beta", "gamma1", "gamma2", "k_d", "sigma", "eta", "mu") + _supervisor.SUPERVISOR_PARAMETERS


class ApproachPushController(_cslave.SupervisorSlave):
    """Approach (posture PD) -> push (sliding PD, eqs. (20)-(35)) -> back off; gains default to the paper's
    table and the supervisor's defaults, M_hat to RexROV."""

    description = ("Approach-and-push supervisor: posture-PD approach, contact detection, bumpless switch to "
                   "the sliding PD, back-off on loss of contact")
    checks_force_bound = True

    @classmethod
    def variables(cls, resources=None):
        def make():
            veh = _vehicle.load_vehicle(_specs.default_vehicle_file(resources, PACKAGE))
            return _specs.approach_push_variables(veh, _contact.Wall(),
                                                  _supervisor.ApproachPushGains(M_hat=veh.M_hat()))
        return _specs.variable_table("ApproachPushController", make)

    def _make_law(self, wall, M_hat):
        gains = _supervisor.ApproachPushGains(M_hat=M_hat, **{g: self.value(g) for g in _GAINS})
        return _supervisor.ApproachPush(gains, wall)
