"""The zip-level steps of building a Python FMU: bytecode, rewriting the archive, pythonfmu's builder, the
FMI layer's files and the binaries' checks (shared by build.py and userfmu.py)."""

from __future__ import annotations

import importlib.util
import io
import sys
import warnings
import zipfile
from pathlib import Path

from lxml import etree

from .core.errors import SubcontactError

__all__ = ["BuildError", "EXPORTS", "WARNED_REASONS", "bytecode_files", "check_binaries", "fmi_layer",
           "fmu_platform_problems", "installed_pythonfmu_builder", "layer_files", "rewrite_zip"]


class BuildError(SubcontactError, RuntimeError):
    """An FMU could not be built (the message says which and why)."""


def bytecode_files(fmu_path: Path) -> dict[str, bytes]:
    """Compiled bytecode for the FMU's Python sources under resources/ that the build's interpreter
    imports from source (not those a compiled extension module shadows): ``__pycache__/<name>.<tag>.pyc``
    beside each, checked against the source's hash when imported (a source edited inside the FMU is
    recompiled; another Python version ignores them). Spares every process that loads the FMU compiling
    ~25 modules (~20 ms). Reproducible: the code is compiled with the member's name as its file name
    (the import puts the real path in) and written in marshal format 2, which has no back-references
    (those depend on the building process's reference counts)."""
    import marshal

    tag = sys.implementation.cache_tag
    if tag is None:                      # pragma: no cover - an interpreter without bytecode caching
        return {}
    out = {}
    with zipfile.ZipFile(fmu_path) as z:
        names = set(z.namelist())
        for name in sorted(names):
            if not (name.startswith("resources/") and name.endswith(".py")):
                continue
            folder, _, file = name.rpartition("/")
            stem = file[:-3]
            if any(n.startswith(f"{folder}/{stem}.") and n.endswith((".so", ".pyd")) for n in names):
                continue                 # the extension module is what gets imported
            src = z.read(name)
            try:
                # optimize=0: the code a plain interpreter compiles for this file name (a build under -O or
                # PYTHONOPTIMIZE would ship asserts and docstrings stripped in a pyc that plain hosts load)
                code = compile(src, name, "exec", dont_inherit=True, optimize=0)
            except SyntaxError:          # pragma: no cover - our sources compile
                continue
            pyc = (importlib.util.MAGIC_NUMBER + (0b11).to_bytes(4, "little") + importlib.util.source_hash(src)
                   + marshal.dumps(code, 2))
            out[f"{folder}/__pycache__/{stem}.{tag}.pyc"] = pyc
    return out


def rewrite_zip(fmu_path: Path, md: bytes, replace: dict[str, bytes] | None = None):
    """Rewrite the FMU with this modelDescription.xml and the files in ``replace`` (replaced or added)."""
    replace = dict(replace or {})
    replace["modelDescription.xml"] = md
    buf = io.BytesIO()
    with zipfile.ZipFile(fmu_path) as zin, zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zout:
        items = [(item.filename, item.external_attr) for item in zin.infolist()]
        names = {n for n, _ in items}
        items += [(n, (0o100755 if n.endswith(".so") else 0o100644) << 16) for n in sorted(replace) if n not in names]
        for name, attr in items:
            data = replace[name] if name in replace else zin.read(name)
            info = zipfile.ZipInfo(name, date_time=(2020, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = attr
            zout.writestr(info, data)
    tmp = fmu_path.with_suffix(".fmu.tmp")
    tmp.write_bytes(buf.getvalue())
    tmp.replace(fmu_path)


def installed_pythonfmu_builder():
    """pythonfmu's FmuBuilder from the installed distribution.

    A host that loaded a pythonfmu FMU before importing pythonfmu itself has the FMU's bundled copy
    (resources/pythonfmu, without the FMU binaries) in sys.modules; building with it would give FMUs
    without binaries. Swap the installed package in if that happened.
    """
    import importlib
    import importlib.metadata
    root = Path(importlib.metadata.distribution("pythonfmu").locate_file("pythonfmu")).resolve()
    mod = sys.modules.get("pythonfmu")
    if mod is not None and Path(mod.__file__).resolve().parent != root:
        for name in [m for m in sys.modules if m == "pythonfmu" or m.startswith("pythonfmu.")]:
            del sys.modules[name]
        sys.path.insert(0, str(root.parent))
        try:
            importlib.import_module("pythonfmu")
        finally:
            sys.path.remove(str(root.parent))
    builder = importlib.import_module("pythonfmu.builder")
    if Path(builder.__file__).resolve().parent != root:
        raise BuildError(f"pythonfmu imported from {builder.__file__}, not the installed {root}")
    return builder.FmuBuilder


def check_binaries(fmu_path: Path, model: str):
    with zipfile.ZipFile(fmu_path) as z:
        names = set(z.namelist())
    if f"binaries/linux64/{model}.so" not in names:
        raise BuildError(f"{fmu_path}: the built FMU has no binaries/linux64/{model}.so")


def fmu_platform_problems(fmu_path: Path) -> list[str]:
    """Problems fmpy's validation does not look for: a missing FMU file or a missing binary."""
    try:
        with zipfile.ZipFile(fmu_path) as z:
            names = set(z.namelist())
            root = etree.fromstring(z.read("modelDescription.xml"))
    except (FileNotFoundError, zipfile.BadZipFile, KeyError) as exc:
        return [f"{fmu_path}: not a readable FMU: {exc}"]
    model = root.find("CoSimulation").get("modelIdentifier")
    out = []
    platforms = (("x86_64-linux", "so"),) if root.get("fmiVersion", "").startswith("3") else \
        (("linux64", "so"), ("win64", "dll"))
    for plat, ext in platforms:
        if f"binaries/{plat}/{model}.{ext}" not in names:
            out.append(f"binaries/{plat}/{model}.{ext} is missing")
    return out


#: reasons for a pure build already warned about in this process
WARNED_REASONS: set[str] = set()


#: the FMI layers an FMU can carry: ours (default) or pythonfmu 0.7.0's stock binary
EXPORTS = ("subcontact", "pythonfmu")


def layer_files(export: str, model: str, module: str, md: bytes) -> dict[str, bytes]:
    """The files that put our FMI layer into the FMU (none for ``export="pythonfmu"`` or when the C layer
    cannot be compiled here: a warning then says why, and the FMU keeps pythonfmu's binary)."""
    from .fmi2c import LayerError, compile_layer, config_text
    if export == "pythonfmu":
        return {}
    try:
        lib = compile_layer()
    except LayerError as exc:
        reason = f"the C FMI layer could not be compiled ({exc})"
        if reason not in WARNED_REASONS:
            WARNED_REASONS.add(reason)
            warnings.warn(f"{model}: {reason}; the FMU keeps pythonfmu 0.7.0's binary (which needs LD_PRELOAD "
                          f"in native hosts and can abort at exit; docs/performance.md)", stacklevel=3)
        return {}
    guid = etree.fromstring(md).get("guid")
    return {f"binaries/linux64/{model}.so": lib.read_bytes(),
            "resources/subcontact_fmi2c.txt": config_text(module, model, guid).encode()}


def fmi_layer(fmu_path: Path) -> str:
    """Which FMI layer an FMU's Linux binary is: "subcontact" or "pythonfmu"."""
    with zipfile.ZipFile(fmu_path) as z:
        return "subcontact" if "resources/subcontact_fmi2c.txt" in z.namelist() else "pythonfmu"
