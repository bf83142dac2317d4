"""Results directories: atomic files, the results-directory marker, the lock, all-or-nothing publishing.

A results directory (``subcontact run --out DIR``) is written only by this module:

* **Marker.** Every results directory this project writes holds ``.subcontact-results`` (JSON: the names
  of the files we wrote). ``--out`` may name a new directory, an empty one, or one with this marker;
  any other existing directory is refused (:class:`ResultsDirError`, exit 2): we never delete or
  overwrite files that we did not write. Files a user or another subcontact command added to a marked
  directory (notes, the ``crosscheck.json`` of ``subcontact crosscheck``) are carried over to the new set.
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
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .core.errors import SubcontactError
from .core.textfile import InputFileError, clip, open_regular, read_bounded

__all__ = ["MARKER", "ResultsDirError", "ResultsReadError", "ResultsNotFoundError", "RunTable", "read_results",
           "ResultsTarget", "write_csv_atomic", "write_json_atomic", "atomic_write", "save_figure_atomic", "exchange",
           "read_marker", "marker_problem", "make_results_dir", "record_files"]

MARKER = ".subcontact-results"
_MARKER_MAX = 1 << 20


class ResultsDirError(SubcontactError):
    """The results directory cannot be used (foreign, in use, not a directory): the message says why."""


class ResultsReadError(SubcontactError, ValueError):
    """A results directory's files cannot be read back as ours (missing, damaged, truncated, or naming
    files outside the directory): the message names the file and what is wrong."""


class ResultsNotFoundError(ResultsReadError, FileNotFoundError):
    """The directory, or a file a results directory must hold, does not exist."""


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


def json_ready(obj):
    """``obj`` exactly as a results file holds it once read back: strict JSON (NaN/inf -> None, tuples ->
    lists, numpy numbers -> Python numbers), so that results in memory equal the files' contents."""
    return json.loads(json.dumps(_no_nan(obj), default=_jsonable, allow_nan=False))


def no_nan(o):
    """Strict JSON: NaN/inf (e.g. a settling time never reached) become null, in dicts, lists and tuples."""
    return _no_nan(o)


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

def _parse_marker(d: Path) -> tuple[list[str] | None, str | None]:
    """(the file names in d's marker, None) or (None, why it is not a marker of ours)."""
    p = Path(d) / MARKER
    if not os.path.lexists(p):
        return None, f"no {MARKER} marker"
    try:
        obj = json.loads(read_bounded(p, _MARKER_MAX))
    except InputFileError as exc:
        return None, f"its {MARKER} marker {exc}"
    except (ValueError, RecursionError):
        return None, f"its {MARKER} marker is not valid JSON"
    if not isinstance(obj, dict):
        return None, f"its {MARKER} marker is a JSON {type(obj).__name__}, not an object"
    files = obj.get("files")
    if obj.get("format") != 1 or not isinstance(files, list) or not all(isinstance(f, str) for f in files):
        return None, f"its {MARKER} marker is not of format 1 with a list of file names"
    return [f for f in files if f and "/" not in f and f not in (".", "..")], None


def marker_problem(d: Path) -> str | None:
    """Why d holds no valid marker of ours (missing, unreadable, not JSON, not a JSON object of format
    1 with a list of file names), or None when it does."""
    return _parse_marker(d)[1]


def read_marker(d: Path) -> list[str] | None:
    """The file names listed in d's marker, or None when d has no valid marker (:func:`marker_problem`)."""
    return _parse_marker(d)[0]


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
        self._lock_fd: int | None = None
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
            problem = marker_problem(real) if entries else None
            if problem is not None:
                raise ResultsDirError(
                    f"--out {shown}: an existing directory that subcontact did not create ({problem}; "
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

    def publish(self, stage: Path) -> None:
        """Make the staged files the content of the target (see the module docstring). Only the files of
        the previous set (the marker's list) are removed: what another command or the user put there
        (a crosscheck.json, notes) is carried over."""
        new = sorted(p.name for p in Path(stage).iterdir() if p.name != MARKER)
        if self.inside:
            return self._publish_inside(stage, new)
        real = self.real
        _write_marker(stage, new)
        if not real.exists():
            os.rename(stage, real)
            return
        old_ours = set(read_marker(real) or ())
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

    def _publish_inside(self, stage: Path, new: list[str]):
        real = self.real
        old_ours = set(read_marker(real) or ())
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


# ------------------------------------------------------------------------------------------------
# reading a results directory back (the Python API, `plot`, `compare`)

#: metadata.json and summary.json are tens of kB
JSON_LIMIT = 64 << 20
#: a CSV is read whole: 4 GiB (a long run at a fine step)
CSV_LIMIT = 4 << 30


@dataclass(frozen=True)
class RunTable:
    """One run read back: its entry in metadata's ``scenario.runs``, its summary.json entry, the CSV's
    column names (``time`` first) and its rows (float64, exactly the doubles written)."""

    name: str
    spec: dict
    summary: dict
    columns: list
    data: np.ndarray


def _read_json(d: Path, name: str) -> dict:
    try:
        obj = json.loads(read_bounded(d / name, JSON_LIMIT))
    except InputFileError as exc:
        raise ResultsReadError(f"{d / name}: {exc}") from None
    except UnicodeDecodeError:
        raise ResultsReadError(f"{d / name}: not UTF-8 text") from None
    except (ValueError, RecursionError) as exc:
        raise ResultsReadError(f"{d / name}: not valid JSON ({clip(exc)})") from None
    if not isinstance(obj, dict):
        raise ResultsReadError(f"{d / name}: a JSON {type(obj).__name__}, not an object")
    return obj


def _read_csv(path: Path) -> tuple[list, np.ndarray]:
    """(header, rows) of one of our CSVs: a header of distinct names starting with ``time``, then rows
    of numbers, as many as the header has names."""
    if not os.path.lexists(path):
        raise ResultsNotFoundError(f"{path}: not found (the results directory lists this run)")
    try:
        fh = open_regular(path, CSV_LIMIT)
    except InputFileError as exc:
        raise ResultsReadError(f"{path}: {exc}") from None
    with fh:
        try:
            header = fh.readline(1 << 20).decode("utf-8").rstrip("\r\n").split(",")
        except UnicodeDecodeError:
            raise ResultsReadError(f"{path}: not UTF-8 text") from None
        if header[0] != "time" or not all(header) or len(set(header)) != len(header):
            raise ResultsReadError(f"{path}: the header is not a list of distinct column names starting with "
                                   f"'time' ({clip(','.join(header), 120)!r})")
        rows_at = fh.tell()
        if not fh.read(1).strip():                   # the header only (a run that failed before its first sample)
            return header, np.empty((0, len(header)))
        fh.seek(rows_at)
        try:
            # numpy parses each number to the nearest double: the 17 significant digits read back exactly
            data = np.loadtxt(fh, delimiter=",", ndmin=2, dtype=np.float64, encoding="utf-8")
        except (ValueError, UnicodeDecodeError) as exc:
            raise ResultsReadError(f"{path}: not a table of numbers ({clip(exc, 200)})") from None
    if data.size == 0:
        data = np.empty((0, len(header)))
    if data.shape[1] != len(header):
        raise ResultsReadError(f"{path}: {data.shape[1]} columns in the rows but {len(header)} names in the header")
    return header, data


def read_results(directory, require_summary: bool = True) -> tuple[dict, dict, list[RunTable]]:
    """(metadata, summary, the runs) of a results directory written by ``subcontact run``, checked
    against each other: every run of metadata.json has a summary and a CSV inside the directory, with
    the number of rows the summary records (``samples``) and, for a run that completed, the last row at
    the stop time. ResultsReadError (naming the file and what is wrong) otherwise: a truncated, empty or
    damaged file is never read as results. ``require_summary=False`` (the figures, which need only the
    metadata and the CSVs): a directory without summary.json is read without the checks it allows."""
    from .scenario import MAX_NAME
    d = Path(directory)
    if not d.is_dir():
        if d.exists():
            raise ResultsReadError(f"{d}: not a results directory (not a directory)")
        raise ResultsNotFoundError(f"{d}: not a results directory (not found)")
    for n in ("metadata.json", "summary.json") if require_summary else ("metadata.json",):
        if not os.path.lexists(d / n):
            raise ResultsNotFoundError(f"{d}: not a results directory ({n} missing)")
    meta = _read_json(d, "metadata.json")
    has_summary = os.path.lexists(d / "summary.json")
    summary = _read_json(d, "summary.json") if has_summary else {}
    where = d / "metadata.json"
    scen = meta.get("scenario")
    specs = scen.get("runs") if isinstance(scen, dict) else None
    if not isinstance(scen, dict) or not isinstance(specs, list) or not specs \
            or not all(isinstance(r, dict) for r in specs):
        raise ResultsReadError(f"{where}: no scenario.runs (a list of run tables)")
    if not isinstance(scen.get("name"), str):
        raise ResultsReadError(f"{where}: scenario.name is not a string")
    units = meta.get("units", {})
    if not isinstance(units, dict) or not all(isinstance(u, str) for u in units.values()):
        raise ResultsReadError(f"{where}: units is not a table of column -> unit")
    stop = meta.get("stop_used")
    if stop is not None and (isinstance(stop, bool) or not isinstance(stop, (int, float)) or not math.isfinite(stop)):
        raise ResultsReadError(f"{where}: stop_used is not a number")
    runs, seen = [], set()
    for i, spec in enumerate(specs):
        name = spec.get("name")
        if (not isinstance(name, str) or not name or len(name) > MAX_NAME or not name.isascii()
                or not all(c.isalnum() or c in "_-" for c in name)):
            # a run name is a file name in this directory: never a path ("../x") or a hidden file
            raise ResultsReadError(f"{where}: scenario.runs[{i}].name {clip(repr(name), 80)} is not a run "
                                   f"name (at most {MAX_NAME} ASCII letters, digits, '_' or '-')")
        if name in seen:
            raise ResultsReadError(f"{where}: run {name!r} is listed twice")
        seen.add(name)
        s = summary.get(name) if has_summary else {}
        if not isinstance(s, dict):
            raise ResultsReadError(f"{d / 'summary.json'}: no entry (an object) for run {name!r}")
        status, samples = s.get("status", "completed"), s.get("samples")
        if not isinstance(status, str) or (samples is not None and (isinstance(samples, bool)
                                                                    or not isinstance(samples, int) or samples < 0)):
            raise ResultsReadError(f"{d / 'summary.json'}: run {name!r}: status is not a string or samples not "
                                   f"a count")
        path = d / f"{name}.csv"
        columns, data = _read_csv(path)
        if samples is not None and len(data) != samples:
            raise ResultsReadError(f"{path}: {len(data)} rows, but summary.json records {samples} samples "
                                   f"(truncated or replaced)")
        if len(data) and not np.all(np.diff(data[:, 0]) > 0):
            raise ResultsReadError(f"{path}: the times are not increasing")
        if has_summary and status == "completed" and stop is not None:
            last = float(data[-1, 0]) if len(data) else math.nan
            if not abs(last - stop) <= 1e-9 * max(1.0, abs(stop)):
                raise ResultsReadError(f"{path}: ends at t = {last!r} s, but the run completed at stop_used = "
                                       f"{stop!r} s (truncated)")
        runs.append(RunTable(name, spec, s, columns, data))
    return meta, summary, runs
