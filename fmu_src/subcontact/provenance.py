"""What a results directory records about how it was made: the FMU files a run used (sha256, whether the
user named it, its compiled modules) and the versions of the software that ran it."""

from __future__ import annotations

import hashlib
import platform
from pathlib import Path

import numpy as np

from . import __version__

__all__ = ["sha256_of", "versions", "fmus_used"]


def sha256_of(p: Path) -> str:
    """The sha256 of a file's bytes (hex)."""
    return hashlib.sha256(Path(p).read_bytes()).hexdigest()


def versions() -> dict:
    """The versions of subcontact, fmpy, numpy, scipy, Python (and pythonfmu) and the platform."""
    import fmpy
    import scipy
    out = {"subcontact": __version__, "fmpy": fmpy.__version__, "numpy": np.__version__,
           "scipy": scipy.__version__, "python": platform.python_version(), "platform": platform.platform()}
    try:
        import pythonfmu
        out["pythonfmu"] = pythonfmu.__version__
    except ImportError:  # pragma: no cover
        pass
    return out


def fmus_used(system) -> dict:
    """{instance: {"file", "sha256", "user_fmu", "kind", "compiled_modules"}} of a checked system's FMUs; ``kind``:
    "standalone" or "python" for ours (build.fmu_kind), None for a user's."""
    from .accel import compiled_modules_in_fmu
    from .build import fmu_kind
    return {i.name: {"file": str(i.fmu), "sha256": sha256_of(i.fmu), "user_fmu": i.name in system.user_fmus,
                     "kind": None if i.name in system.user_fmus else fmu_kind(i.fmu),
                     "compiled_modules": len(compiled_modules_in_fmu(i.fmu))}
            for i in system.instances}
