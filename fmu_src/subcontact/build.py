"""Build the four FMUs from their shells (``plant_fmu/``, ``controller_fmu/``) with pythonfmu.

Steps per FMU:

1. stage the shell script with its ``PACKAGE = "subcontact"`` line pointing at a private copy of the
   package, ``_subcontact_<digest>`` (``_subcontact_<digest>_pure`` for ``pure``; core, FMI glue, vehicle
   presets; relative imports only). The digest is the SHA-256 of those sources, so an FMU never uses a
   host's ``subcontact`` (or another build's copy) even when the host imported it first;
2. ``pythonfmu`` builds the FMU (FMI 2.0 co-simulation);
3. modelDescription.xml is post-processed with lxml: UnitDefinitions and a unit on every Real,
   min/max, ModelStructure Outputs with the real direct-feedthrough ``dependencies``,
   InitialUnknowns, canGetAndSetFMUstate / canSerializeFMUstate, a DefaultExperiment, and a GUID
   and version derived from the digest (no timestamp), so the same sources give the same XML;
4. the FMI layer: pythonfmu's Linux binary is replaced by ours (``subcontact.fmi2c``, compiled from C
   with the compiler of step 1) plus ``resources/subcontact_fmi2c.txt``; ``export="pythonfmu"`` keeps
   pythonfmu's binary (for comparison). pythonfmu's win64 binary stays in the FMU either way (ours cannot
   be built or tested here).
"""

from __future__ import annotations

import hashlib
import importlib.util
import io
import os
import shutil
import sys
import tempfile
import uuid
import warnings
import zipfile
from dataclasses import dataclass
from pathlib import Path

from lxml import etree

from . import __version__, registry
from .accel import AccelResult, compile_bundle
from .fmu_glue.specs import UNITS_SI
from .core.errors import SubcontactError

__all__ = ["FmuDef", "FMUS", "build_all", "build_fmu", "source_digest", "repo_root", "BuildError"]

PKG_DIR = Path(__file__).resolve().parent


class BuildError(SubcontactError, RuntimeError):
    pass


def repo_root() -> Path:
    """The folder holding the FMU shells: the repository, or the installed package data (resources.py)."""
    from .resources import data_root
    return data_root()


@dataclass(frozen=True)
class FmuDef:
    model: str          # model identifier = class name
    script: str         # shell path relative to the repository root
    stop_time: float = 5.0
    step_size: float = 5e-5

    @property
    def script_path(self) -> Path:
        return repo_root() / self.script


#: our FMUs in build order, from the one registry (registry.py)
FMUS = tuple(FmuDef(e.model, e.script) for e in registry.FMUS)

_BUNDLED = ("core", "fmu_glue", "vehicles")
_PACKAGE_LINE = 'PACKAGE = "subcontact"'


def _bundle_files():
    for sub in _BUNDLED:
        for p in sorted((PKG_DIR / sub).rglob("*")):
            if p.is_file() and "__pycache__" not in p.parts and (
                    p.suffix in (".py", ".pxd", ".toml", ".pyx")
                    or (p.suffix in (".c", ".h") and p.parent.name == "c")):   # the C kernels' sources
                yield p


def _kernel_modules():
    """The C kernels' extension modules of this installation (core/_*_c<EXT_SUFFIX>, built by setup.py from
    the bundled .pyx and C sources): the Python FMUs' core imports them."""
    from .core._kernel_sources import KERNEL_EXTENSIONS
    for name in KERNEL_EXTENSIONS:
        yield Path(importlib.import_module(f"{__package__}.core.{name}").__file__)


def _layer_source() -> Path:
    return PKG_DIR / "fmi2c" / "fmi2c.c"


def source_digest() -> str:
    """SHA-256 (hex, 12 chars) of the bundled sources, the four shells and the C FMI layer."""
    h = hashlib.sha256()
    # paths relative to the package and to the shells' root: the same digest from a source checkout and
    # from an installed wheel (whose shells live under subcontact/_data/)
    for rel, p in ([(f"fmu_src/subcontact/{q.relative_to(PKG_DIR).as_posix()}", q) for q in _bundle_files()]
                   + [(d.script, d.script_path) for d in FMUS]
                   + [("fmu_src/subcontact/fmi2c/fmi2c.c", _layer_source())]):
        h.update(rel.encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:12]


def private_package_name(digest: str | None = None) -> str:
    return f"_subcontact_{digest or source_digest()}"


#: head of the private package's __init__: if its compiled modules carry this interpreter's ABI tag but
#: cannot be loaded here (e.g. built against a newer C library), import every module of the package from
#: its .py file instead (the same numbers, slower) rather than failing to instantiate
_SOURCE_FALLBACK = '''
import importlib.machinery as _machinery
import importlib.util as _util
import os as _os
import sys as _sys


class _SourcesFirst:
    """Finds this package's modules as their .py files (installed only when an extension will not load)."""

    def find_spec(self, name, path=None, target=None):
        if not name.startswith(__name__ + "."):
            return None
        base = _os.path.join(_os.path.dirname(__file__), *name.split(".")[1:])
        if _os.path.isfile(_os.path.join(base, "__init__.py")):
            return _util.spec_from_file_location(name, _os.path.join(base, "__init__.py"),
                                                 submodule_search_locations=[base])
        if _os.path.isfile(base + ".py"):
            return _util.spec_from_file_location(name, base + ".py")
        return None


try:
    from .core import kinematics as _probe  # noqa: F401  (a compiled module, if any, that the others import)
except ImportError as _exc:
    if not str(getattr(_exc, "path", "") or "").endswith(tuple(_machinery.EXTENSION_SUFFIXES)):
        raise
    for _name in [n for n in _sys.modules if n.startswith(__name__ + ".")]:
        del _sys.modules[_name]
    _sys.meta_path.insert(0, _SourcesFirst())
    COMPILED_MODULES_UNLOADABLE = str(_exc)

'''


def _stage(fmu: FmuDef, stage: Path, digest: str, pure: bool = False) -> tuple[Path, Path, AccelResult]:
    # a pure build's package (and shell module) has its own name: in one process, a compiled FMU loaded after
    # a pure one of the same sources (or the reverse) would otherwise run the first one's modules (the first
    # import wins), silently the slower path, or the other build's compiled code
    tag = f"{digest}_pure" if pure else digest
    pkg_name = private_package_name(tag)
    pkg = stage / pkg_name
    accel = AccelResult(False, "pure Python (--pure)")
    if not pkg.exists():
        pkg.mkdir(parents=True)
        (pkg / "__init__.py").write_text(
            f'"""Private copy of subcontact {__version__} bundled in an FMU."""\n'
            + _SOURCE_FALLBACK +
            "# Import every module now: the package stays in sys.modules after this FMU's files are\n"
            "# deleted (fmpy.simulate_fmu removes its unzip directory), and another FMU built from the\n"
            "# same sources then reuses it without reading files.\n"
            + "".join(f"from .{m.parent.name} import {m.stem}  # noqa: F401\n"
                      for m in _bundle_files() if m.suffix == ".py" and m.stem != "__init__"))
        for p in _bundle_files():
            dst = pkg / p.relative_to(PKG_DIR)
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(p, dst)
        for so in _kernel_modules():
            shutil.copyfile(so, pkg / "core" / so.name)
        if not pure:
            accel = compile_bundle(pkg, digest)
    src = fmu.script_path.read_text()
    if src.count(_PACKAGE_LINE) != 1:
        raise BuildError(f"{fmu.script}: expected exactly one line '{_PACKAGE_LINE}'")
    # pythonfmu imports the shell by its file name: a digest-specific name keeps two builds of the same
    # model (or a host module of that name) apart in one process (cf. PythonFMU issue #228)
    script = stage / f"{fmu.script_path.stem}_{tag}.py"
    script.write_text(src.replace(_PACKAGE_LINE, f'PACKAGE = "{pkg_name}"'))
    return script, pkg, accel


def _shell_class(fmu: FmuDef):
    """Import the shell from the repository (development mode: PACKAGE = subcontact)."""
    name = f"_subcontact_shell_{fmu.model}"
    if name in sys.modules:
        return getattr(sys.modules[name], fmu.model)
    spec = importlib.util.spec_from_file_location(name, fmu.script_path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return getattr(mod, fmu.model)


def variables_of(model: str):
    """The variable table (list of specs.Var) of an FMU by model name."""
    for d in FMUS:
        if d.model == model:
            return _shell_class(d).variables()
    raise KeyError(model)


def _fmt(x: float) -> str:
    return repr(float(x))


def postprocess_model_description(xml: bytes, variables, fmu: FmuDef, digest: str) -> bytes:
    """Add units, ranges, dependencies, InitialUnknowns, capability flags; make it deterministic."""
    parser = etree.XMLParser(remove_blank_text=True)
    root = etree.fromstring(xml, parser)
    root.set("guid", "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, f"subcontact/{fmu.model}/{digest}")) + "}")
    root.set("version", f"{__version__}+{digest}")
    root.set("generationTool", f"subcontact {__version__} (pythonfmu 0.7.0)")
    if "generationDateAndTime" in root.attrib:
        del root.attrib["generationDateAndTime"]
    root.set("variableNamingConvention", "flat")
    cs = root.find("CoSimulation")
    cs.set("canGetAndSetFMUstate", "true")
    cs.set("canSerializeFMUstate", "true")
    cs.set("canHandleVariableCommunicationStepSize", "true")
    for tag in ("UnitDefinitions", "DefaultExperiment"):
        old = root.find(tag)
        if old is not None:
            root.remove(old)
    units = sorted({v.unit for v in variables if v.type == "Real" and v.unit})   # no unit: a user's unknown
    ud = etree.Element("UnitDefinitions")
    for u in units:
        el = etree.SubElement(ud, "Unit", name=u)
        base = UNITS_SI[u]
        if base:
            etree.SubElement(el, "BaseUnit", **{k: str(e) for k, e in base.items()})
    cs.addnext(ud)
    after = root.find("LogCategories")
    de = etree.Element("DefaultExperiment", startTime="0.0", stopTime=_fmt(fmu.stop_time),
                       stepSize=_fmt(fmu.step_size))
    (after if after is not None else ud).addnext(de)
    svs = root.find("ModelVariables").findall("ScalarVariable")
    if [sv.get("name") for sv in svs] != [v.name for v in variables]:
        raise BuildError(f"{fmu.model}: modelDescription variables differ from the variable table")
    index = {v.name: i + 1 for i, v in enumerate(variables)}
    for sv, v in zip(svs, variables):
        typ = sv.find(v.type)
        if typ is None:
            raise BuildError(f"{fmu.model}: variable {v.name} is not of type {v.type}")
        if v.type == "Real" and v.unit:
            typ.set("unit", v.unit)
        if v.min is not None:
            typ.set("min", _fmt(v.min) if v.type == "Real" else str(int(v.min)))
        if v.max is not None:
            typ.set("max", _fmt(v.max) if v.type == "Real" else str(int(v.max)))
        if v.causality == "parameter":
            sv.set("initial", "exact")
    ms = root.find("ModelStructure")
    for child in list(ms):
        ms.remove(child)
    outs = [v for v in variables if v.causality == "output"]
    o = etree.SubElement(ms, "Outputs")
    iu = etree.SubElement(ms, "InitialUnknowns")
    for v in outs:
        deps = " ".join(str(index[d]) for d in v.depends_on)
        etree.SubElement(o, "Unknown", index=str(index[v.name]), dependencies=deps)
        # at initialization every output also depends on parameters (q0, v0, vehicle, gains): no
        # dependencies attribute = "depends on all knowns", the exact statement here
        etree.SubElement(iu, "Unknown", index=str(index[v.name]))
    if not outs:
        ms.remove(o)
        ms.remove(iu)
    return etree.tostring(root, pretty_print=True, xml_declaration=True, encoding="UTF-8")


def _bytecode(fmu_path: Path) -> dict[str, bytes]:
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


def _rewrite_zip(fmu_path: Path, md: bytes, replace: dict[str, bytes] | None = None):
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


def _installed_pythonfmu_builder():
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


def _check_binaries(fmu_path: Path, model: str):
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
    for plat, ext in (("linux64", "so"), ("win64", "dll")):
        if f"binaries/{plat}/{model}.{ext}" not in names:
            out.append(f"binaries/{plat}/{model}.{ext} is missing")
    return out


#: reasons for a pure build already warned about in this process
_WARNED: set[str] = set()


#: the FMI layers an FMU can carry: ours (default) or pythonfmu 0.7.0's stock binary
EXPORTS = ("subcontact", "pythonfmu")


def _layer_files(export: str, model: str, module: str, md: bytes) -> dict[str, bytes]:
    """The files that put our FMI layer into the FMU (none for ``export="pythonfmu"`` or when the C layer
    cannot be compiled here: a warning then says why, and the FMU keeps pythonfmu's binary)."""
    from .fmi2c import LayerError, compile_layer, config_text
    if export == "pythonfmu":
        return {}
    try:
        lib = compile_layer()
    except LayerError as exc:
        reason = f"the C FMI layer could not be compiled ({exc})"
        if reason not in _WARNED:
            _WARNED.add(reason)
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


def build_fmu(fmu: FmuDef, out_dir: Path, digest: str | None = None, pure: bool = False,
              export: str = "subcontact") -> Path:
    """Build one FMU into out_dir; its hot modules are compiled with Cython unless ``pure`` (or
    SUBCONTACT_PURE) is set or compilation is impossible here (a warning then says why). ``export``:
    the FMI layer of its Linux binary, ours ("subcontact") or pythonfmu's stock one ("pythonfmu")."""
    if export not in EXPORTS:
        raise BuildError(f"export must be one of {', '.join(EXPORTS)}, got {export!r}")
    FmuBuilder = _installed_pythonfmu_builder()

    digest = digest or source_digest()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    variables = _shell_class(fmu).variables()
    with tempfile.TemporaryDirectory(prefix=f"subcontact-build-{fmu.model}-") as tmp:
        stage = Path(tmp) / "stage"
        stage.mkdir()
        script, pkg, accel = _stage(fmu, stage, digest, pure)
        if not accel.compiled and not pure and "SUBCONTACT_PURE" not in accel.reason \
                and accel.reason not in _WARNED:
            _WARNED.add(accel.reason)      # once per reason: the other FMUs of the build share it
            warnings.warn(f"{fmu.model}: {accel.reason}; the FMU runs its core as pure Python (slower, "
                          f"same results)", stacklevel=2)
        dest = Path(tmp) / "out"
        dest.mkdir()
        # The builder imports the staged script and the private package. A loaded FMU built from the
        # same sources may already have that package in sys.modules (imported with the FMU's bundled
        # pythonfmu): set it aside during the build, forget the build's copy, then put it back.
        prefix = pkg.name

        def ours(m):
            return m == prefix or m.startswith(prefix + ".") or m == script.stem

        saved = {m: sys.modules.pop(m) for m in [m for m in sys.modules if ours(m)]}
        try:
            built = FmuBuilder.build_FMU(script, dest=dest, project_files=[pkg])
        finally:
            for name in [m for m in sys.modules if ours(m)]:
                del sys.modules[name]
            sys.modules.update(saved)
        built = Path(built)
        with zipfile.ZipFile(built) as z:
            md = z.read("modelDescription.xml")
        md = postprocess_model_description(md, variables, fmu, digest)
        _rewrite_zip(built, md, {**_bytecode(built), **_layer_files(export, fmu.model, script.stem, md)})
        _check_binaries(built, fmu.model)
        target = out_dir / f"{fmu.model}.fmu"
        part = out_dir / f".{fmu.model}.fmu.{os.getpid()}.part"   # per process: concurrent builds don't collide
        shutil.copyfile(built, part)
        part.replace(target)
    return target


def build_all(out_dir: Path | str = "build/fmus", models=None, pure: bool = False,
              export: str = "subcontact") -> dict[str, Path]:
    digest = source_digest()
    out = {}
    for fmu in FMUS:
        if models is None or fmu.model in models:
            out[fmu.model] = build_fmu(fmu, Path(out_dir), digest, pure, export)
    return out
