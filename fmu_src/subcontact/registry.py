"""The one list of our FMUs: model name, shell folder and file, role in the paper loop, reference files.

Every other place that needs to know which FMUs we ship (the build, scenario loading, the contract
checks, the reference files, the docs tables and the tests) reads this module; nothing keeps a copy.
The order is the build order (``subcontact build`` builds and lists them in this order).

This module imports nothing of the package, so that any module may import it.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["FmuEntry", "FMUS", "MODELS", "CONTROLLERS", "ROLES", "FOLDERS", "entry", "by_role"]


@dataclass(frozen=True)
class FmuEntry:
    """One of our FMUs.

    ``model``: the model identifier (the shell's class name, the FMU's file stem).
    ``folder``: the shell folder, relative to the repository root (or to the installed package data).
    ``shell``: the shell script's file name inside ``folder``.
    ``role``: the role it takes in the paper loop ("plant", "controller", "reference"), or None when it
    has none there (it is wired in by a system file).
    ``controller``: the scenario's ``run.controller`` value that selects it (controllers only), else None.
    ``has_inputs``: whether its reference simulation reads an input file (``<model>_in.csv``).
    """

    model: str
    folder: str
    shell: str
    role: str | None = None
    controller: str | None = None
    has_inputs: bool = True

    @property
    def script(self) -> str:
        """The shell's path relative to the repository root, e.g. ``plant_fmu/submarine_plant.py``."""
        return f"{self.folder}/{self.shell}"

    @property
    def reference_files(self) -> tuple[str, ...]:
        """File names (in ``folder``) of its FMI cross-check reference files, input file first if any."""
        files = (f"{self.model}_ref.csv", f"{self.model}_ref.opt")
        return ((f"{self.model}_in.csv",) + files) if self.has_inputs else files


FMUS: tuple[FmuEntry, ...] = (
    FmuEntry("SubmarinePlant", "plant_fmu", "submarine_plant.py", role="plant"),
    FmuEntry("SlidingPDController", "controller_fmu", "sliding_pd_controller.py", role="controller",
             controller="sliding_pd"),
    FmuEntry("PDController", "controller_fmu", "pd_controller.py", role="controller", controller="pd"),
    FmuEntry("ApproachPushController", "controller_fmu", "approach_push_controller.py", role="controller",
             controller="approach_push"),
    FmuEntry("ReferenceGenerator", "controller_fmu", "reference_generator.py", role="reference",
             has_inputs=False),
    FmuEntry("Thrusters", "thrusters_fmu", "thrusters.py"),
    FmuEntry("Sensors", "sensors_fmu", "sensors.py"),
)

#: model names in build order
MODELS: tuple[str, ...] = tuple(e.model for e in FMUS)
#: scenario ``run.controller`` value -> controller model name
CONTROLLERS: dict[str, str] = {e.controller: e.model for e in FMUS if e.controller is not None}
#: model name -> role in the paper loop, for the FMUs that have one
ROLES: dict[str, str] = {e.model: e.role for e in FMUS if e.role is not None}
#: model name -> shell folder
FOLDERS: dict[str, str] = {e.model: e.folder for e in FMUS}

_BY_MODEL = {e.model: e for e in FMUS}


def entry(model: str) -> FmuEntry:
    """The entry of model ``model``; KeyError naming the known models if it is not one of ours."""
    try:
        return _BY_MODEL[model]
    except KeyError:
        raise KeyError(f"{model!r} is not one of our FMUs ({', '.join(MODELS)})") from None


def by_role(role: str) -> tuple[FmuEntry, ...]:
    """Our FMUs that take ``role`` in the paper loop, in build order."""
    return tuple(e for e in FMUS if e.role == role)
