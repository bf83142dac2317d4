"""Thrusters FMU (FMI 2.0 co-simulation): commanded wrench -> per-thruster thrust within limits -> lag -> tau.

A thin pythonfmu shell: every formula lives in ``subcontact.core.thrusters`` and the FMI mapping in
``subcontact.fmu_glue.thrusters_slave``. See README.md in this folder.
"""

import importlib

PACKAGE = "subcontact"  # rewritten by `subcontact build` to the FMU's private copy of the package

_thrusters = importlib.import_module(PACKAGE + ".core.thrusters")
_specs = importlib.import_module(PACKAGE + ".fmu_glue.specs")
_tslave = importlib.import_module(PACKAGE + ".fmu_glue.thrusters_slave")


def _default_file(resources):
    from pathlib import Path
    if resources:
        p = Path(resources) / PACKAGE / "vehicles" / "thrusters" / "rexrov.toml"
        if p.is_file():
            return p
    return "rexrov"


class Thrusters(_tslave.ThrustersSlave):
    """Eight thruster slots (default RexROV, uuv_simulator geometry and limits), allocation and lag."""

    description = ("Thruster allocation (pinv-clip, pinv-scale, box-constrained lsq) with per-thruster limits and "
                   "first-order lag; default RexROV (8 x 2000 N, T = 0.05 s)")

    @classmethod
    def variables(cls, resources=None):
        return _specs.variable_table("Thrusters", lambda: _specs.thrusters_variables(
            _thrusters.load_thrusters(_default_file(resources))))
