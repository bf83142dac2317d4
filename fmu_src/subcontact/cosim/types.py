"""The master's data: a component (:class:`Instance`), a connection (:class:`Connection`), and the errors
a co-simulation raises (:class:`MasterError`, :class:`RunTimeout`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from ..core.errors import SubcontactError
from .outcome import Status

__all__ = ["Instance", "Connection", "MasterError", "RunTimeout", "FMI_STATUS", "ALGORITHMS"]

FMI_STATUS = {0: "OK", 1: "Warning", 2: "Discard", 3: "Error", 4: "Fatal", 5: "Pending",
              99: "terminateSimulation (the FMU asked to end the simulation)"}
ALGORITHMS = ("gauss-seidel", "jacobi")


class MasterError(SubcontactError, RuntimeError):
    """A co-simulation failed: the message names the instance, the call, the time and the FMU's log.

    ``partial``: the samples recorded before the failure (a CosimResult), when stepping had begun;
    ``time``: the communication point of the failure; ``status``: :attr:`Status.DIVERGED` when values
    left the finite numbers (non-finite recorded values, an input refused because its source output was
    not finite, or an FMU whose log says its state diverged), :attr:`Status.FAILED` otherwise.
    """

    partial = None
    time = None
    status = Status.FAILED


class RunTimeout(MasterError):
    """A run stopped at its wall-clock limit (:func:`request_stop`): a failure, never a divergence."""


@dataclass(frozen=True)
class Instance:
    """One component: a name (no '.'), its FMU file, and start values of parameters/inputs by name."""

    name: str
    fmu: Path
    start_values: dict = field(default_factory=dict)
    #: this component's communication step in base steps (docs/multirate.md): it is read, has its inputs
    #: set and does doStep(t_k, step_multiple h) only at t_k with k a multiple of it; outputs held between
    step_multiple: int = 1


@dataclass(frozen=True)
class Connection:
    """src -> dst, each "instance.variable". ``delayed``: the value is read at the start of the step,
    before the source's inputs are set at t_k (it then does not constrain the Gauss-Seidel order)."""

    src: str
    dst: str
    delayed: bool = False

    def split(self, which: str) -> tuple[str, str]:
        s = self.src if which == "src" else self.dst
        inst, _, var = s.partition(".")
        return inst, var


