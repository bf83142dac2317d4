"""What every command handler of the command line shares: the one-line failure report, OSError reasons, the
usage error that exits 2, and the SIGTERM unwinding (:mod:`subcontact.cli`, :mod:`subcontact.cli_studies`)."""

from __future__ import annotations

import math
import sys

__all__ = ["fail", "os_reason", "Terminated", "on_sigterm", "Usage", "timeout_option"]


def fail(code: int, msg) -> int:
    """Print the one-line reason (newlines folded, echoed values shortened), or one line per problem of
    an input's error (``problems``, subcontact.reader.InputError), and return the exit status."""
    from .core.textfile import clip
    for problem in getattr(msg, "problems", None) or [msg]:
        line = " | ".join(ln.strip() for ln in str(problem).splitlines() if ln.strip())
        print(f"subcontact: error: {clip(line, 2000)}", file=sys.stderr)
    return code


def os_reason(exc: OSError) -> str:
    """'FILE: reason' of an OSError (the file it concerns, as the system reported it)."""
    where = f"{exc.filename}" + (f" -> {exc.filename2}" if exc.filename2 else "") if exc.filename else ""
    return f"{where}: {exc.strerror or exc}" if where else str(exc.strerror or exc)


class Terminated(BaseException):
    """SIGTERM (what `timeout`, schedulers and `kill` send): unwind so that temporary files are removed."""


def on_sigterm(signum, frame):
    raise Terminated


class Usage(Exception):
    """Bad usage or a bad scenario: main() prints the reason and exits 2."""


def timeout_option(a):
    """--timeout SECONDS as the override experiment.timeout (checked here, to name the option)."""
    t = getattr(a, "timeout", None)
    if t is None:
        return
    if not (t > 0.0 and math.isfinite(t)):
        raise Usage(f"--timeout {t}: must be a number of seconds > 0")
    a.set = list(a.set) + [f"experiment.timeout={t!r}"]
