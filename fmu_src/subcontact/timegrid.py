"""Integer-indexed communication time: t_k = t0 + k h (never accumulated)."""

from __future__ import annotations

__all__ = ["whole_steps"]


def whole_steps(start: float, stop: float, step: float) -> int | None:
    """(stop - start)/step if it is a whole number (to rounding), else None."""
    n = round((stop - start) / step)
    return n if abs(start + n * step - stop) <= 1e-9 * max(1.0, abs(stop)) else None
