"""The FMUs of a sweep shipped as bytes to workers that do not have the client's files (Dask workers):
written once per worker process into a private directory, keyed by the FMUs' names and digests."""

from __future__ import annotations

import hashlib
from pathlib import Path

from .spec import SweepError

__all__ = ["blobs_key", "materialize", "holds_fmus", "builtin_fmus", "user_fmus"]


_FMU_CACHE: dict[str, tuple[Path, dict[str, str]]] = {}


def blobs_key(blobs: dict) -> str:
    """What identifies a set of shipped FMUs: their names and the sha256 of their bytes."""
    parts = sorted(blobs.get("builtin", {}).items()) + sorted(blobs.get("user", {}).items())
    return hashlib.sha256(b"".join(n.encode() + hashlib.sha256(b).digest() for n, b in parts)).hexdigest()


def materialize(blobs: dict) -> tuple[Path, dict[str, str]]:
    """Write shipped FMUs once per worker process into a private directory: ``blobs["builtin"]``
    ({file name: bytes}, our FMUs) and ``blobs["user"]`` ({the scenario's path: bytes}, users' FMUs of
    the systems). Returns (our FMUs' directory, {the scenario's path: local copy})."""
    import tempfile
    key = blobs.get("key") or blobs_key(blobs)   # the client's key: no per-task hashing of megabytes
    got = _FMU_CACHE.get(key)
    if got is None and "builtin" not in blobs:
        raise SweepError("this Dask worker has not received the sweep's FMUs (it joined the cluster after the "
                         "sweep started?): run the sweep again")
    if got is None:
        d = Path(tempfile.mkdtemp(prefix="subcontact-fmus-"))
        for name, b in blobs.get("builtin", {}).items():
            (d / Path(name).name).write_bytes(b)
        remap: dict[str, str] = {}
        if blobs.get("user"):
            (d / "user").mkdir()
        for i, (orig, b) in enumerate(sorted(blobs.get("user", {}).items())):
            local = d / "user" / f"{i}_{Path(orig).name}"
            local.write_bytes(b)
            remap[orig] = str(local)
        import atexit
        import shutil
        atexit.register(shutil.rmtree, d, True)
        got = _FMU_CACHE[key] = (d, remap)
    return got


def holds_fmus(key: str) -> bool:
    """On a Dask worker: has it written the FMUs of ``key`` (an earlier sweep's) and do they still exist?"""
    got = _FMU_CACHE.get(key)
    return got is not None and got[0].is_dir()


def builtin_fmus(tasks) -> set[str]:
    """Our FMUs (model names) that the tasks' systems use."""
    out: set[str] = set()
    for t in tasks:
        scen = t["scenario"]
        run = next(r for r in scen.runs if r.name == t["run"])
        out.update(c.fmu for c in scen.system_of(run).components if c.builtin)
    return out


def user_fmus(tasks) -> list[str]:
    """The users' FMU files of every task's system (absolute paths, as the scenarios hold them)."""
    out: set[str] = set()
    for t in tasks:
        scen = t["scenario"]
        run = next(r for r in scen.runs if r.name == t["run"])
        out.update(c.fmu for c in scen.system_of(run).components if not c.builtin)
    return sorted(out)
