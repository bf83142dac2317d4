"""The compiled parts of the Python FMUs' private package (docs/performance.md).

Two kinds. The C kernels (``subcontact.core._plant_c``: the plant's physics in core/c/sc_*.c, with a Cython
binding) are built when subcontact is installed (setup.py) and are the only implementation of their
equations: :func:`bundle_kernels` copies this installation's extension modules into every Python FMU
(there is no pure-Python form of them). The FMI glue and the core modules not yet ported to C (reference,
thrusters, sensors) are plain Python whose local variables carry ``float`` annotations; Cython compiles
those same files, unchanged, into extension modules in which the annotated numbers are C doubles: one
source, two forms, no second implementation. The build puts the extension modules beside the ``.py``
files in the FMU's private package; Python's import system prefers an extension module whose ABI tag
matches the running interpreter and falls back to the ``.py`` file otherwise (another Python version or
platform), so a compiled FMU runs everywhere a pure one does.

Results are bit-identical to pure Python: the C code is compiled with ``-ffp-contract=off`` (no fused
multiply-add, IEEE operations in the source's order), the elementary functions are the same libm
calls, and the test suite compares the two forms bit for bit (tests/test_accel.py).

Compiled modules are cached per source digest, interpreter ABI and Cython version under
``$SUBCONTACT_CACHE_DIR`` (default ``~/.cache/subcontact``; a per-user directory under the system's
temporary directory if that cannot be created), so the four FMUs, and later builds of the same sources,
compile once. ``SUBCONTACT_PURE=1`` (or ``subcontact build --pure``) skips that compilation of the glue
(and of the pure-mode core modules); the C kernels are always bundled.
"""

from __future__ import annotations

import importlib.util
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from dataclasses import dataclass
from pathlib import Path

__all__ = ["COMPILED_MODULES", "AccelResult", "KernelError", "bundle_kernels", "compile_bundle", "cache_dir",
           "compiled_modules_in_fmu", "kernel_modules"]

#: bundle-relative paths of the modules compiled in Cython's pure-Python mode (the per-step Python of the
#: FMUs: the glue, the references, thrusters and sensors). core/control.py is not among them: its laws
#: are the C kernels' (_control_c), called once per sample
COMPILED_MODULES = (
    "core/reference.py",
    "core/thrusters.py",
    "core/sensors.py",
    "fmu_glue/slave.py",
    "fmu_glue/controller_slave.py",
    "fmu_glue/plant_slave.py",
    "fmu_glue/thrusters_slave.py",
    "fmu_glue/sensors_slave.py",
)
#: strict IEEE: no contraction of a*b+c into an FMA, so the doubles equal Python's floats. -g0: no debug
#: information (Python's own CFLAGS add -g), which GCC guarantees does not change the generated code: the
#: modules shrink fivefold (plant 2.0 -> 0.41 MB), an FMU from 6 to ~2 MB, and unzipping the paper loop's
#: three FMUs, a fixed cost of every run and of every sweep worker, from 0.22 s to a fraction of it
CFLAGS = "-O2 -g0 -ffp-contract=off -fno-fast-math"


@dataclass(frozen=True)
class AccelResult:
    compiled: bool
    reason: str                 # what was done, or why not
    files: tuple[Path, ...] = ()


def cache_dir() -> Path:
    return Path(os.environ.get("SUBCONTACT_CACHE_DIR") or Path.home() / ".cache" / "subcontact")


def _tmp_cache_root() -> Path:
    return Path(tempfile.gettempdir()) / f"subcontact-cache-{os.getuid() if hasattr(os, 'getuid') else 'user'}"


def writable_cache_root() -> Path | None:
    """cache_dir(), or a per-user directory under the system's temporary directory when that cannot be
    created or written (a read-only home); None when neither can."""
    for root in (cache_dir(), _tmp_cache_root()):
        try:
            (root / "accel").mkdir(parents=True, exist_ok=True)
        except OSError:
            continue
        if os.access(root / "accel", os.W_OK | os.X_OK):
            return root
    return None


def _ext_suffix() -> str:
    return sysconfig.get_config_var("EXT_SUFFIX") or ".so"


def _pure_requested() -> bool:
    return os.environ.get("SUBCONTACT_PURE", "").strip().lower() not in ("", "0", "false", "no")


_BUILD_SCRIPT = r"""
import sys
from setuptools import Extension, setup
from Cython.Build import cythonize
pkg, cflags, mods = sys.argv[1], sys.argv[2].split(), sys.argv[3:]
exts = [Extension(pkg + "." + m[:-3].replace("/", "."), [pkg + "/" + m], extra_compile_args=cflags)
        for m in mods]
setup(name=pkg, ext_modules=cythonize(exts, compiler_directives={"language_level": 3}, quiet=True,
                                      nthreads=0),
      script_args=["build_ext", "--inplace", "-j", "2"])
"""


def _toolchain_key(cython_version: str) -> str:
    """What, besides the sources, decides the compiled modules: this recipe (accel.py itself: the module
    list, the flags, the build script), Cython, the interpreter's ABI, and the C compiler with the flags
    the environment adds (setuptools reads CC, CFLAGS, CPPFLAGS and LDFLAGS)."""
    import hashlib
    cc = os.environ.get("CC") or sysconfig.get_config_var("CC") or "cc"
    try:
        version = subprocess.run(cc.split() + ["--version"], capture_output=True, text=True,
                                 timeout=30).stdout.splitlines()[:1]
    except (OSError, subprocess.SubprocessError):
        version = ["unknown"]
    h = hashlib.sha256()
    for part in [Path(__file__).read_bytes().decode(), cython_version, _ext_suffix(), cc, *version,
                 *(os.environ.get(k, "") for k in ("CFLAGS", "CPPFLAGS", "LDFLAGS"))]:
        h.update(part.encode() + b"\0")
    return h.hexdigest()[:12]


def entry_key(digest: str) -> str:
    """The cache entry's name for sources of this digest with this toolchain (Cython must be installed)."""
    import Cython
    return f"{digest}-{_ext_suffix().strip('.').replace('.', '-')}-{_toolchain_key(Cython.__version__)}"


#: per process: keys whose compilation failed (the four FMUs of one build ask four times)
_FAILED: dict[str, str] = {}


def compile_bundle(pkg_dir: Path, digest: str) -> AccelResult:
    """Compile COMPILED_MODULES of the staged private package ``pkg_dir`` (named ``_subcontact_<digest>``)
    and put the extension modules beside their ``.py`` files. Never raises for a missing compiler or
    Cython: the FMU then stays pure Python, and the result says why."""
    pkg_dir = Path(pkg_dir)
    if _pure_requested():
        return AccelResult(False, "pure Python (SUBCONTACT_PURE is set)")
    if importlib.util.find_spec("Cython") is None:
        return AccelResult(False, "pure Python (Cython is not installed)")
    import Cython

    suffix = _ext_suffix()
    key = entry_key(digest)
    if key in _FAILED:
        return AccelResult(False, _FAILED[key])
    names = [(m, m[:-3] + suffix) for m in COMPILED_MODULES]
    root = writable_cache_root()
    if root is None:
        return AccelResult(False, f"pure Python (no writable cache directory: neither {cache_dir()} nor "
                                  f"{_tmp_cache_root()})")
    cached = root / "accel" / key
    src_dir = cached
    if not all((cached / so).is_file() for _, so in names):
        scratch = tempfile.TemporaryDirectory(prefix="subcontact-accel-", dir=cached.parent)
        try:
            err = _compile(Path(scratch.name), pkg_dir, names)
        except OSError as exc:
            err = f"{type(exc).__name__}: {exc}"
        if err:
            scratch.cleanup()
            _FAILED[key] = f"pure Python (compilation failed: {err})"
            return AccelResult(False, _FAILED[key])
        src_dir = Path(scratch.name) / "out"
        _publish(src_dir, cached)
    else:
        scratch = None
    try:
        files = []
        for _, so in names:
            dst = pkg_dir / so
            shutil.copyfile(src_dir / so, dst)
            files.append(dst)
    finally:
        if scratch is not None:
            scratch.cleanup()
    return AccelResult(True, f"compiled with Cython {Cython.__version__} ({len(files)} modules, {suffix})",
                       tuple(files))


def _compile(tmp: Path, pkg_dir: Path, names) -> str | None:
    """Compile in a scratch copy of the package (the generated C stays out of the FMU); the extension
    modules end up under ``tmp/out``. Returns the compiler's error, or None."""
    work = tmp / "src"
    shutil.copytree(pkg_dir, work / pkg_dir.name, ignore=shutil.ignore_patterns("__pycache__", "*.so"))
    proc = subprocess.run([sys.executable, "-c", _BUILD_SCRIPT, pkg_dir.name, CFLAGS] + [m for m, _ in names],
                          cwd=work, capture_output=True, text=True)
    if proc.returncode != 0:
        lines = [ln.strip() for ln in proc.stderr.splitlines() if ln.strip()]
        errors = [ln for ln in lines if "error" in ln.lower()]
        return " | ".join((errors or lines)[-3:]) or f"exit status {proc.returncode}"
    out = tmp / "out"
    for _, so in names:
        src = work / pkg_dir.name / so
        if not src.is_file():
            return f"{so} was not produced"
        (out / so).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(src, out / so)
    return None


def _publish(out: Path, cached: Path):
    """Put a finished set of extension modules into the cache: a copy renamed into place, so that a
    reader sees a whole entry or none; an incomplete entry left by an interrupted build is replaced, a
    complete one (another build of the same sources, compiled at the same time, published first) is kept
    as it is, for a reader may be copying from it. The cache is an optimisation: failing to write it
    changes nothing else."""
    try:
        if cached.is_dir() and all((cached / p.relative_to(out)).is_file() for p in out.rglob("*") if p.is_file()):
            return
        staging = Path(tempfile.mkdtemp(prefix=".publish-", dir=cached.parent))
        shutil.copytree(out, staging / "entry")
        if cached.exists():
            shutil.rmtree(cached, ignore_errors=True)   # incomplete (a complete one is never recompiled)
        try:
            (staging / "entry").rename(cached)
        finally:
            shutil.rmtree(staging, ignore_errors=True)
    except OSError:
        pass   # another build published the same entry first, or the cache is not writable


class KernelError(RuntimeError):
    """The C kernels' extension modules of this installation are missing or older than their sources."""


def kernel_modules() -> list[Path]:
    """This installation's C-kernel extension modules (subcontact.core._plant_c, ...), checked against their
    sources: each module's SOURCES_DIGEST, computed by setup.py when it was built, must equal the digest of
    the sources beside it (an editable install whose C files changed since `pip install` is stale)."""
    from .core import kernel_files as ks

    found = []
    want = ks.sources_digest()
    for name in ks.KERNEL_EXTENSIONS:
        full = f"{__package__}.core.{name}"
        try:
            mod = importlib.import_module(full)
        except ImportError as exc:
            raise KernelError(f"the C kernel module {full} cannot be imported ({exc}); build it with "
                              f"`pip install .` (or `make venv` in a checkout)") from None
        if getattr(mod, "SOURCES_DIGEST", None) != want:
            raise KernelError(f"the C kernel module {mod.__file__} was built from other sources (digest "
                              f"{getattr(mod, 'SOURCES_DIGEST', None)}, the sources' is {want}); rebuild it: "
                              f"`pip install -e .` or `python setup.py build_ext --inplace` in a checkout")
        found.append(Path(str(mod.__file__)))
    return found


def bundle_kernels(pkg_dir: Path) -> tuple[Path, ...]:
    """Copy the C kernels' extension modules into the staged private package ``pkg_dir`` (beside their
    .pyx in core/), so the FMU runs the very binary the Python core runs. Raises KernelError."""
    out = []
    for so in kernel_modules():
        dst = Path(pkg_dir) / "core" / so.name
        shutil.copyfile(so, dst)
        out.append(dst)
    return tuple(out)


def compiled_modules_in_fmu(fmu_path: Path) -> list[str]:
    """The compiled extension modules inside an FMU: the Cython-compiled glue and pure-mode core modules (empty:
    a pure-Python FMU), not the C kernels (which every Python FMU carries)."""
    import zipfile

    with zipfile.ZipFile(fmu_path) as z:
        return sorted(n for n in z.namelist()
                      if n.startswith("resources/_subcontact_") and n.endswith((".so", ".pyd"))
                      and n.rpartition("/")[2].split(".")[0] not in _kernel_names())


def _kernel_names() -> frozenset[str]:
    from .core.kernel_files import KERNEL_EXTENSIONS
    return frozenset(KERNEL_EXTENSIONS)
