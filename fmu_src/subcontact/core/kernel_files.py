"""Which files make the C kernels' extension modules, and their digest (setup.py builds them; the bundle of
a Python FMU and the staleness check of an editable install read the same list)."""

from __future__ import annotations

import hashlib
from pathlib import Path

__all__ = ["CORE_DIR", "KERNEL_EXTENSIONS", "kernel_sources", "sources_digest"]

CORE_DIR = Path(__file__).resolve().parent

#: extension module (under subcontact.core) -> (its .pyx, the C files it compiles in), paths relative to core/
KERNEL_EXTENSIONS = {
    "_plant_c": ("_plant_c.pyx", ("c/sc_rng.c", "c/sc_kinematics.c", "c/sc_dynamics.c", "c/sc_contact.c",
                                  "c/sc_current.c", "c/sc_plant.c")),
    "_io_c": ("_io_c.pyx", ("c/sc_rng.c", "c/sc_thrusters.c", "c/sc_sensors.c")),
    "_control_c": ("_control_c.pyx", ("c/sc_kinematics.c", "c/sc_dynamics.c", "c/sc_contact.c", "c/sc_control.c",
                                      "c/sc_reference.c", "c/sc_supervisor.c")),
}

#: compile flags of every C kernel (the Python extensions and the standalone FMUs): IEEE operations in the
#: source's order, no contraction into FMA
KERNEL_CFLAGS = ("-O2", "-ffp-contract=off", "-fno-fast-math")


def kernel_sources(core_dir: Path = CORE_DIR) -> list[Path]:
    """Every file the kernels are built from: the .pyx files, their shared .pxi and core/c/*.c, *.h, sorted."""
    files = (sorted(core_dir.glob("_*_c.pyx")) + sorted(core_dir.glob("_sc_*.pxi"))
             + sorted(core_dir.glob("c/*.[ch]")))
    return [f for f in files if f.is_file()]


def sources_digest(core_dir: Path = CORE_DIR) -> str:
    """SHA-256 (hex, 16 characters) over the kernel sources' names and contents."""
    h = hashlib.sha256()
    for f in kernel_sources(core_dir):
        h.update(f.relative_to(core_dir).as_posix().encode() + b"\0")
        h.update(f.read_bytes())
    return h.hexdigest()[:16]
