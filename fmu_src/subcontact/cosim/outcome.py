"""What a co-simulation run ends as: its :class:`Status` and the in-memory :class:`CosimResult`.

The master, the single-run pipeline and the sweep all use these types, so that a run's outcome is data
(an enum and a reason) that nobody has to read back out of a message.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np

__all__ = ["Status", "CosimResult"]


class Status(str, enum.Enum):
    """How a run ended.

    * ``COMPLETED``: it reached its stop time;
    * ``UNSTABLE``: it reached its stop time, but the assessment flags it (the step breaks the sampled
      force-loop bound, or the contact force blows up after the transient);
    * ``DIVERGED``: values left the finite numbers (the master saw a non-finite recorded value or input,
      or an FMU reported that its state diverged); the samples before it are kept;
    * ``FAILED``: an FMU call failed for another reason, or the run passed its wall-clock limit;
    * ``INTERRUPTED``: Ctrl-C or SIGTERM stopped it (nothing is published from such a run).

    A ``str`` enum: ``Status.COMPLETED == "completed"``, so a table column holds the plain word.
    """

    COMPLETED = "completed"
    UNSTABLE = "unstable"
    DIVERGED = "diverged"
    FAILED = "failed"
    INTERRUPTED = "interrupted"

    def __str__(self) -> str:
        return self.value


@dataclass
class CosimResult:
    """The samples of one co-simulation: ``columns`` (``time`` first) and ``data`` (one row per recorded
    communication point), the wall time and steps taken, ``notes`` (what the run did differently from
    the plan, one line each: a pooled instance whose fmi2Reset failed and that a fresh instance replaced),
    and how it ended: ``status``, ``reason`` (the message, empty when completed) and ``time`` (the
    communication point where it stopped early; None when it completed)."""

    columns: list[str]
    data: np.ndarray
    wall_time: float = 0.0
    steps: int = 0
    notes: list = field(default_factory=list)
    status: Status = Status.COMPLETED
    reason: str = ""
    time: float | None = None

    def __getitem__(self, name):
        return self.data[:, self.columns.index(name)]
