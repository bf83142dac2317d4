"""Where the project's data lives: the FMU shells (plant_fmu/, controller_fmu/), the shipped
scenarios and sweeps, the examples and the reference files.

In a source checkout (and an editable install) they are the repository's folders; a built wheel or a
non-editable ``pip install .`` ships them as package data under ``subcontact/_data/`` (pyproject.toml
maps each folder there), so ``subcontact run paper_setpoint`` works from any directory.
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["data_root", "scenario_path", "shipped_scenarios", "sweep_path", "shipped_sweeps", "default_fmu_dir",
           "in_source_tree"]

PKG_DIR = Path(__file__).resolve().parent
#: the folders shipped as package data (pyproject.toml [tool.setuptools] package-dir)
DATA_FOLDERS = ("plant_fmu", "controller_fmu", "thrusters_fmu", "sensors_fmu", "scenarios", "sweeps", "tasks",
                "examples")


def in_source_tree() -> bool:
    """True when running from the repository (editable install or PYTHONPATH), not from a wheel."""
    return (PKG_DIR.parent.parent / "plant_fmu").is_dir() and PKG_DIR.parent.name == "fmu_src"


def data_root() -> Path:
    """The folder that holds plant_fmu/, controller_fmu/, scenarios/, examples/."""
    if in_source_tree():
        return PKG_DIR.parent.parent
    installed = PKG_DIR / "_data"
    if installed.is_dir():
        return installed
    raise FileNotFoundError(f"subcontact's data folders are missing: neither a source checkout around {PKG_DIR} "
                            f"nor the package data {installed} (a broken installation?)")


def shipped_scenarios() -> list[Path]:
    return sorted((data_root() / "scenarios").glob("*.toml"))


def _shipped_path(folder: str, name_or_path: str | os.PathLike) -> Path:
    p = Path(name_or_path)
    if os.path.exists(p) or len(p.parts) > 1:   # os.path: False (not OSError) for a name too long or with NUL
        return p
    stem = p.name[:-5] if p.name.endswith(".toml") else p.name
    shipped = data_root() / folder / f"{stem}.toml"
    return shipped if shipped.is_file() else p


def scenario_path(name_or_path: str | os.PathLike) -> Path:
    """A scenario file: an existing path as given, else a shipped scenario by name (``paper_setpoint``
    or ``paper_setpoint.toml``). A name that is neither is returned unchanged (the loader reports it)."""
    return _shipped_path("scenarios", name_or_path)


def shipped_sweeps() -> list[Path]:
    return sorted((data_root() / "sweeps").glob("*.toml"))


def sweep_path(name_or_path: str | os.PathLike) -> Path:
    """A sweep file: an existing path as given, else a shipped sweep by name (``example`` or
    ``example.toml``), as :func:`scenario_path` resolves scenarios."""
    return _shipped_path("sweeps", name_or_path)


def default_fmu_dir(kind: str = "standalone") -> Path:
    """Where our FMUs are built when no --fmus is given: build/fmus in a source checkout; for an
    installed package a per-user cache ($XDG_CACHE_HOME or ~/.cache)/subcontact/<version>/fmus (never
    inside site-packages). ``kind="python"``: the Python FMUs' directory beside it, ``fmus-python``."""
    name = "fmus" if kind == "standalone" else f"fmus-{kind}"
    if in_source_tree():
        return PKG_DIR.parent.parent / "build" / name
    from . import __version__
    cache = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return cache / "subcontact" / __version__ / name
