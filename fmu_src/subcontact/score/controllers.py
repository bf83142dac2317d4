"""The controllers a scorecard compares: the user's FMU and the baselines (the paper's sliding PD with the
paper's and with the retuned gains, the PD), as scenario ``[[runs]]`` tables; and the check of a user's
FMU against the controller role."""

from __future__ import annotations

import copy
import hashlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..core.errors import SubcontactError

__all__ = ["BASELINES", "BASELINE_NAMES", "USER", "ControllerError", "UserController", "user_controller", "runs_for"]

#: the run name of the user's controller in every task
USER = "user"
#: the baselines (docs/benchmark.md): the paper's sliding PD with the paper's gains, with the gains retuned for
#: a real vehicle's rates and noise (docs/realistic.md, "How the gains were retuned"), and the paper's PD
BASELINES: list[dict[str, Any]] = [
    {"name": "sliding_pd_paper", "controller": "sliding_pd", "label": "sliding PD (paper gains)"},
    {"name": "sliding_pd_retuned", "controller": "sliding_pd", "label": "sliding PD (retuned gains)",
     "gains": {"k_d": 5.0, "sigma": 1.25, "beta": 3.03e-4}},
    {"name": "pd", "controller": "pd", "label": "PD"},
]
BASELINE_NAMES = tuple(b["name"] for b in BASELINES)


class ControllerError(SubcontactError, ValueError):
    """The user's controller FMU cannot be scored (not a file, or it does not meet the controller role):
    the message names the file and what is missing."""


@dataclass(frozen=True)
class UserController:
    path: Path
    model: str                          # its modelName ("" when unreadable)
    sha256: str
    problems: tuple[str, ...]           # against the controller role (empty: it fits)
    has_m_hat: bool                     # it takes the M_hat.* parameters (the vehicle's inertia)

    @property
    def fits(self) -> bool:
        return not self.problems

    def reason(self) -> str:
        return (f"{self.path.name} does not meet the controller role (docs/interfaces.md): "
                + "; ".join(self.problems))


def user_controller(path) -> UserController:
    """The user's FMU read and checked against the controller role (contracts.check_contract: the required
    inputs and outputs, their causality, type and unit). ControllerError when it is not a readable file."""
    from ..contracts import check_contract
    from ..core.vehicle import DOF_NAMES
    from ..cosim.system import InvalidSystem, model_info
    p = Path(path)
    if not p.is_file():
        raise ControllerError(f"{path}: {'is not a file' if p.exists() else 'no such file'} (the controller FMU "
                              f"to score)")
    try:
        digest = hashlib.sha256(p.read_bytes()).hexdigest()
    except OSError as exc:
        raise ControllerError(f"{path}: cannot read it: {exc.strerror}") from None
    p = p.resolve()
    problems = tuple(check_contract(p, "controller"))
    try:
        info = model_info(p)
        model = info.md.modelName or ""
        has_m_hat = all(f"M_hat.{d}" in info.variables for d in DOF_NAMES)
    except InvalidSystem:
        model, has_m_hat = "", False
    return UserController(p, model, digest, problems, has_m_hat)


def runs_for(user: UserController | None, m_hat=None) -> list[dict]:
    """The [[runs]] of a task's scenario: the user's FMU (when it fits the role) and the baselines.
    ``m_hat``: the nominal vehicle's M_hat, which every controller keeps (a Monte Carlo over the vehicle
    with the controller told the nominal model only)."""
    from ..core.vehicle import DOF_NAMES
    runs: list[dict[str, Any]] = []
    if user is not None and user.fits:
        ctrl: dict = {"fmu": str(user.path)}
        if m_hat is not None and user.has_m_hat:
            ctrl["parameters"] = {f"M_hat.{d}": float(m) for d, m in zip(DOF_NAMES, m_hat)}
        runs.append({"name": USER, "controller": ctrl, "label": (user.model or user.path.stem)[:80]})
    for b in BASELINES:
        r: dict[str, Any] = copy.deepcopy(b)
        if m_hat is not None:
            r.setdefault("gains", {})["M_hat"] = [float(m) for m in m_hat]
        runs.append(r)
    return runs
