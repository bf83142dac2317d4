"""The base of every error subcontact raises for bad input or a failed run."""

from __future__ import annotations

__all__ = ["SubcontactError"]


class SubcontactError(Exception):
    """Base of subcontact's own errors (each also keeps its own base: ScenarioError is a ValueError,
    MasterError a RuntimeError, ...). Catch it to handle anything subcontact reports; the message is one
    line naming the file, key, component or variable concerned. The command line exits 2 on it (1 for a
    failed run)."""
