"""Our FMUs on disk: where they are (:func:`default_fmu_dir`), building them when stale
(:func:`ensure_fmus`) and the checks every FMU file passes before anything loads it (:func:`check_fmu`)."""

from __future__ import annotations

import os
import stat
import sys
import zipfile
from pathlib import Path

from . import __version__
from .build import FMUS, build_all, source_digest
from .core.errors import SubcontactError
from .core.textfile import FMU_LIMIT, clip

__all__ = ["FMUError", "FMU_SIZE_LIMIT", "default_fmu_dir", "check_fmu", "ensure_fmus"]


class FMUError(SubcontactError, ValueError):
    """An FMU file that cannot be used (missing, not a regular file, damaged, or not built from these
    sources): the message names the file."""


#: an FMU of ours is a few MB; a zip's central directory is read from its end, so this only bounds hashing
FMU_SIZE_LIMIT = FMU_LIMIT


def default_fmu_dir(kind: str = "standalone") -> Path:
    """Where every command looks for our FMUs of ``kind`` by default (standalone: build/fmus, Python FMUs:
    build/fmus-python; resources.default_fmu_dir)."""
    from . import resources
    return resources.default_fmu_dir(kind)


#: check_fmu results by file version and check: a sweep's runs, or a scenario's, check each file once
_CHECKED: dict[tuple, str | None] = {}


def check_fmu(path: Path, digest: str | None = None, binaries: bool = True, model: str | None = None) -> None:
    """Raise FMUError (naming the file) unless ``path`` is a regular file holding a readable FMI 2.0 or 3.0
    co-simulation archive (with a complete Linux binary exporting the FMI functions, read but never loaded, if
    ``binaries``), built from the current sources (``digest``; None: any build) and, with ``model``,
    our FMU of that model: its modelDescription as our builder writes it (model name, GUID, variables
    with value references, causality, variability, types, units; :func:`.fmucheck.identity_problems`)."""
    path = Path(path)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise FMUError(f"{path}: FMU file not found") from None
    except (OSError, ValueError) as exc:
        raise FMUError(f"{path}: cannot read the FMU: {getattr(exc, 'strerror', None) or exc}") from None
    if stat.S_ISDIR(st.st_mode):
        raise FMUError(f"{path}: is a directory, not an FMU file")
    if not stat.S_ISREG(st.st_mode):
        raise FMUError(f"{path}: is not a regular file (a FIFO or device?), not an FMU")
    if st.st_size > FMU_SIZE_LIMIT:
        raise FMUError(f"{path}: {st.st_size} bytes, larger than any FMU of ours (limit {FMU_SIZE_LIMIT})")
    key = (os.path.realpath(path), st.st_size, st.st_mtime_ns, st.st_ino, digest, binaries, model)
    if key in _CHECKED:
        if _CHECKED[key] is not None:
            raise FMUError(_CHECKED[key])
        return
    try:
        _check_fmu_file(path, digest, binaries, model)
    except FMUError as exc:
        _CHECKED[key] = str(exc)
        raise
    _CHECKED[key] = None


def _identity(z, md: bytes, path: Path, model: str, digest: str | None) -> list[str]:
    from lxml import etree

    from .fmucheck import identity_problems
    try:
        root = etree.fromstring(md, parser=etree.XMLParser(resolve_entities=False, no_network=True))
    except etree.XMLSyntaxError:
        return []                       # reported as such below
    return identity_problems(root, model, digest or source_digest(), z)


def _check_fmu_file(path: Path, digest, binaries, model) -> None:
    from .fmucheck import binary_problems
    try:
        with zipfile.ZipFile(path) as z:
            info = z.getinfo("modelDescription.xml")
            if info.file_size > 64 << 20:
                raise FMUError(f"{path}: modelDescription.xml is {info.file_size} bytes; not an FMU of ours")
            md = z.read(info)
            linux = binary_problems(path, z) if binaries else []
            identity = _identity(z, md, path, model, digest) if model is not None else []
    except KeyError:
        raise FMUError(f"{path}: not an FMU (no modelDescription.xml in the archive)") from None
    except (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError, NotImplementedError, ValueError) as exc:
        raise FMUError(f"{path}: not an FMU (damaged or not a zip archive: {exc})") from None
    except OSError as exc:
        raise FMUError(f"{path}: cannot read the FMU: {exc.strerror or exc}") from None
    from lxml import etree
    try:
        root = etree.fromstring(md, parser=etree.XMLParser(resolve_entities=False, no_network=True))
    except etree.XMLSyntaxError as exc:
        raise FMUError(f"{path}: modelDescription.xml is not well-formed XML: {exc}") from None
    if root.tag != "fmiModelDescription" or root.get("fmiVersion") not in ("2.0", "3.0") \
            or root.find("CoSimulation") is None:
        raise FMUError(f"{path}: not an FMI 2.0 or 3.0 co-simulation FMU")
    if digest is not None and not root.get("version", "").endswith(f"+{digest}"):
        raise FMUError(f"{path}: not an FMU built from these sources (its version is "
                       f"{clip(root.get('version'), 60)!r}, these sources are {__version__}+{digest}; "
                       f"model {clip(root.get('modelName'), 60)!r}); rebuild with `subcontact build --out DIR`")
    if identity:
        raise FMUError(f"{path}: not the {model} FMU these sources build (modelDescription.xml or resources "
                       f"edited, or another FMU under this name): {'; '.join(clip(p, 200) for p in identity)}; "
                       f"rebuild with `subcontact build --out DIR`")
    if linux:
        raise FMUError(f"{path}: {linux[0]}")


def _kind_problem(path: Path, want: str) -> str | None:
    """Why the FMU at ``path`` (checked by check_fmu) is not of the kind ``want``, or None."""
    from .build import fmu_kind
    got = fmu_kind(path)
    return None if got == want else f"{path}: a {got} FMU, not a {want} one"


def ensure_fmus(fmu_dir: Path | None = None, quiet: bool = True, kind: str = "standalone") -> Path:
    """The directory of our FMUs (build.FMUS).

    Without ``fmu_dir`` (or with the default directory of ``kind``, default_fmu_dir), the FMUs are (re)built
    there unless they exist, were built from the current sources and are of ``kind``: "standalone" (the
    default: C, no Python; for this machine's platform only, build.host_platform, which is fast; `subcontact
    build` makes every platform's binaries) or "python" (pythonfmu + our FMI layer). A model without a
    standalone build is a Python FMU in either. A directory the user gives is never written to: each FMU
    must be present and built from the current sources (of either kind), otherwise FMUError names the file."""
    from .build import KINDS, BuildError, host_platform, standalone_models
    if kind not in KINDS:
        raise BuildError(f"FMU kind must be one of {', '.join(KINDS)}, got {kind!r}")
    default = default_fmu_dir(kind)
    if fmu_dir is not None and os.path.realpath(fmu_dir) != os.path.realpath(default):
        fmu_dir = Path(fmu_dir)
        if not fmu_dir.is_dir():
            raise FMUError(f"--fmus {fmu_dir}: not a directory of FMUs")
        digest = source_digest()
        for d in FMUS:
            check_fmu(fmu_dir / f"{d.model}.fmu", digest, model=d.model)
        return fmu_dir
    fmu_dir = default
    digest = source_digest()
    native = standalone_models() if kind == "standalone" else ()
    stale = []
    for d in FMUS:
        path = fmu_dir / f"{d.model}.fmu"
        try:
            check_fmu(path, digest, model=d.model)
            if _kind_problem(path, "standalone" if d.model in native else "python"):
                stale.append(d.model)
        except FMUError:
            stale.append(d.model)
    if stale:
        if not quiet:
            print(f"building {kind} FMUs into {fmu_dir} ({', '.join(stale)})", file=sys.stderr)
        platforms = (host_platform(),) if kind == "standalone" else None
        build_all(fmu_dir, models=stale, kind=kind, platforms=platforms)
    return fmu_dir
