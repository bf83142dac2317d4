"""The one reader of our declarative inputs: scenario files, sweep files, SSP parameter values.

A :class:`Reader` reads the values of one input (a parsed TOML document, or the values of an SSP
parameter set) and keeps every problem it finds: each problem is one line naming the file (or the
``--set KEY=VALUE`` that gave the value), the key and what is wrong. A reader of a document runs its
sections with :meth:`Reader.section`: the first problem of a section ends that section (what follows
in it would only repeat the problem), the other sections go on, and :meth:`Reader.done` raises one
:class:`InputError` listing every problem (``str`` of it: one line per problem; the command line prints
each on its own line and exits 2).

The guards are the same for every input: numbers are finite (an integer of hundreds of digits is
refused, not an OverflowError), within the bounds asked, radian keys within 2 pi (a larger value is
degrees given by mistake), echoed values shortened (:func:`subcontact.core.textfile.clip`).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterable
from typing import Any, TypeVar

from .core.errors import SubcontactError
from .core.textfile import clip

__all__ = ["InputError", "Reader", "finite", "override_source", "toml_value", "toml_kind", "MAX_RADIANS",
           "MAX_PROBLEMS"]

#: an angle given under a radian key beyond this is almost surely degrees
MAX_RADIANS = 2 * math.pi
#: at most this many problems are listed (a file of garbage is not reported line by line)
MAX_PROBLEMS = 50
#: at most this many characters per problem line (echoed values are shortened before)
MAX_LINE = 2000

T = TypeVar("T")


class InputError(SubcontactError, ValueError):
    """One or more problems of an input file: ``problems`` holds one line per problem (file, key,
    problem); ``str`` is those lines joined by newlines (one problem: that line)."""

    def __init__(self, problems: str | Iterable[str]):
        items = [problems] if isinstance(problems, str) else list(problems)
        lines = [clip(" ".join(str(p).split("\n")), MAX_LINE) for p in items] or ["invalid input"]
        if len(lines) > MAX_PROBLEMS:
            lines = lines[:MAX_PROBLEMS] + [f"... and {len(lines) - MAX_PROBLEMS} more problems"]
        self.problems: tuple[str, ...] = tuple(lines)
        super().__init__("\n".join(lines))


def finite(x) -> bool:
    """x is a finite number (False for an integer too large for a float)."""
    try:
        return math.isfinite(float(x))
    except OverflowError:   # an integer of hundreds of digits
        return False


def override_source(item: str) -> str:
    """How the user gave an override: ``--set KEY=VALUE`` or ``overrides['KEY'] = value``."""
    shown = getattr(item, "shown", None)
    return shown() if shown is not None else f"--set {item}"


class Reader:
    """Reads one input's values, collecting its problems (see the module's docstring).

    ``path`` names the input in messages; ``overrides`` are the ``KEY=VALUE`` items applied to it (a
    problem of a key they set is attributed to them, naming the file after); ``error`` is the
    InputError subclass raised (ScenarioError, SweepError, SspError)."""

    def __init__(self, path, overrides=(), error: type[InputError] = InputError):
        self.path = path
        self.overrides = tuple(overrides)
        self.error = error
        self.problems: list[str] = []

    # -- problems ----------------------------------------------------------------------------------

    def err(self, key: str, problem: str) -> InputError:
        """The error of ``key`` (raise it; a section records it): attributed to the override that gave
        the value when one did (same key, a table above it, or a key inside it), else to the file."""
        dotted = key.replace("[", ".").replace("]", "")
        for exact in (True, False):
            for item in self.overrides:
                k = item.partition("=")[0].strip()
                hit = (dotted == k or dotted.startswith(k + ".")) if exact else k.startswith(dotted + ".")
                if hit:
                    return self.error(f"{override_source(item)}: {key}: {problem} (scenario {self.path})")
        return self.error(f"{self.path}: {key}: {problem}" if key else f"{self.path}: {problem}")

    def add(self, exc: InputError) -> None:
        """Record the problems of an error (of this reader, or of an input this one reads)."""
        for p in exc.problems:
            if p not in self.problems:
                self.problems.append(p)

    def section(self, fn: Callable[..., T], *args, **kwargs) -> T | None:
        """fn(*args, **kwargs), or None when it raised this reader's error (its problems recorded)."""
        try:
            return fn(*args, **kwargs)
        except self.error as exc:
            self.add(exc)
            return None

    def done(self) -> None:
        """Raise one error listing every problem recorded, if any."""
        if self.problems:
            raise self.error(self.problems)

    # -- tables and keys ---------------------------------------------------------------------------

    def table(self, data, key: str, allowed, required=()) -> dict:
        """The table ``key`` (its last part) of ``data``: {} when absent (a problem when ``required``
        names keys it must have), its unknown keys a problem (``allowed``: None accepts any)."""
        val = data.get(key.split(".")[-1]) if isinstance(data, dict) else None
        if val is None:
            if required:
                raise self.err(key, "missing table")
            return {}
        if not isinstance(val, dict):
            raise self.err(key, f"must be a table, got {type(val).__name__}")
        if allowed is not None:
            self.no_unknown(val, key, allowed)
        for r in required:
            if r not in val:
                raise self.err(f"{key}.{r}", "missing key")
        return val

    def no_unknown(self, d, key: str, allowed) -> None:
        bad = sorted(set(d) - set(allowed))
        if bad:
            raise self.err(f"{key}.{bad[0]}" if key else bad[0],
                           f"unknown key; allowed here: {', '.join(sorted(allowed))}")

    # -- values ------------------------------------------------------------------------------------

    def number(self, d, key: str, where: str, default=None, positive=False, nonneg=False,
               integer=False, low=None, high=None):
        """A finite number (a float; an int when ``integer``) within the bounds asked; ``default``
        when the key is absent (None: the key is required)."""
        name = f"{where}.{key}" if where else key
        if key not in d:
            if default is None:
                raise self.err(name, "missing key")
            return default if integer else float(default)
        v = d[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or (integer and not isinstance(v, int)):
            raise self.err(name, f"must be {'an integer' if integer else 'a number'}, got {clip(repr(v))}")
        if not integer:
            try:
                v = float(v)
            except OverflowError:
                raise self.err(name, f"must be a finite number, got an integer of {len(str(abs(v)))} "
                                     f"digits") from None
            if not math.isfinite(v):
                raise self.err(name, f"must be finite, got {v!r}")
        elif not finite(v):
            raise self.err(name, f"must be an integer of at most 18 digits, got one of {len(str(abs(v)))} digits")
        if positive and not v > 0:
            raise self.err(name, f"must be > 0, got {v!r}")
        if nonneg and v < 0:
            raise self.err(name, f"must be >= 0, got {v!r}")
        if low is not None and v < low:
            raise self.err(name, f"must be >= {low}, got {v!r}")
        if high is not None and v > high:
            raise self.err(name, f"must be <= {high}, got {v!r}")
        return v

    def vector(self, d, key: str, where: str, n: int, default=None) -> tuple[float, ...]:
        """``n`` finite numbers."""
        if key not in d:
            if default is None:
                raise self.err(f"{where}.{key}", "missing key")
            return tuple(float(x) for x in default)
        v = d[key]
        if (not isinstance(v, list) or len(v) != n
                or any(isinstance(x, bool) or not isinstance(x, (int, float)) for x in v)):
            raise self.err(f"{where}.{key}", f"must be a list of {n} numbers, got {clip(repr(v))}")
        if not all(finite(x) for x in v):
            raise self.err(f"{where}.{key}", f"must be finite numbers, got {clip(repr(v))}")
        return tuple(float(x) for x in v)

    def vector3(self, d, key: str, where: str, default=None) -> tuple[float, float, float]:
        """Three finite numbers (a point or a direction in 3-D)."""
        x, y, z = self.vector(d, key, where, 3, default)
        return x, y, z

    def radians(self, d, key: str, where: str, n=None, default=None):
        """An angle (or n angles) under a radian key; refused beyond 2 pi (degrees given by mistake)."""
        v = self.vector(d, key, where, n, default) if n else (self.number(d, key, where, default),)
        if key in d and any(abs(x) > MAX_RADIANS for x in v):
            raise self.err(f"{where}.{key}", f"is in radians; {clip(repr(d[key]))} is beyond 2 pi, which looks "
                                             f"like degrees: use {key}_deg for degrees")
        return v if n else v[0]

    def string(self, d, key: str, where: str, default=None, choices=None) -> str:
        name = f"{where}.{key}" if where else key
        if key not in d:
            if default is None:
                raise self.err(name, "missing key")
            return default
        v = d[key]
        if not isinstance(v, str):
            raise self.err(name, f"must be a string, got {clip(repr(v))}")
        if choices and v not in choices:
            raise self.err(name, f"must be one of {', '.join(choices)}, got {clip(repr(v))}")
        return v

    def boolean(self, d, key: str, where: str, default: bool = False) -> bool:
        v = d.get(key, default)
        if not isinstance(v, bool):
            raise self.err(f"{where}.{key}" if where else key, f"must be true or false, got {clip(repr(v))}")
        return v

    def strings(self, d, key: str, where: str, hint: str) -> list[str]:
        """A list of strings (absent: empty); ``hint`` completes the message ("must be a list of ...")."""
        v = d.get(key, [])
        if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
            raise self.err(f"{where}.{key}" if where else key, f"must be a list of {hint}")
        return list(v)

    def value_text(self, kind: str, text, key: str) -> Any:
        """An SSP parameter value given as text (``Real``, ``Integer``, ``Boolean``, ``String``), with
        the guards of a TOML value: a Real is a finite float, an Integer one of at most 18 digits."""
        if kind == "String":
            if text is None:
                raise self.err(key, "a String value needs its value attribute")
            return text
        if kind == "Boolean":
            if text not in ("true", "false", "1", "0"):
                raise self.err(key, f"Boolean value {clip(repr(text), 60)} does not parse")
            return text in ("true", "1")
        try:
            v = float(text) if kind == "Real" else int(text)
        except (TypeError, ValueError):
            raise self.err(key, f"{kind} value {clip(repr(text), 60)} does not parse") from None
        if not finite(v):
            raise self.err(key, f"{kind} value {clip(repr(text), 60)} is not a finite number")
        return v


def toml_value(v) -> str:
    """A Python value as a TOML value for an override (floats round-trip exactly)."""
    import numpy as np
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {v!r} as a TOML value")


def toml_kind(v) -> str:
    """The TOML type of a value (a grid key's values must share it: they are one column of the table)."""
    if isinstance(v, bool):
        return "boolean"
    if isinstance(v, (int, float)):
        return "number"
    if isinstance(v, str):
        return "string"
    if isinstance(v, list):
        inner = {toml_kind(x) for x in v}
        return "array" if not inner else (f"array of {inner.pop()}" if len(inner) == 1 else "mixed array")
    if isinstance(v, dict):
        return "table"
    return type(v).__name__
