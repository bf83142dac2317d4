"""Builds the C kernels' extension modules (subcontact.core._plant_c, ...) from their Cython .pyx files and
the plain C sources in fmu_src/subcontact/core/c/ (docs/architecture.md, "C kernels"). Everything else is
in pyproject.toml."""

import runpy
import sys
from pathlib import Path

from Cython.Build import cythonize
from setuptools import Extension, setup

ROOT = Path(__file__).resolve().parent
CORE = ROOT / "fmu_src" / "subcontact" / "core"
_ks = runpy.run_path(str(CORE / "kernel_files.py"))
DIGEST = _ks["sources_digest"](CORE)


def _flags():
    if sys.platform == "win32" and "gcc" not in sys.version.lower():
        return ["/O2", "/fp:precise"]       # MSVC: no contraction under /fp:precise
    return list(_ks["KERNEL_CFLAGS"])


extensions = [
    Extension(f"subcontact.core.{name}",
              [f"fmu_src/subcontact/core/{pyx}"] + [f"fmu_src/subcontact/core/{c}" for c in csrc],
              include_dirs=["fmu_src/subcontact/core/c"],
              define_macros=[("SC_SOURCES_DIGEST", f'"{DIGEST}"')],
              extra_compile_args=_flags())
    for name, (pyx, csrc) in _ks["KERNEL_EXTENSIONS"].items()
]

setup(ext_modules=cythonize(extensions, compiler_directives={"language_level": 3}, quiet=True))
