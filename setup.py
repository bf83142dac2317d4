"""Build of the C kernels' Python bindings (the rest of the configuration is pyproject.toml).

Each kernel module is a Cython .pyx beside the plain C sources it binds (fmu_src/subcontact/core/c/), compiled
with the flags the standalone FMUs use: strict IEEE (no FMA contraction, no fast-math), so the Python core and
the FMUs compute the same doubles."""

from Cython.Build import cythonize
from setuptools import Extension, setup

CFLAGS = ["-O2", "-ffp-contract=off", "-fno-fast-math"]
CORE = "fmu_src/subcontact/core"


def kernel(name, c_sources):
    return Extension(f"subcontact.core.{name}", [f"{CORE}/{name}.pyx"] + [f"{CORE}/c/{s}.c" for s in c_sources],
                     include_dirs=[f"{CORE}/c"], extra_compile_args=CFLAGS)


setup(ext_modules=cythonize([kernel("_io_c", ["sc_thrusters", "sc_sensors", "sc_rng"])],
                            compiler_directives={"language_level": 3}, quiet=True))
