"""Overrides of scenario data: ``--set KEY=VALUE`` items (TOML values) and the API's dict of dotted
keys, applied to a copy of the parsed data before it is validated like the file itself."""

from __future__ import annotations

import copy
import tomllib
from collections.abc import Mapping
from typing import Any

from ..core.textfile import MAX_DEPTH, clip
from .model import ScenarioError

__all__ = ["apply_overrides", "apply_overrides_dict", "set_path", "key_parts", "MAX_SET"]

def apply_overrides_dict(data: dict, overrides: Mapping[str, Any], source: str = "overrides") -> dict:
    """``{"experiment.step": 1e-4, "runs.0.gains.k_d": 150.0}`` applied to a copy of scenario data (the
    same dotted keys as ``--set``; values are Python values). Validate the result with scenario_from_data."""
    if not isinstance(overrides, Mapping):
        raise ScenarioError(f"{source}: must be a dict of dotted key -> value, got {type(overrides).__name__}")
    data = copy.deepcopy(dict(data))
    for key, value in overrides.items():
        if not isinstance(key, str) or not key:
            raise ScenarioError(f"{source}: keys must be dotted strings such as 'experiment.step', got {key!r}")
        set_path(data, key_parts(key), copy.deepcopy(value), f"{source} {key!r}")
    return data


def set_path(data: dict, parts: list[str], value, label: str):
    """data[parts[0]][parts[1]]... = value (tables created as needed, list items by index); ``label`` starts
    every error message (the override's source and key)."""
    node = data
    for i, part in enumerate(parts):
        last = i == len(parts) - 1
        where = ".".join(parts[: i + 1])
        if isinstance(node, list):
            if not (part.isascii() and part.isdigit()) or int(part) >= len(node):
                raise ScenarioError(f"{label}: '{clip(where, 80)}': index {clip(repr(part), 40)} is not "
                                    f"one of 0..{len(node) - 1}")
            if last:
                node[int(part)] = value
            else:
                node = node[int(part)]
        elif isinstance(node, dict):
            if last:
                node[part] = value
            else:
                node = node.setdefault(part, {})
        else:
            raise ScenarioError(f"{label}: '{clip('.'.join(parts[:i]), 80)}' is a value, not a table")


def apply_overrides(data: dict, overrides, source: str = "--set") -> dict:
    """Apply ``KEY=VALUE`` overrides to parsed scenario data (a copy is returned).

    KEY is a dotted path (``experiment.step``, ``runs.0.gains.k_d``, ``reference.z.amplitude``); VALUE is
    a TOML value (``1e-4``, ``"jacobi"``, ``true``, ``[2.0, 0.0, 1.0]``, ``{ value = 1.5 }``). The
    result is validated like the file itself.
    """
    data = copy.deepcopy(data)
    for item in overrides:
        key, sep, text = item.partition("=")
        key = key.strip()
        shown = clip(repr(item), 120)
        if not sep or not key:
            raise ScenarioError(f"{source} {shown}: expected KEY=VALUE, e.g. experiment.step=1e-4")
        if len(item) > MAX_SET:
            raise ScenarioError(f"{source} {shown}: longer than {MAX_SET} characters")
        if key.count(".") >= MAX_DEPTH:
            raise ScenarioError(f"{source} {shown}: KEY has more than {MAX_DEPTH} parts; a scenario key has a few")
        parts = key_parts(key) if not any(c in key for c in "\n\r\x00") else []
        if not parts or not all(p.strip() for p in parts):
            raise ScenarioError(f"{source} {shown}: KEY must be a dotted path like runs.0.gains.k_d")
        try:
            parsed = tomllib.loads(f"v = {text.strip()}")
        except tomllib.TOMLDecodeError as exc:
            raise ScenarioError(f"{source} {shown}: the value is not a TOML value ({exc}); strings need "
                                f"quotes, e.g. experiment.algorithm=\"jacobi\"") from None
        except (RecursionError, ValueError) as exc:
            raise ScenarioError(f"{source} {shown}: the value is not a usable TOML value "
                                f"({'nested too deeply' if isinstance(exc, RecursionError) else exc})") from None
        if set(parsed) != {"v"}:
            raise ScenarioError(f"{source} {shown}: the value must be one TOML value; it goes on to define "
                                f"{', '.join(repr(k) for k in parsed if k != 'v')[:80]} (a second line?)")
        set_path(data, parts, parsed["v"], f"{source} {shown}")
    return data


MAX_SET = 100_000


def key_parts(key: str) -> list[str]:
    """The segments of a dotted KEY, TOML's way (``vehicle.overrides."D_lin.surge"``); a vehicle
    parameter's own dots need no quotes (``vehicle.overrides.D_lin.surge``)."""
    parts = None
    try:
        node = tomllib.loads(f"{key} = 0")
        parts = []
        while isinstance(node, dict) and len(node) == 1:
            k, node = next(iter(node.items()))
            parts.append(k)
    except tomllib.TOMLDecodeError:
        pass
    if not parts:
        parts = key.split(".")
    if parts[:2] == ["vehicle", "overrides"] and len(parts) > 3:
        parts = parts[:2] + [".".join(parts[2:])]
    return parts


