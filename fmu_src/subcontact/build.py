"""Build our FMUs: standalone (C, no Python on the host; the default of ``subcontact build``) or Python
(pythonfmu + our C FMI layer; ``subcontact build --python``).

Standalone FMUs (:func:`build_standalone`): the model's C shell beside its Python shell
(``plant_fmu/submarine_plant.c`` ...), the kernels of ``subcontact/core/c/`` it includes and our C FMI layer
(``subcontact/native/``), compiled for linux64 (the system C compiler) and, with zig (the ``build`` extra), for
win64, aarch64-linux and darwin64 (a universal x86_64 + arm64 binary); the modelDescription is the Python
FMU's (the same variable table, value references, units, defaults, dependencies), with ``<SourceFiles>``, and
``sources/`` carries every file the binary was compiled from. A model without a C shell is built as a Python FMU.

Steps per Python FMU:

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
from .accel import AccelResult, KernelError, bundle_kernels, compile_bundle
from .core.kernel_files import KERNEL_EXTENSIONS
from .fmu_glue.specs import UNITS_SI
from .fmuzip import (
    EXPORTS,
    WARNED_REASONS,
    BuildError,
    bytecode_files,
    check_binaries,
    fmi_layer,
    fmu_platform_problems,
    installed_pythonfmu_builder,
    layer_files,
    rewrite_zip,
)

__all__ = ["FmuDef", "FMUS", "build_all", "build_fmu", "build_standalone", "source_digest", "repo_root",
           "BuildError", "KINDS", "standalone_models", "host_platform", "fmu_kind", "fmi_layer",
           "fmu_platform_problems", "expected_guid"]

PKG_DIR = Path(__file__).resolve().parent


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

    @property
    def c_shell(self) -> Path:
        """The standalone FMU's C shell, beside the Python shell (may not exist: no standalone build yet)."""
        return self.script_path.with_suffix(".c")


#: our FMUs in build order, from the one registry (registry.py)
FMUS = tuple(FmuDef(e.model, e.script) for e in registry.FMUS)

_BUNDLED = ("core", "fmu_glue", "vehicles")
_PACKAGE_LINE = 'PACKAGE = "subcontact"'


def _bundle_files():
    for sub in _BUNDLED:
        for p in sorted((PKG_DIR / sub).rglob("*")):
            if p.is_file() and "__pycache__" not in p.parts and (
                    p.suffix in (".py", ".pxd", ".toml", ".pyx", ".pxi")
                    or (p.suffix in (".c", ".h") and p.parent.name == "c")):   # the C kernels' sources
                yield p


def _layer_sources() -> tuple[Path, ...]:
    from .fmi2c import LAYER_FILES
    return LAYER_FILES


def _native_files():
    """The C sources of the standalone FMUs: the layer (subcontact/native/) and the kernels (core/c/)."""
    for folder in (PKG_DIR / "native", kernel_dir()):
        if folder.is_dir():
            for p in sorted(folder.iterdir()):
                if p.is_file() and p.suffix in (".c", ".h"):
                    yield p


def kernel_dir() -> Path:
    """The C kernels compiled into the standalone FMUs: ``subcontact/core/c/``, or the folder that
    ``SUBCONTACT_KERNELS`` names (a kernel tree under development)."""
    env = os.environ.get("SUBCONTACT_KERNELS")
    return Path(env) if env else PKG_DIR / "core" / "c"


def source_digest() -> str:
    """SHA-256 (hex, 12 chars) of the bundled sources, the shells (Python and C), the C FMI layers and the C
    kernels: one digest for both kinds of FMU."""
    h = hashlib.sha256()
    # paths relative to the package and to the shells' root: the same digest from a source checkout and
    # from an installed wheel (whose shells live under subcontact/_data/)
    for rel, p in ([(f"fmu_src/subcontact/{q.relative_to(PKG_DIR).as_posix()}", q) for q in _bundle_files()]
                   + [(d.script, d.script_path) for d in FMUS]
                   + [(str(Path(d.script).with_suffix(".c")), d.c_shell) for d in FMUS if d.c_shell.is_file()]
                   + [(f"fmu_src/subcontact/{q.parent.name}/{q.name}", q) for q in _native_files()]
                   + [(f"fmu_src/subcontact/fmi2c/{p.name}", p) for p in _layer_sources()]):
        h.update(rel.encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:12]


def private_package_name(digest: str | None = None) -> str:
    return f"_subcontact_{digest or source_digest()}"


#: tail of the private package's __init__: the C kernels' extension modules (Cython) also enter sys.modules
#: under the names they were compiled with (subcontact.core._plant_c, ...) when those are free; take such
#: aliases out again, so that an FMU's copy never stands in for the host's own subcontact (another version)
#: nor makes it look importable
_KERNEL_ALIASES = """
for _n in {names!r}:
    _own = _sys.modules.get(__name__ + ".core." + _n)
    if _own is not None and _sys.modules.get("subcontact.core." + _n) is _own:
        del _sys.modules["subcontact.core." + _n]
"""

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
    from .fmu_glue import slave as _probe  # noqa: F401  (a compiled module, if any, that the others import)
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
                      for m in _bundle_files() if m.suffix == ".py" and m.stem != "__init__")
            + _KERNEL_ALIASES.format(names=tuple(KERNEL_EXTENSIONS)))
        for p in _bundle_files():
            dst = pkg / p.relative_to(PKG_DIR)
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(p, dst)
        try:
            bundle_kernels(pkg)
        except KernelError as exc:
            raise BuildError(str(exc)) from None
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


def shell_class(fmu: FmuDef):
    """Import the shell from the repository (development mode: PACKAGE = subcontact)."""
    name = f"_subcontact_shell_{fmu.model}"
    if name in sys.modules:
        return getattr(sys.modules[name], fmu.model)
    spec = importlib.util.spec_from_file_location(name, fmu.script_path)
    if spec is None or spec.loader is None:
        raise BuildError(f"{fmu.script_path}: cannot be imported as a Python module")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return getattr(mod, fmu.model)


def variables_of(model: str):
    """The variable table (list of specs.Var) of an FMU by model name."""
    for d in FMUS:
        if d.model == model:
            return shell_class(d).variables()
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


def build_fmu(fmu: FmuDef, out_dir: Path, digest: str | None = None, pure: bool = False,
              export: str = "subcontact") -> Path:
    """Build one FMU into out_dir; its hot modules are compiled with Cython unless ``pure`` (or
    SUBCONTACT_PURE) is set or compilation is impossible here (a warning then says why). ``export``:
    the FMI layer of its Linux binary, ours ("subcontact") or pythonfmu's stock one ("pythonfmu")."""
    if export not in EXPORTS:
        raise BuildError(f"export must be one of {', '.join(EXPORTS)}, got {export!r}")
    FmuBuilder = installed_pythonfmu_builder()

    digest = digest or source_digest()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    variables = shell_class(fmu).variables()
    with tempfile.TemporaryDirectory(prefix=f"subcontact-build-{fmu.model}-") as tmp:
        stage = Path(tmp) / "stage"
        stage.mkdir()
        script, pkg, accel = _stage(fmu, stage, digest, pure)
        if not accel.compiled and not pure and "SUBCONTACT_PURE" not in accel.reason \
                and accel.reason not in WARNED_REASONS:
            WARNED_REASONS.add(accel.reason)      # once per reason: the other FMUs of the build share it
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
        rewrite_zip(built, md, {**bytecode_files(built), **layer_files(export, fmu.model, script.stem, md)})
        check_binaries(built, fmu.model)
        target = out_dir / f"{fmu.model}.fmu"
        part = out_dir / f".{fmu.model}.fmu.{os.getpid()}.part"   # per process: concurrent builds don't collide
        shutil.copyfile(built, part)
        part.replace(target)
    return target


#: the kinds of FMU ``build_all`` makes
KINDS = ("standalone", "python")


def standalone_status() -> dict[str, str | None]:
    """Per model: None if it has a standalone build (a C shell whose kernels are all in kernel_dir()), else
    why not (such a model is built as a Python FMU)."""
    from .native import NativeError, shell_sources
    out: dict[str, str | None] = {}
    for d in FMUS:
        if not d.c_shell.is_file():
            out[d.model] = f"no C shell {Path(d.script).with_suffix('.c')} yet"
            continue
        try:
            shell_sources(d.c_shell, kernel_dir())
            out[d.model] = None
        except NativeError as exc:
            missing = str(exc).partition('#include "')[2].partition('"')[0] or str(exc)
            out[d.model] = f"its C kernels are not in {kernel_dir()} yet ({missing} missing)"
    return out


def standalone_models() -> tuple[str, ...]:
    """The models with a standalone build (standalone_status); the others are built as Python FMUs."""
    return tuple(m for m, why in standalone_status().items() if why is None)


def expected_guid(model: str, digest: str, standalone: bool = False) -> str:
    """The GUID our builder gives the FMU ``model`` built from sources ``digest`` (the Python FMU, or the
    standalone one, another binary)."""
    return "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, f"subcontact/{model}/{digest}"
                                + ("/standalone" if standalone else ""))) + "}"


def standalone_guid(model: str, digest: str) -> str:
    """The GUID of the standalone FMU ``model`` from sources ``digest`` (not the Python FMU's: another binary)."""
    return expected_guid(model, digest, standalone=True)


def _python_skeleton(fmu: FmuDef) -> bytes:
    """The modelDescription pythonfmu writes for the shell (what a Python build post-processes): the same
    variables, in the same order, with the same attributes."""
    from xml.etree import ElementTree
    cls = shell_class(fmu)
    return ElementTree.tostring(cls(instance_name="dummyInstance", resources=None).to_xml())


def standalone_model_description(fmu: FmuDef, variables, digest: str, source_files, platforms) -> bytes:
    """The Python FMU's modelDescription (postprocess_model_description of pythonfmu's), as a standalone FMU:
    its own GUID, generationTool, no execution tool, the memory callbacks used, and <SourceFiles>."""
    md = postprocess_model_description(_python_skeleton(fmu), variables, fmu, digest)
    root = etree.fromstring(md, etree.XMLParser(remove_blank_text=True))
    root.set("guid", standalone_guid(fmu.model, digest))
    root.set("generationTool", f"subcontact {__version__} (standalone C FMI layer; binaries: {', '.join(platforms)})")
    cs = root.find("CoSimulation")
    cs.set("needsExecutionTool", "false")
    cs.set("canNotUseMemoryManagementFunctions", "false")
    sf = etree.SubElement(cs, "SourceFiles")
    for name in source_files:
        etree.SubElement(sf, "File", name=name)
    cats = root.find("LogCategories")
    if cats is not None and not any(c.get("name") == "logStatusOK" for c in cats):
        cats.insert(0, etree.Element("Category", name="logStatusOK", description="Log messages with fmi2OK status."))
    return etree.tostring(root, pretty_print=True, xml_declaration=True, encoding="UTF-8")


def zip_fmu(path: Path, files: dict[str, bytes]):
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for name in sorted(files, key=lambda n: (n != "modelDescription.xml", n)):
            info = zipfile.ZipInfo(name, date_time=(2020, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = (0o100755 if name.startswith("binaries/") else 0o100644) << 16
            z.writestr(info, files[name])
    path.write_bytes(buf.getvalue())


def default_platforms() -> tuple[str, ...]:
    """linux64, and the cross-compiled platforms when zig is installed (a warning says when it is not)."""
    from .native import PLATFORMS, zig_available
    why = zig_available()
    if why:
        reason = f"standalone FMUs get only the linux64 binary: {why}"
        if reason not in WARNED_REASONS:
            WARNED_REASONS.add(reason)
            warnings.warn(reason, stacklevel=3)
        return ("linux64",)
    return tuple(PLATFORMS)


def build_standalone(fmu: FmuDef, out_dir: Path, digest: str | None = None, platforms=None,
                     kernels: Path | None = None) -> Path:
    """Build the standalone FMU of ``fmu`` (its C shell must exist) into out_dir, for ``platforms`` (keys of
    native.PLATFORMS; default: default_platforms()). ``kernels``: the folder of the C kernels (default:
    subcontact/core/c/)."""
    if not fmu.c_shell.is_file():
        raise BuildError(f"{fmu.model}: no C shell {fmu.c_shell} (no standalone build of this model yet)")
    digest = digest or source_digest()
    platforms = tuple(platforms or default_platforms())
    variables = shell_class(fmu).variables()

    def md(c_files):
        return standalone_model_description(fmu, variables, digest, c_files, platforms)
    readme = fmu.script_path.parent / "README.md"
    return write_standalone_fmu(fmu.model, standalone_guid(fmu.model, digest), variables, fmu.c_shell, md,
                                out_dir, platforms, kernels, readme if readme.is_file() else None)


def write_standalone_fmu(model: str, guid: str, variables, c_shell: Path, model_description, out_dir: Path,
                         platforms, kernels: Path | None = None, readme: Path | None = None) -> Path:
    """Compile a C shell with the layer and its kernels into ``out_dir/<model>.fmu``: ``model_description``
    (a function of the list of .c files of sources/) gives the modelDescription.xml, whose GUID is ``guid``."""
    from .native import HERE as NATIVE_DIR
    from .native import LAYER_FILES, PLATFORMS, generated_vars_c, shell_sources
    for p in platforms:
        if p not in PLATFORMS:
            raise BuildError(f"unknown platform {p!r} (one of {', '.join(PLATFORMS)})")
    files = [NATIVE_DIR / f for f in LAYER_FILES] + shell_sources(c_shell, kernels or kernel_dir())
    names = [f.name for f in files]
    if len(set(names)) != len(names):
        raise BuildError(f"{model}: two source files of the same name: {sorted(names)}")
    vars_name = f"{model}_vars.c"
    c_files = [n for n in names if n.endswith(".c")] + [vars_name]
    out: dict[str, bytes] = {"modelDescription.xml": model_description(c_files)}
    for f in files:
        out[f"sources/{f.name}"] = f.read_bytes()
    out[f"sources/{vars_name}"] = generated_vars_c(model, guid, variables).encode()
    if readme is not None:
        out["documentation/README.md"] = Path(readme).read_bytes()
    return compile_and_publish(out, model, c_files, [PLATFORMS[p] for p in platforms], Path(out_dir))


def compile_and_publish(out: dict[str, bytes], model: str, c_files, platforms, out_dir: Path) -> Path:
    """``out_dir/<model>.fmu`` from the archive's files ``out`` (name -> bytes), with a binary for each of
    ``platforms`` (native.Platform) compiled from the archive's own ``sources/`` as shipped (an importer
    compiling them gets this binary; ``c_files``: the sources/ files to compile), written beside the target
    and renamed into place (a reader never sees a partial FMU). The standalone FMI 2.0 and FMI 3.0 builds."""
    from .native import compile_binary
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f"subcontact-native-{model}-") as tmp:
        src = Path(tmp) / "sources"
        src.mkdir()
        for name, data in out.items():
            if name.startswith("sources/"):
                (src / name[len("sources/"):]).write_bytes(data)
        sources = [src / n for n in c_files]
        for plat in platforms:
            lib = compile_binary(plat, sources, [src], Path(tmp) / "bin" / plat.name / f"{model}.{plat.ext}", model)
            out[f"binaries/{plat.name}/{model}.{plat.ext}"] = lib.read_bytes()
        target = out_dir / f"{model}.fmu"
        part = out_dir / f".{model}.fmu.{os.getpid()}.part"
        zip_fmu(part, out)
        part.replace(target)
    return target


def fmu_kind(fmu_path: Path) -> str:
    """"standalone" (C, sources inside) or "python"."""
    with zipfile.ZipFile(fmu_path) as z:
        root = etree.fromstring(z.read("modelDescription.xml"))
    return "standalone" if root.find("CoSimulation/SourceFiles") is not None else "python"


def host_platform() -> str:
    """The ``native.PLATFORMS`` key of this machine: the one binary the automatic build of a run compiles
    (fmpy loads ``binaries/<platform>/`` of the machine it runs on). BuildError on a machine we build no
    standalone binary for (then ``kind="python"``, ``--python``)."""
    import platform
    system, machine = platform.system(), platform.machine().lower()
    key = {("Linux", "x86_64"): "linux64", ("Linux", "amd64"): "linux64",
           ("Linux", "aarch64"): "aarch64-linux", ("Linux", "arm64"): "aarch64-linux",
           ("Windows", "amd64"): "win64", ("Windows", "x86_64"): "win64",
           ("Darwin", "x86_64"): "darwin64", ("Darwin", "arm64"): "darwin64"}.get((system, machine))
    if key is None:
        raise BuildError(f"no standalone FMU binary for this machine ({system} {machine}): build Python FMUs "
                         f"(subcontact build --python, subcontact run --python)")
    return key


def _kind_of(kind: str | None, pure: bool, export: str) -> str:
    """The kind of FMU a build makes: ``kind``, or with None standalone unless a Python FMU's option is asked for
    (``pure``, ``export="pythonfmu"``)."""
    if kind is None:
        return "python" if (pure or export != "subcontact") else "standalone"
    if kind not in KINDS:
        raise BuildError(f"kind must be one of {', '.join(KINDS)}, got {kind!r}")
    if kind == "standalone" and (pure or export != "subcontact"):
        what = "pure=True" if pure else f"export={export!r}"
        raise BuildError(f"{what} is an option of Python FMUs, not of standalone ones: pass kind='python'")
    return kind


def build_all(out_dir: Path | str = "build/fmus", models=None, pure: bool = False,
              export: str = "subcontact", kind: str | None = None, platforms=None) -> dict[str, Path]:
    """Build our FMUs into out_dir. ``kind="standalone"`` (the default): a standalone FMU of each model with a C
    shell (standalone_models()), a Python FMU of the others, with binaries for ``platforms`` (default:
    default_platforms(), every platform zig can build); ``kind="python"``: Python FMUs (``pure``, ``export``;
    asking for either without a ``kind`` means Python FMUs)."""
    kind = _kind_of(kind, pure, export)
    digest = source_digest()
    native = standalone_models() if kind == "standalone" else ()
    out = {}
    for fmu in FMUS:
        if models is None or fmu.model in models:
            if fmu.model in native:
                out[fmu.model] = build_standalone(fmu, Path(out_dir), digest, platforms)
            else:
                out[fmu.model] = build_fmu(fmu, Path(out_dir), digest, pure, export)
    return out
