"""Results directories: atomic files, the results-directory marker, the lock, all-or-nothing publishing.

A results directory (``subcontact run --out DIR``) is written only by this module:

* **Marker.** Every results directory this project writes holds ``.subcontact-results`` (JSON: the names
  of the files we wrote). ``--out`` may name a new directory, an empty one, or one with this marker;
  any other existing directory is refused (:class:`ResultsDirError`, exit 2): we never delete or
  overwrite files that we did not write. Files a user added to a marked directory (e.g. a
  ``crosscheck.json``, notes) are carried over to the new set.
* **Lock.** A run holds an exclusive ``fcntl.flock`` on ``.<name>.lock`` beside the (symlink-resolved)
  directory for its whole duration; a second run into the same directory fails at once with a message
  naming the first run's pid (it does not wait: a simulation can take hours). The lock file stays
  (removing a lock file races with a process that is opening it); it is empty apart from the pid.
* **Publish.** The new set is written to a staging directory ``.<name>.partial-<pid>`` beside the real
  target, i.e. in the same directory and on the same file system (``--out`` may be a symlink into
  /dev/shm or onto another mount), then swapped with the target in one ``renameat2(RENAME_EXCHANGE)``
  system call (Linux >= 3.15; ext4, xfs, btrfs, tmpfs, ...): a reader sees the complete old or the
  complete new set at every instant (a reader of several files opens the directory once and reads the
  files relative to it, or it may read one file of each set). The old set is deleted only after the
  new one is in place.

  Fallbacks, in order: where the file system does not support the exchange, the old directory is
  renamed aside, the new one renamed in, the old one deleted (a reader may find no directory for the
  instant between the two renames, never a partial one; a failure renames the old one back). Where the
  target cannot be renamed at all (it is a mount point, or its parent is not writable), the new files
  are staged inside the target and each is moved in with an atomic rename, then the files of the old
  set that the new one lacks are removed: every file is complete, but during the moves a reader may see
  new and old files side by side.
"""

from __future__ import annotations

import ctypes
import errno
import json
import math
import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path

import numpy as np

__all__ = ["MARKER", "ResultsDirError", "ResultsTarget", "write_csv_atomic", "write_json_atomic",
           "atomic_write", "save_figure_atomic", "exchange", "read_marker", "make_results_dir", "record_files"]

MARKER = ".subcontact-results"
_MARKER_MAX = 1 << 20


class ResultsDirError(Exception):
    """The results directory cannot be used (foreign, in use, not a directory): the message says why."""


# ------------------------------------------------------------------------------------------------
# atomic files

def atomic_write(path: Path, write, mode: str = "w"):
    """Write through a temporary file in the same directory and rename it into place, so a failure or
    an interrupt never leaves a truncated file where a good one was (or none was)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name[:200]}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, mode) as fh:
            write(fh)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes files private (0600); results are ordinary files
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def write_csv_atomic(path: Path, columns, data: np.ndarray):
    """CSV with a header row, written atomically."""
    def write(fh):
        fh.write(",".join(columns) + "\n")
        np.savetxt(fh, data, delimiter=",", fmt="%.17g")
    atomic_write(path, write)


def write_json_atomic(path: Path, obj):
    """Strict JSON (NaN -> null), written atomically."""
    def write(fh):
        json.dump(_no_nan(obj), fh, indent=2, default=_jsonable, allow_nan=False)
        fh.write("\n")
    atomic_write(path, write)


def save_figure_atomic(fig, path: Path, dpi: int = 150):
    """Save a matplotlib figure atomically (the format from the file's suffix) and close it."""
    import matplotlib.pyplot as plt
    path = Path(path)
    try:
        atomic_write(path, lambda fh: fig.savefig(fh, dpi=dpi, format=path.suffix.lstrip(".").lower() or "png"),
                     mode="wb")
    finally:
        plt.close(fig)


def _no_nan(o):
    """Strict JSON: NaN/inf (e.g. a settling time never reached) become null."""
    if isinstance(o, dict):
        return {k: _no_nan(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_no_nan(v) for v in o]
    if isinstance(o, (float, np.floating)) and not math.isfinite(o):
        return None
    return o


def _jsonable(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, (tuple, set)):
        return list(o)
    return str(o)


# ------------------------------------------------------------------------------------------------
# renameat2(RENAME_EXCHANGE)

_AT_FDCWD = -100
_RENAME_EXCHANGE = 2
_SYS_RENAMEAT2 = {"x86_64": 316, "aarch64": 276, "arm64": 276, "i686": 353, "i386": 353, "ppc64le": 357,
                  "s390x": 347, "riscv64": 276}


def _libc():
    try:
        return ctypes.CDLL(None, use_errno=True)
    except OSError:  # pragma: no cover
        return None


def exchange(a: Path, b: Path) -> None:
    """Atomically swap two paths on one file system (Linux renameat2 with RENAME_EXCHANGE).

    Raises OSError; errno EINVAL/ENOSYS/ENOTSUP (or NotImplementedError off Linux) when the system or
    the file system cannot do it."""
    libc = _libc()
    if libc is None or not hasattr(os, "uname") or os.uname().sysname != "Linux":
        raise NotImplementedError("renameat2 is Linux only")
    fa, fb = os.fsencode(str(a)), os.fsencode(str(b))
    fn = getattr(libc, "renameat2", None)   # glibc >= 2.28
    if fn is not None:
        fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
        rc = fn(_AT_FDCWD, fa, _AT_FDCWD, fb, _RENAME_EXCHANGE)
    else:  # pragma: no cover - old glibc: the raw system call
        nr = _SYS_RENAMEAT2.get(os.uname().machine)
        if nr is None:
            raise NotImplementedError(f"renameat2 system call number unknown on {os.uname().machine}")
        libc.syscall.restype = ctypes.c_long
        rc = libc.syscall(ctypes.c_long(nr), ctypes.c_int(_AT_FDCWD), fa, ctypes.c_int(_AT_FDCWD), fb,
                          ctypes.c_uint(_RENAME_EXCHANGE))
    if rc != 0:
        e = ctypes.get_errno()
        raise OSError(e, os.strerror(e), str(a), None, str(b))


_NO_EXCHANGE = {errno.EINVAL, errno.ENOSYS, getattr(errno, "ENOTSUP", 95), getattr(errno, "EOPNOTSUPP", 95)}


# ------------------------------------------------------------------------------------------------
# the marker

def read_marker(d: Path) -> list[str] | None:
    """The file names listed in d's marker, or None when d has no (valid) marker."""
    p = Path(d) / MARKER
    try:
        if not p.is_file() or p.stat().st_size > _MARKER_MAX:
            return None
        obj = json.loads(p.read_bytes())
    except (OSError, ValueError, RecursionError):
        return None
    files = obj.get("files") if isinstance(obj, dict) else None
    if obj.get("format") != 1 or not isinstance(files, list) or not all(isinstance(f, str) for f in files):
        return None
    return [f for f in files if f and "/" not in f and f not in (".", "..")]


def _write_marker(d: Path, files):
    write_json_atomic(Path(d) / MARKER, {"format": 1, "written_by": "subcontact", "files": sorted(set(files))})


def record_files(d: Path, names) -> None:
    """Add names (files subcontact just wrote into d, e.g. figures redrawn by ``subcontact plot``) to d's marker."""
    _write_marker(d, list(read_marker(d) or ()) + [Path(n).name for n in names])


def make_results_dir(d: Path) -> None:
    """Create d (with parents) as an empty results directory of ours (marker listing no files), unless it
    exists: e.g. for a crosscheck report written before the run's results; a later run keeps the report."""
    d = Path(d)
    if d.exists():
        return
    d.mkdir(parents=True)
    _write_marker(d, [])


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


# ------------------------------------------------------------------------------------------------

class ResultsTarget:
    """One results directory: ``with target.locked(): stage = target.new_stage(); ...; target.publish(stage)``."""

    def __init__(self, out_dir: Path):
        self.requested = Path(out_dir)
        self.real = Path(os.path.realpath(self.requested))
        self.parent = self.real.parent
        self.name = self.real.name
        self._lock_fd = None
        self.inside = False

    # -- checks --------------------------------------------------------------------------------
    def check(self, marker: bool = True):
        """Refuse a target that is not a directory, or (``marker``) an existing non-empty directory without
        our marker."""
        req, real = self.requested, self.real
        shown = f"{req}" if req == real else f"{req} (-> {real})"
        if real.exists() and not real.is_dir():
            raise ResultsDirError(f"--out {shown}: exists and is not a directory")
        if real.is_dir() and marker:
            try:
                entries = [n for n in os.listdir(real)
                           if n != ".subcontact-lock" and not n.startswith(".subcontact-partial-")]
            except OSError as exc:
                raise ResultsDirError(f"--out {shown}: cannot list it: {exc.strerror}") from None
            if entries and read_marker(real) is None:
                raise ResultsDirError(
                    f"--out {shown}: an existing directory that subcontact did not create (no {MARKER} marker; "
                    f"it holds {len(entries)} entr{'y' if len(entries) == 1 else 'ies'}, e.g. "
                    f"{sorted(entries)[0][:80]!r}); refusing to replace files there: choose a new or empty "
                    f"directory")
        # where can we work? beside the target (the atomic exchange), or only inside it
        if not self.parent.is_dir():
            try:
                self.parent.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise ResultsDirError(f"--out {shown}: cannot create {exc.filename or self.parent}: "
                                      f"{exc.strerror}") from None
        parent_ok = os.access(self.parent, os.W_OK | os.X_OK)
        if real.is_dir() and (not parent_ok or os.path.ismount(real)):
            if not os.access(real, os.W_OK | os.X_OK):
                raise ResultsDirError(f"--out {shown}: not writable")
            self.inside = True
        elif not parent_ok:
            raise ResultsDirError(f"--out {shown}: cannot create it: {self.parent} is not writable")

    # -- lock ----------------------------------------------------------------------------------
    @property
    def lock_path(self) -> Path:
        return self.real / ".subcontact-lock" if self.inside else self.parent / f".{self.name}.lock"

    @contextmanager
    def locked(self, marker: bool = True):
        """Check the target and hold its exclusive lock (ResultsDirError when another run holds it).
        ``marker`` False: a directory without our marker is not refused (a sweep's output directory,
        which the sweep checks itself)."""
        import fcntl
        self.check(marker)
        path = self.lock_path
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT | getattr(os, "O_CLOEXEC", 0), 0o666)
        except OSError as exc:
            raise ResultsDirError(f"--out {self.requested}: cannot create the lock file {path}: "
                                  f"{exc.strerror}") from None
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                try:
                    other = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
                except OSError:
                    other = "?"
                raise ResultsDirError(f"--out {self.requested}: another subcontact run (pid {other}) is writing "
                                      f"these results; wait for it to finish or choose another --out") from None
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
            self._lock_fd = fd
            self.check(marker)             # the directory may have changed while we waited for the lock
            self._remove_leftovers()
            yield self
        finally:
            self._lock_fd = None
            os.close(fd)                   # releases the lock

    def _remove_leftovers(self):
        """Staging directories of earlier runs of this target that were killed (SIGKILL, power loss): we
        hold the lock, so no live run owns them."""
        where, prefix = (self.real, ".subcontact-partial-") if self.inside else (self.parent, f".{self.name}.partial-")
        try:
            names = os.listdir(where)
        except OSError:
            return
        for n in names:
            if n.startswith(prefix) or (not self.inside and n.startswith(f".{self.name}.old-")):
                pid = n.rsplit("-", 1)[-1]
                if pid.isdigit() and int(pid) != os.getpid() and not _pid_alive(int(pid)):
                    shutil.rmtree(where / n, ignore_errors=True)

    # -- stage and publish ---------------------------------------------------------------------
    def new_stage(self) -> Path:
        if self.inside:
            stage = self.real / f".subcontact-partial-{os.getpid()}"
        else:
            stage = self.parent / f".{self.name}.partial-{os.getpid()}"
        shutil.rmtree(stage, ignore_errors=True)
        stage.mkdir()
        return stage

    def publish(self, stage: Path, stale=()) -> None:
        """Make the staged files the content of the target (see the module docstring). ``stale``: names in
        the target that subcontact wrote outside a run (a crosscheck report of the old results) and
        that must go with the old set."""
        new = sorted(p.name for p in Path(stage).iterdir() if p.name != MARKER)
        if self.inside:
            return self._publish_inside(stage, new, stale)
        real = self.real
        _write_marker(stage, new)
        if not real.exists():
            os.rename(stage, real)
            return
        old_ours = set(read_marker(real) or ()) | set(stale)
        foreign_dirs = []
        for n in os.listdir(real):
            if n in old_ours or n == MARKER:
                continue
            if n in new:
                raise ResultsDirError(f"--out {self.requested}: holds {n!r}, which subcontact did not write; "
                                      f"refusing to replace it (move it away)")
            src = real / n
            if src.is_symlink():
                os.symlink(os.readlink(src), stage / n)
            elif src.is_dir():
                foreign_dirs.append(n)
            else:
                try:
                    os.link(src, stage / n)
                except OSError:
                    shutil.copy2(src, stage / n)
        try:
            exchange(stage, real)
            old = stage
        except (OSError, NotImplementedError) as exc:
            if isinstance(exc, OSError) and exc.errno not in _NO_EXCHANGE:
                raise
            old = self.parent / f".{self.name}.old-{os.getpid()}"
            os.rename(real, old)
            try:
                os.rename(stage, real)
            except BaseException:
                os.rename(old, real)
                raise
        # the new set is in place; the user's own subdirectories follow it, then the old set goes
        for n in foreign_dirs:
            os.rename(old / n, real / n)
        shutil.rmtree(old, ignore_errors=True)

    def _publish_inside(self, stage: Path, new: list[str], stale=()):
        real = self.real
        old_ours = set(read_marker(real) or ()) | set(stale)
        for n in new:
            if n not in old_ours and (real / n).exists():
                raise ResultsDirError(f"--out {self.requested}: holds {n!r}, which subcontact did not write; "
                                      f"refusing to replace it (move it away)")
        _write_marker(real, old_ours | set(new))
        for n in new:
            os.replace(stage / n, real / n)
        for n in sorted(old_ours - set(new)):
            try:
                (real / n).unlink()
            except FileNotFoundError:
                pass
        _write_marker(real, new)
        shutil.rmtree(stage, ignore_errors=True)
