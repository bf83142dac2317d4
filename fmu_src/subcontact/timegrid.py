"""Integer-indexed communication time: t_k = t0 + k h (never accumulated).

A grid is refused (:func:`grid_problem`) when double precision cannot represent it: near |t| the
spacing of doubles is ulp(t); the grid needs ulp(max(|t0|, |t_stop|)) <= RESOLUTION * h so that every
t_k is distinct and within a millionth of a step of its exact value (start = 1e12 with h = 5e-5 s
would give duplicate time stamps, start = 1e9 with h = 0.003 s a stop time other than asked). The
number of steps is bounded by MAX_STEPS, and (stop - start) must be a whole number of steps to within
1e-9 of a step (a tolerance scaled by h, not by |stop|).
"""

from __future__ import annotations

import math

__all__ = ["whole_steps", "grid_problem", "MAX_STEPS", "RESOLUTION"]

#: the time resolution needed, as a fraction of the step
RESOLUTION = 1e-6
#: more steps than any run could take (1e12 steps of 1 us each are > 10 days of wall time)
MAX_STEPS = 10 ** 12


def grid_problem(start: float, stop: float, step: float) -> str | None:
    """Why t_k = start + k step cannot reach stop in whole steps in double precision (None if it can)."""
    if not (math.isfinite(start) and math.isfinite(stop) and math.isfinite(step)) or step <= 0:
        return f"start, stop and step must be finite with step > 0 (got {start!r}, {stop!r}, {step!r})"
    span = stop - start
    if not span > 0:
        return f"stop ({stop!r}) must be after start ({start!r})"
    ulp = math.ulp(max(abs(start), abs(stop)))
    if ulp > RESOLUTION * step or not math.isfinite(span):
        return (f"times near {max(abs(start), abs(stop)):.6g} s are resolved only to {ulp:.3g} s in double "
                f"precision, too coarse for a step of {step!r} s (needs {RESOLUTION:g} of a step); "
                f"shift start and stop toward 0 or use a longer step")
    ratio = span / step
    if not ratio <= MAX_STEPS:
        return f"(stop - start) / step = {ratio:.6g} steps, more than the limit of {MAX_STEPS:.0e}"
    n = round(ratio)
    if n < 1 or abs(start + n * step - stop) > max(1e-9 * step, 2 * ulp):
        return f"(stop - start) = {span!r} s is not a whole number of steps of {step!r} s"
    return None


def whole_steps(start: float, stop: float, step: float) -> int | None:
    """(stop - start)/step if it is a whole number that double precision can represent on the grid
    t_k = start + k step (see :func:`grid_problem`), else None."""
    if grid_problem(start, stop, step) is not None:
        return None
    return round((stop - start) / step)
