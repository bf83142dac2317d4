"""subcontact's own FMI 2.0 co-simulation layer in C, which replaces pythonfmu 0.7.0's binary.

Its sources, by concern: ``fmi2c.h`` (design and internal interface), ``fmi2c_python.c`` (finding and
starting Python), ``fmi2c_calls.c`` (logging, calls into the slave, instance checks), ``fmi2c_slave.c``
(resource location, creating the slave, get/set through its methods, the FMU-state store), ``fmi2c_entry.c``
(the FMI 2.0 entry points), ``fmi2c_state.c`` (FMI 2.0 FMU states), and ``fmi2c_helpers.py``, the Python
helper program the library runs in each process, compiled in as a C string (``fmi2c_helpers.h``, generated).
The FMI 3.0 library (:func:`compile_layer3`, for the FMI 3 builds of Python FMUs: subcontact.python_fmi3)
is the same files with ``fmi3c_entry.c`` (the FMI 3.0 entry points, arrays through
``resources/subcontact_fmi3.txt``) instead of the two FMI 2.0 ones.

``subcontact build`` compiles them once into one library (cached like the Cython modules, per sources,
compiler and flags) with the C compiler that compiles the FMUs' hot modules, and puts the library into each FMU as
``binaries/linux64/<modelIdentifier>.so`` together with ``resources/subcontact_fmi2c.txt``: the slave's
module and class, the FMU's GUID, and the build interpreter (its executable, shared libpython and
site-packages), which a native host without Python in the process uses to start one (docs/performance.md,
"The FMI layer"). The library links neither libpython nor Python's headers.
"""

from __future__ import annotations

import hashlib
import os
import shlex
import shutil
import site
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path

__all__ = ["LAYER_FILES", "LAYER3_FILES", "LayerError", "compile_layer", "compile_layer3", "compile_shared", "compiler",
           "config_text",
           "build_libpython", "helpers_header"]

_HERE = Path(__file__).resolve().parent
#: the layer's C sources, compiled together into one library
SOURCES = tuple(_HERE / n for n in ("fmi2c_python.c", "fmi2c_calls.c", "fmi2c_slave.c", "fmi2c_entry.c",
                                    "fmi2c_state.c"))
#: the FMI 3.0 layer's C sources (the same slave machinery, the FMI 3.0 entry points; the standard's FMI 3 headers
#: from subcontact/native/)
SOURCES3 = tuple(_HERE / n for n in ("fmi2c_python.c", "fmi2c_calls.c", "fmi2c_slave.c", "fmi3c_entry.c"))
_FMI3_HEADERS = _HERE.parent / "native"
#: the Python helper program compiled into the library (fmi2c_helpers.h)
HELPERS = _HERE / "fmi2c_helpers.py"
#: every file the library is made from (the build's source digest covers them)
LAYER_FILES = (_HERE / "fmi2c.h", *SOURCES, _HERE / "fmi3c_entry.c", HELPERS)
#: the files of the FMI 3.0 library
LAYER3_FILES = (_HERE / "fmi2c.h", *SOURCES3, HELPERS,
                *(_FMI3_HEADERS / n for n in ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h",
                                                "sc_fmi3_unsupported.h")))
#: -z nodelete: the library stays mapped after dlclose (the per-thread state it keeps refers to it)
CFLAGS = ["-O2", "-std=gnu11", "-ffp-contract=off", "-fno-fast-math", "-fPIC", "-fvisibility=hidden", "-Wall",
          "-Wextra", "-Wno-unused-parameter"]
LDFLAGS = ["-shared", "-Wl,-z,nodelete", "-ldl", "-lpthread", "-lm"]


class LayerError(RuntimeError):
    """The C layer could not be compiled here (the message quotes the compiler)."""


def compiler() -> list[str]:
    """The C compiler the Cython modules are built with (setuptools: $CC, else Python's CC)."""
    cc = os.environ.get("CC") or sysconfig.get_config_var("CC") or "cc"
    return shlex.split(cc)


def _key(files) -> str:
    cc = compiler()
    try:
        version = subprocess.run(cc + ["--version"], capture_output=True, text=True, timeout=30).stdout
    except (OSError, subprocess.SubprocessError):
        version = "unknown"
    h = hashlib.sha256()
    for part in (*(Path(f).read_bytes() for f in files), Path(__file__).read_bytes(), " ".join(cc).encode(),
                 version.splitlines()[0].encode() if version else b"",
                 os.environ.get("CFLAGS", "").encode(), os.environ.get("LDFLAGS", "").encode()):
        h.update(part + b"\0")
    return h.hexdigest()[:16]


def helpers_header(program: str) -> str:
    """fmi2c_helpers.h: the helper program as the C string HELPERS, line by line."""
    lines = []
    for line in program.splitlines(keepends=True):
        lines.append('    "' + line.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"')
    return ("/* generated from fmi2c_helpers.py by subcontact.fmi2c: do not edit */\n"
            "static const char *HELPERS =\n" + "\n".join(lines) + ";\n")


def compile_layer() -> Path:
    """The compiled FMI layer (cached); raises LayerError with the compiler's message if it cannot be built."""
    return _compile(SOURCES, "fmi2c", LAYER_FILES,
                    {"fmi2c_helpers.h": helpers_header(HELPERS.read_text(encoding="utf-8"))})


def compile_layer3() -> Path:
    """The compiled FMI 3.0 layer for Python slaves (cached); raises LayerError with the compiler's message."""
    return _compile(SOURCES3, "fmi3c", LAYER3_FILES,
                    {"fmi2c_helpers.h": helpers_header(HELPERS.read_text(encoding="utf-8"))},
                    include=(_FMI3_HEADERS,))


def compile_shared(source: Path, stem: str) -> Path:
    """A shared library from one C source, compiled with compiler() and cached per source, compiler and
    flags under the accel cache directory; raises LayerError with the compiler's message."""
    return _compile((Path(source),), stem, (Path(source),), {})


def _compile(sources, stem: str, inputs, generated: dict[str, str], include=()) -> Path:
    """A shared library from ``sources`` (plus headers ``generated`` in the build directory), cached per
    ``inputs``, compiler and flags."""
    from ..accel import writable_cache_root
    key = _key(inputs)
    root = writable_cache_root()
    if root is None:
        root = Path(tempfile.mkdtemp(prefix=f"subcontact-{stem}-"))
    cached = root / "fmi2c" / f"{stem}-{key}.so"
    if cached.is_file():
        return cached
    cached.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f"{stem}-", dir=cached.parent) as tmp:
        out = Path(tmp) / f"{stem}.so"
        for name, text in generated.items():
            (Path(tmp) / name).write_text(text, encoding="utf-8")
        cmd = (compiler() + CFLAGS + shlex.split(os.environ.get("CFLAGS", "")) + ["-I", tmp]
               + [a for d in include for a in ("-I", str(d))] + [str(s) for s in sources] + ["-o", str(out)]
               + LDFLAGS + shlex.split(os.environ.get("LDFLAGS", "")))
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
        except (OSError, subprocess.SubprocessError) as exc:
            raise LayerError(f"{' '.join(cmd[:1])}: {exc}") from None
        if proc.returncode != 0 or not out.is_file():
            lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
            errors = [ln for ln in lines if "error" in ln.lower()] or lines
            raise LayerError(f"{' '.join(cmd[:1])} failed: {' | '.join(errors[-3:]) or proc.returncode}")
        part = cached.with_name(f".{cached.name}.{os.getpid()}.part")
        shutil.copyfile(out, part)
        part.replace(cached)    # readers see a whole library or none
    return cached


def build_libpython() -> str:
    """This interpreter's shared libpython (empty when Python is linked statically)."""
    if not sysconfig.get_config_var("Py_ENABLE_SHARED"):
        return ""
    libdir = sysconfig.get_config_var("LIBDIR") or ""
    for name in (sysconfig.get_config_var("INSTSONAME"), sysconfig.get_config_var("LDLIBRARY")):
        if name and (Path(libdir) / name).is_file():
            return str(Path(libdir) / name)
    return ""


_PROBE = r"""
#include <Python.h>
#include <stddef.h>
#include <stdio.h>
int main(void) {
    printf("%d.%d %zu %zu %zu %zu %zu %zu %zu %zu %zu\n", PY_MAJOR_VERSION, PY_MINOR_VERSION, sizeof(PyPreConfig),
           offsetof(PyPreConfig, utf8_mode), sizeof(PyConfig), offsetof(PyConfig, program_name),
           offsetof(PyConfig, home), offsetof(PyConfig, executable), offsetof(PyConfig, module_search_paths_set),
           offsetof(PyConfig, module_search_paths), offsetof(PyConfig, install_signal_handlers));
    return 0;
}
"""


def pyconfig_layout() -> str:
    """This Python's PyPreConfig/PyConfig sizes and the offsets of the fields the C layer sets, from its own
    headers (a probe compiled once, cached per Python and compiler; nothing linked): "3.11 <sizes, offsets>".
    Empty when the headers or a compiler are missing (the layer then starts Python with the legacy flags)."""
    include = sysconfig.get_paths().get("include") or ""
    if not (Path(include) / "Python.h").is_file():
        return ""
    from ..accel import writable_cache_root
    h = hashlib.sha256(_PROBE.encode() + include.encode() + sys.version.encode() + " ".join(compiler()).encode())
    root = writable_cache_root() or Path(tempfile.gettempdir())
    cached = root / "fmi2c" / f"pyconfig-{h.hexdigest()[:16]}.txt"
    if cached.is_file():
        return cached.read_text().strip()
    with tempfile.TemporaryDirectory(prefix="fmi2c-probe-") as tmp:
        src, exe = Path(tmp) / "probe.c", Path(tmp) / "probe"
        src.write_text(_PROBE)
        try:
            subprocess.run(compiler() + ["-I", include, str(src), "-o", str(exe)], capture_output=True, check=True,
                           timeout=120)
            out = subprocess.run([str(exe)], capture_output=True, text=True, check=True, timeout=30).stdout.strip()
        except (OSError, subprocess.SubprocessError):
            return ""
    if len(out.split()) != 10 or out.split()[0] != f"{sys.version_info[0]}.{sys.version_info[1]}":
        return ""
    cached.parent.mkdir(parents=True, exist_ok=True)
    part = cached.with_name(f".{cached.name}.{os.getpid()}.part")
    part.write_text(out + "\n")
    part.replace(cached)
    return out


def stdlib_paths() -> list[str]:
    """The build Python's standard-library entries of sys.path (its zip, stdlib, lib-dynload), in order."""
    keep = {os.path.realpath(p) for p in (sysconfig.get_paths()["stdlib"], sysconfig.get_paths()["platstdlib"],
                                          sysconfig.get_config_var("DESTSHARED") or "")}
    zipped = os.path.join(sys.base_prefix, "lib", f"python{sys.version_info[0]}{sys.version_info[1]}.zip")
    out = [zipped]
    out += [p for p in sys.path if p and os.path.realpath(p) in keep and p not in out]
    return out


def config_text(module: str, cls: str, guid: str) -> str:
    """resources/subcontact_fmi2c.txt: what the C layer loads, and the build's Python for native hosts (its
    home, standard-library paths and PyConfig layout: the layer starts it ignoring the host's environment)."""
    sites = [p for p in site.getsitepackages() if os.path.isdir(p)]
    lines = {"module": module, "class": cls, "guid": guid, "python": sys.executable,
             "libpython": build_libpython(), "site": os.pathsep.join(sites), "home": sys.base_prefix,
             "paths": os.pathsep.join(stdlib_paths()), "pyconfig": pyconfig_layout()}
    for k, v in lines.items():
        if "\n" in v or "\r" in v:
            raise LayerError(f"{k} {v!r} contains a line break")
    return "".join(f"{k}={v}\n" for k, v in lines.items())
